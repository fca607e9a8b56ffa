import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.evaluation.evaluate import TABLE1_COLUMNS, TIMING_COLUMNS
from wbmpc.evaluation.trial import run_trial

SHORT = {
    "name": "short",
    "solvers": ["riccati", "slq"],
    "mpc": {"terminal_weight": 50.0},
    "recording": {"poses": 50},
    "self_collision": None,  # the paper's cost set
    "trajectories": [
        {"name": "stroke", "approach_time": 2.0, "settle_time": 1.0, "tail_time": 0.3,
         "line": {"start": [0.0, 0.1, 0.0], "end": [0.0, -0.2, 0.05], "speed": 0.05, "ramp_time": 3.0}},
    ],
    "gates": {"mu_pos_m": 0.001, "mu_rot_deg": 0.1},
}


@pytest.mark.parametrize("solver", ["riccati", "slq"])
def test_closed_loop_tracks_a_stroke_within_a_millimetre(mabi, solver):
    cfg = ExperimentConfig.model_validate(SHORT)
    trial = run_trial(cfg, cfg.trajectories[0], solver, robot=mabi)
    assert trial.status == "ok"
    assert trial.qp_failures == 0
    assert len(trial.position_errors) == 50
    # measured: 0.96 mm mean, 2.5 mm max, 0.027 deg (both solvers)
    assert trial.position_errors.mean() < 1e-3 and trial.position_errors.max() < 3e-3
    assert trial.rotation_errors.mean() < 0.035
    # the recorded poses follow the scored line: 0.3 m in y, 0.05 m in z
    span = trial.reference_positions[-1] - trial.reference_positions[0]
    np.testing.assert_allclose(span, [0.0, -0.3, 0.05], atol=1e-9)
    # 100 Hz replanning over the whole trial
    assert len(trial.update_ms) == pytest.approx(trial.sim_time_s * 100, abs=2)


def _write(tmp_path, data, name="cfg.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_evaluate_writes_table1_and_is_deterministic(tmp_path):
    cfg = _write(tmp_path, SHORT)
    runner = CliRunner()
    tables = []
    for out in ("a", "b"):
        result = runner.invoke(main, ["evaluate", str(cfg), "--solver", "riccati", "--out", str(tmp_path / out)])
        assert result.exit_code == 0, result.output
        tables.append(pd.read_csv(tmp_path / out / "table1.csv"))
    a, b = tables
    assert list(a.columns[: len(TABLE1_COLUMNS)]) == TABLE1_COLUMNS
    assert len(a) == 1 and a.loc[0, "status"] == "ok"
    assert a.loc[0, "mu_pos_m"] < 1e-3
    pd.testing.assert_frame_equal(a.drop(columns=TIMING_COLUMNS), b.drop(columns=TIMING_COLUMNS), check_exact=True)
    assert (a[TIMING_COLUMNS] > 0).all().all()


def test_failed_gate_exits_1_and_names_the_row(tmp_path):
    data = dict(SHORT, gates={"mu_pos_m": 1e-9})
    result = CliRunner().invoke(main, ["evaluate", str(_write(tmp_path, data)), "--solver", "riccati",
                                       "--out", str(tmp_path / "o")])
    assert result.exit_code == 1
    assert "short/stroke/riccati/seed 0: mu_pos_m" in result.output


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda d: d.update(mpc={"horizon": -1.0}), "mpc.horizon"),
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d["trajectories"][0]["line"].update(end=[0.0, 0.1, 0.0]), "zero-length"),
        (lambda d: d.update(solvers=["fancy"]), "valid solvers: riccati, slq"),
    ],
)
def test_bad_config_exits_2_with_a_message_naming_the_field(tmp_path, mutate, expected):
    data = json.loads(json.dumps(SHORT))
    mutate(data)
    result = CliRunner().invoke(main, ["evaluate", str(_write(tmp_path, data)), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert expected in result.output
    assert "Traceback" not in result.output


def test_duplicate_yaml_key_is_rejected(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: a\nname: b\ntrajectories: []\n")
    result = CliRunner().invoke(main, ["evaluate", str(path)])
    assert result.exit_code == 2
    assert "duplicate key 'name'" in result.output


def test_bench_json_has_the_documented_keys(tmp_path):
    result = CliRunner().invoke(main, ["bench", "--steps", "10", "--updates", "20", "--format", "json"])
    assert result.exit_code == 0, result.output
    (row,) = json.loads(result.stdout)
    for key in ("N", "update_ms_median", "linearize_ms_median", "solve_ms_median"):
        assert key in row
    assert row["N"] == 10 and row["updates"] == 20
    assert 0 < row["linearize_ms_median"] < row["update_ms_median"]
    # the paper experiment has the wall and its cost: timed again without the obstacle term
    assert row["obstacles"] == 1 and 0 < row["update_ms_median_without_obstacles"]
    assert row["obstacle_ms"] == pytest.approx(row["update_ms_median"]
                                               - row["update_ms_median_without_obstacles"])
    assert row["update_over_floor_without_obstacles"] == pytest.approx(
        row["update_ms_median_without_obstacles"] / row["floor_ms"])


def test_bench_out_keeps_measured_results_and_measures_only_the_rest(tmp_path):
    out = tmp_path / "bench.jsonl"
    args = ["bench", "--updates", "20", "--format", "json", "--sim", "kinematic", "--out", str(out)]
    first = CliRunner().invoke(main, args + ["--steps", "10"])
    assert first.exit_code == 0, first.output
    (measured,) = json.loads(first.stdout)
    assert [json.loads(line) for line in out.read_text().splitlines()] == [measured]
    # a run cut while writing its next line leaves a truncated tail: it is dropped, not fatal
    with open(out, "a") as f:
        f.write('{"N": 12, "solver": "ric')
    second = CliRunner().invoke(main, args + ["--steps", "10,12"])
    assert second.exit_code == 0, second.output
    kept, new = json.loads(second.stdout)
    assert kept == measured  # the same numbers: read back, not timed again
    assert new["N"] == 12 and new["solver"] == "riccati" and new["sim"] == "kinematic"
    lines = out.read_text().splitlines()
    assert json.loads(lines[-1]) == new and sum(1 for line in lines if '"N": 10' in line) == 1


def test_console_script_is_installed():
    result = subprocess.run([sys.executable, "-m", "wbmpc.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "evaluate" in result.stdout
