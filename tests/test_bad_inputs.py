"""Inputs no other test uses: a YAML "billion laughs", repeated seeds and names, point clouds
too fine for their grid or too many voxels for the engines. Each is exit 2 at FILE:LINE:COL
naming the field, before anything runs, and says what would work."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
LINE = {"name": "dash", "line": {"start": [0.0, 0.0, 0.0], "end": [0.0, -0.1, 0.0], "speed": 0.05}}


def _validate(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wbmpc.cli", "validate", str(path)],
                          capture_output=True, text=True, cwd=ROOT)


def _write(tmp_path: Path, data: dict, name: str = "cfg.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_nested_aliases_are_refused_before_anything_walks_their_expansion(tmp_path):
    lines = ["name: laughs", 'a: &a ["x","x","x","x","x","x","x","x","x","x"]']
    for previous, name in zip("abcdef", "bcdefg"):  # 10^7 leaves from 350 bytes
        lines.append(f"{name}: &{name} [" + ",".join([f"*{previous}"] * 10) + "]")
    lines.append("trajectories: [{name: t, line: {start: [0, 0, 0], end: [0, -0.1, 0]}}]")
    path = tmp_path / "laughs.yaml"
    path.write_text("\n".join(lines) + "\n")
    result = _validate(path)
    assert result.returncode == 2, result.stderr
    assert re.search(r"laughs.yaml:1:1: \(yaml\): its aliases .* expand the file's \d+ values to "
                     r"more than \d+: refused", result.stderr), result.stderr


def test_the_refusal_needs_neither_the_batch_tool_nor_a_walk_of_the_expansion(tmp_path):
    """The alias budget is counted on the composed graph (each node once) before anything walks
    the expansion, and `validate` refuses the file before it imports the batch tool's runners
    and reports (pandas): the refusal costs the library's import alone."""
    from wbmpc.evaluation.yaml_loader import _expanded_values

    lines = ["name: laughs", 'a: &a ["x","x","x","x","x","x","x","x","x","x"]']
    for previous, name in zip("abcdef", "bcdefg"):
        lines.append(f"{name}: &{name} [" + ",".join([f"*{previous}"] * 10) + "]")
    text = "\n".join(lines) + "\n"
    node = yaml.compose(text)
    # the root, "laughs", then a (10 scalars and itself: 11), b (10 a's and itself: 111), ...
    assert _expanded_values(node, 10**9) == 1 + 1 + sum(int("1" * k) for k in range(2, 9))
    assert _expanded_values(node, 1000) == 1001  # counting stops past the limit
    path = tmp_path / "laughs.yaml"
    path.write_text(text + "trajectories: [{name: t, line: {start: [0, 0, 0], end: [0, -0.1, 0]}}]\n")
    probe = ("import sys\nfrom wbmpc.cli import main\n"
             f"try:\n    main(['validate', {str(path)!r}])\nexcept SystemExit as exit:\n"
             "    print(exit.code, 'pandas' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT)
    assert result.stdout.split() == ["2", "False"], (result.stdout, result.stderr)


def test_aliases_within_reason_are_read(tmp_path):
    text = ("name: anchors\n"
            "trajectories:\n"
            "  - &dash {name: a, line: {start: [0, 0, 0], end: [0, -0.1, 0], speed: 0.05}}\n"
            "  - {<<: *dash, name: b}\n")
    path = tmp_path / "anchors.yaml"
    path.write_text(text)
    result = _validate(path)
    assert result.returncode == 0, result.stderr


def test_repeated_seeds_are_refused(tmp_path):
    path = _write(tmp_path, {"name": "s", "trajectories": [LINE], "simulation": {"seeds": [0, 3, 0]}})
    result = _validate(path)
    assert result.returncode == 2
    assert re.search(r"cfg.yaml:\d+:\d+: simulation.seeds: seeds \[0\] are listed more than once",
                     result.stderr), result.stderr


def test_a_repeated_name_is_reported_at_the_item_that_repeats_it(tmp_path):
    box = {"shape": "box", "size": [0.1, 0.1, 1.0]}
    data = {"name": "n", "trajectories": [LINE, dict(LINE)],
            "environment": {"obstacles": [dict(box, name="pillar", position=[2.0, 0.0, 0.5]),
                                          dict(box, name="shelf", position=[2.0, 1.0, 0.5]),
                                          dict(box, name="pillar", position=[2.0, 2.0, 0.5])]}}
    result = _validate(_write(tmp_path, data))
    assert result.returncode == 2
    lines = (tmp_path / "cfg.yaml").read_text().splitlines()
    match = re.search(r"cfg.yaml:(\d+):\d+: environment.obstacles\[2\].name: obstacle name 'pillar' "
                      r"is also obstacle 0's", result.stderr)
    assert match, result.stderr
    assert "pillar" in lines[int(match.group(1)) - 1]  # the line of the repeated entry
    data["environment"]["obstacles"][2]["name"] = "counter"
    result = _validate(_write(tmp_path, data))
    assert re.search(r"cfg.yaml:\d+:\d+: trajectories\[1\].name: trajectory name 'dash' is also "
                     r"trajectory 0's", result.stderr), result.stderr


@pytest.fixture(scope="module")
def scan(tmp_path_factory) -> Path:
    """A scanned board: 60 000 points on a 1.6 m x 1.5 m face, 2 mm noise, 1.2 m ahead."""
    rng = np.random.default_rng(0)
    n = 60_000
    points = np.column_stack([1.2 + rng.normal(0, 0.002, n), rng.uniform(-0.8, 0.8, n),
                              rng.uniform(0.0, 1.5, n)])
    path = tmp_path_factory.mktemp("scan") / "board.npz"
    np.savez(path, points=points)
    return path


def _cloud_config(tmp_path, scan, voxel, engine="pybullet"):
    return _write(tmp_path, {
        "name": "scan", "trajectories": [LINE], "simulation": {"engine": engine},
        "environment": {"obstacles": [{"name": "board", "shape": "points", "file": str(scan),
                                       "voxel": voxel, "position": [0.0, 0.0, 0.0]}]}})


def test_a_voxel_too_fine_for_the_grid_names_the_finest_that_fits(tmp_path, scan):
    result = _validate(_cloud_config(tmp_path, scan, 0.001))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    match = re.search(r"cfg.yaml:\d+:\d+: environment.obstacles\[0\].voxel: obstacle 'board': a "
                      r"0.001 m voxel makes a distance grid of \d+ x \d+ x \d+ = \d+ voxels .* the "
                      r"finest voxel that fits is ([\d.]+) m", result.stderr)
    assert match, result.stderr
    finest = float(match.group(1))
    ok = _validate(_cloud_config(tmp_path, scan, finest, engine="kinematic"))
    assert ok.returncode == 0, ok.stderr  # what it names does fit


def test_more_voxels_than_the_engines_take_names_a_voxel_that_works(tmp_path, scan):
    result = _validate(_cloud_config(tmp_path, scan, 0.0099))
    assert result.returncode == 2, result.stderr
    match = re.search(r"environment.obstacles\[0\].voxel: obstacle 'board': (\d+) occupied voxels are "
                      r"more than the pybullet plant takes \(20000\); a voxel of ([\d.]+) m or more fits",
                      result.stderr)
    assert match, result.stderr
    assert int(match.group(1)) > 20000
    assert _validate(_cloud_config(tmp_path, scan, float(match.group(2)))).returncode == 0
    assert _validate(_cloud_config(tmp_path, scan, 0.0099, engine="kinematic")).returncode == 0
