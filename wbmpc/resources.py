"""Locate the data shipped with wbmpc: robot descriptions and bundled task configs.

In a wheel they are the packages ``wbmpc.robots`` and ``wbmpc.configs``; in a source checkout
they are the top-level folders ``robots/`` and ``configs/`` beside the ``wbmpc`` package.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

__all__ = ["robots_dir", "configs_dir", "bundled_robot_names", "default_config_path"]

_REPO_ROOT = Path(__file__).resolve().parent.parent


def _data_dir(package: str, checkout_folder: str) -> Path:
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.submodule_search_locations:
        for location in spec.submodule_search_locations:
            if Path(location).is_dir():
                return Path(location)
    return _REPO_ROOT / checkout_folder


def robots_dir() -> Path:
    """Folder holding one sub-folder per bundled robot (``NAME/robot.yaml``)."""
    return _data_dir("wbmpc.robots", "robots")


def configs_dir() -> Path:
    """Folder holding the bundled YAML task configs."""
    return _data_dir("wbmpc.configs", "configs")


def bundled_robot_names() -> list[str]:
    """Names of the robots shipped with wbmpc, sorted."""
    return sorted(p.parent.name for p in robots_dir().glob("*/robot.yaml"))


def default_config_path() -> Path:
    """The paper's airbrush experiment, the default job of ``wbmpc evaluate``."""
    return configs_dir() / "airbrush.yaml"
