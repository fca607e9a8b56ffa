"""The scripts in examples/ run as a user runs them (a fresh interpreter, from another folder)
and do what they say. The QP-backend plugin package is installed and run by
tests/test_backends.py."""

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name)], capture_output=True, text=True,
                          timeout=900, cwd=cwd)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def figure(text: str, label: str) -> float:
    """The number printed after ``label``."""
    match = re.search(re.escape(label) + r" (-?[0-9.]+)", text)
    assert match, f"{label!r} not in {text!r}"
    return float(match.group(1))


def test_the_paper_closed_loop_fits_in_thirty_lines_and_tracks_the_stroke(tmp_path):
    source = (EXAMPLES / "paper_closed_loop.py").read_text().splitlines()
    assert len(source) <= 30
    out = run_example("paper_closed_loop.py", tmp_path)
    assert out.startswith("ok:")
    # the kinematic plant of configs/airbrush.yaml's horizontal_mid: 0.92 mm, 0.040 deg
    assert 0.5 < figure(out, "mean position error") < 1.5
    assert figure(out, "mean rotation error") < 0.1


def test_a_reference_written_as_a_function_is_tracked(tmp_path):
    out = run_example("function_reference.py", tmp_path)
    assert out.startswith("ok: 751 poses over 15 s")
    assert figure(out, "mean position error") < 2.0 and figure(out, "max") < 4.0


def test_an_obstacle_and_a_term_of_ones_own_added_from_python(tmp_path):
    out = run_example("obstacle_and_custom_cost.py", tmp_path)
    costs, result = out.strip().splitlines()[-2:]
    assert "environment_collision: EnvironmentCollision" in costs
    assert "yaw_rate: YawRate(weight=1)" in costs
    assert result.startswith("ok:")
    assert figure(result, "closest to the tray") > 50.0  # the environment cost's margin: 50 mm
    assert figure(result, "mean position error") < 10.0
    assert figure(result, "base turned") < 35.0  # 37 deg without the yaw-rate term
