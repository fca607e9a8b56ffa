"""Provenance of a run, in one place: versions, QP backends, git commit, machine, date, command."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import os
import platform
import subprocess
import sys
from pathlib import Path

from ..solvers.qp.qpsolvers_backend import BACKEND_INFO

__all__ = ["provenance", "machine_description", "blas_description", "display_path"]

_PACKAGES = ["wbmpc", "pin", "coal", "pybullet", "mujoco", "example-robot-data", "qpsolvers", "numpy", "scipy",
             "pandas", "pydantic"]


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


#: Paths of the checkout whose uncommitted changes make a run's provenance "with uncommitted changes".
_SOURCES = ("wbmpc", "robots", "configs", "pyproject.toml")


def _git_commit() -> str:
    """Commit of the source checkout wbmpc runs from, else of the working directory."""
    for where in (Path(__file__).resolve().parents[2], Path.cwd()):
        try:
            out = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True,
                                 text=True, timeout=5)
        except (OSError, subprocess.SubprocessError):
            continue
        if out.returncode == 0:
            # only what can change a result counts: the package, robots, configs, the build
            dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no",
                                    "--", *_SOURCES], capture_output=True, text=True, timeout=5).stdout.strip()
            return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    from .trial_tasks import source_hash

    return f"unknown (not run from a git checkout; wbmpc's code hash {source_hash()[:12]})"


def provenance(command: list[str] | None = None) -> dict:
    """Versions, machine, date and command line of this run."""
    versions = {p: _version(p) for p in _PACKAGES}
    backends = {}
    for name, (_, package, _) in sorted(BACKEND_INFO.items()):
        if package and _version(package):
            backends[name] = f"{package} {_version(package)}"
    return {
        "wbmpc": versions.pop("wbmpc") or "0+unknown (source tree)",
        "git_commit": _git_commit(),
        "versions": versions,
        "backends": backends,
        "python": platform.python_version(),
        "machine": machine_description(),
        "blas": blas_description(),
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "command": _command_line(command if command is not None else sys.argv),
    }



def machine_description() -> str:
    """CPU model (with its family, model and widest vector extension where Linux tells them),
    logical cores, Python version and OS of this machine.

    Two VMs that both call themselves "AMD EPYC" can differ by 2x in speed and, through the
    BLAS kernels chosen for them (:func:`blas_description`), in the last bits of a result.
    """
    cpu = platform.processor() or platform.machine()
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if not line.strip():
                    break  # the first processor's block is enough
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        pass
    cpu = fields.get("model name", cpu)
    details = []
    if "cpu family" in fields and "model" in fields:
        details.append(f"family {fields['cpu family']} model {fields['model']}")
    flags = set(fields.get("flags", "").split())
    vector = next((name for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"))
                   if flag in flags), None)
    if vector:
        details.append(vector)
    if details:
        cpu += f" ({', '.join(details)})"
    return f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, {platform.system()}"


def blas_description() -> list[str]:
    """The BLAS libraries numpy and scipy loaded, each with the kernels it chose for this CPU,
    e.g. ``openblas 0.3.31, SkylakeX kernels (numpy)``.

    OpenBLAS picks its kernels when it loads: on a CPU with AVX-512 (SkylakeX kernels) its
    small products sum in another order than with AVX2 (Haswell kernels), and a closed loop
    with a noisy estimate amplifies that last bit (docs/benchmarks.md). ``OPENBLAS_CORETYPE``
    set before Python starts chooses them instead.
    """
    import numpy  # noqa: F401  (both libraries loaded, so both are listed)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    out = []
    for pool in threadpool_info():
        if pool.get("user_api") != "blas":
            continue
        path = pool.get("filepath") or ""
        owner = next((name for name in ("numpy", "scipy") if f"{os.sep}{name}.libs{os.sep}" in path), None)
        text = f"{pool.get('internal_api', 'blas')} {pool.get('version') or ''}".strip()
        if pool.get("architecture"):
            text += f", {pool['architecture']} kernels"
        out.append(text + (f" ({owner})" if owner else ""))
    return sorted(out)


def _command_line(argv: list[str]) -> str:
    """The command as a user would type it: ``wbmpc ARGS`` (not this machine's script path)."""
    return " ".join(["wbmpc", *argv[1:]]) if argv else "wbmpc"


def display_path(path: str | Path) -> str:
    """A file named for a report: relative to the working directory when inside it, a bundled
    config as ``configs/NAME (bundled)``, anything else as given."""
    from ..resources import configs_dir

    text = str(path)
    if text.startswith("<"):
        return text  # e.g. "<memory>"
    resolved = Path(text).resolve()
    for base, suffix in ((Path.cwd(), ""), (configs_dir().resolve(), " (bundled)")):
        try:
            relative = resolved.relative_to(base)
        except ValueError:
            continue
        return (f"configs/{relative}" if suffix else str(relative)) + suffix
    return text
