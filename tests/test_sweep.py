"""Sweeps and tuning: dotted paths, points, figures, the Pareto front, bad sweeps (exit 2,
nothing run), a sweep end to end (best.yaml round trip, kept records, Parquet, diff, resume),
an Optuna study that resumes, and a Dask worker killed mid-sweep."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.evaluation.evaluate import TIMING_COLUMNS
from wbmpc.evaluation.sweep import pareto_front, point_figures
from wbmpc.evaluation.sweep_config import FIGURES, SweepConfig, parse_constraint
from wbmpc.evaluation.sweep_points import check_path, expand, set_path
from wbmpc.evaluation.yaml_loader import load_config_file

from test_cli import TINY, _cli, _env

ROOT = Path(__file__).resolve().parent.parent

BASE = dict(TINY, name="tiny_sweep", trajectories=TINY["trajectories"][:2])
GRID = {"kind": "grid", "axes": [{"path": "weights.end_effector", "values": [1.0, 10.0]},
                                 {"path": "mpc.steps", "values": [10, 20]}],
        "objectives": ["mu_pos_m"], "constraints": ["status == ok"]}


def _write(folder: Path, data: dict, name: str = "sweep.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _accuracy(table: pd.DataFrame) -> pd.DataFrame:
    drop = [c for c in (*TIMING_COLUMNS, "config_path") if c in table]
    return table.drop(columns=drop).reset_index(drop=True)


# --------------------------------------------------------------------------- paths
@pytest.mark.parametrize("path", ["weights.end_effector", "mpc.steps", "environment.margin",
                                  "trajectories[lateral_long].line.speed", "trajectories[0].line.start",
                                  "weights.input[2]", "mpc.qp.options.max_iter", "simulation.noise",
                                  "self_collision.weight", "gates.mu_pos_m"])
def test_paths_into_the_schema_are_accepted(path):
    check_path(path)


@pytest.mark.parametrize("path, words", [
    ("weights.end_efector", ["weights has no field 'end_efector'", "end_effector", "joint_velocity"]),
    ("mpc.stepz", ["mpc has no field 'stepz'", "steps", "horizon"]),
    ("weights.end_effector.x", ["weights.end_effector is a float", "'x'"]),
    ("weights.input[dash]", ["select an item by its index"]),
    ("mpc[0]", ["mpc is not a list"]),
    ("name", ["cannot be swept"]),
    ("sweep.kind", ["cannot be swept"]),
    ("weights..x", ["not a dotted path"]),
])
def test_paths_that_name_no_field_are_refused_with_the_fields_there_are(path, words):
    with pytest.raises(ValueError) as err:
        check_path(path)
    for word in words:
        assert word in str(err.value), str(err.value)


def test_set_path_writes_a_copy_creates_mappings_and_selects_items_by_name():
    raw = {"trajectories": [{"name": "a", "line": {"speed": 0.05}}, {"name": "b", "line": {"speed": 0.05}}]}
    out = set_path(raw, "trajectories[b].line.speed", 0.1)
    assert out["trajectories"][1]["line"]["speed"] == 0.1 and raw["trajectories"][1]["line"]["speed"] == 0.05
    assert set_path(raw, "weights.end_effector", 3.0)["weights"] == {"end_effector": 3.0}
    with pytest.raises(ValueError, match="no item named 'c'; names: a, b"):
        set_path(raw, "trajectories[c].line.speed", 0.1)
    with pytest.raises(ValueError, match="the list has 2 items"):
        set_path(raw, "trajectories[5].line.speed", 0.1)


# --------------------------------------------------------------------------- points
def _config_file(tmp_path, sweep) -> object:
    return load_config_file(_write(tmp_path, {**BASE, "sweep": sweep}))


def test_grid_zip_and_random_points(tmp_path):
    cf = _config_file(tmp_path, GRID)
    points = expand(cf)
    assert [p.params for p in points] == [
        {"weights.end_effector": 1.0, "mpc.steps": 10}, {"weights.end_effector": 1.0, "mpc.steps": 20},
        {"weights.end_effector": 10.0, "mpc.steps": 10}, {"weights.end_effector": 10.0, "mpc.steps": 20}]
    assert [p.config.mpc.steps for p in points] == [10, 20, 10, 20]
    assert [p.config.weights.end_effector for p in points] == [1.0, 1.0, 10.0, 10.0]
    assert [p.name for p in points] == [f"tiny_sweep.p000{i}" for i in range(4)]
    assert all(p.config.sweep is None for p in points)
    zipped = expand(_config_file(tmp_path, {**GRID, "kind": "zip"}))
    assert [(p.config.weights.end_effector, p.config.mpc.steps) for p in zipped] == [(1.0, 10), (10.0, 20)]
    random = {"kind": "random", "samples": 40, "seed": 7, "axes": [
        {"path": "weights.end_effector", "low": 0.1, "high": 100.0, "log": True},
        {"path": "mpc.steps", "low": 5, "high": 30, "integer": True},
        {"path": "simulation.noise", "values": ["ideal", "default"]}]}
    a, b = expand(_config_file(tmp_path, random)), expand(_config_file(tmp_path, random))
    assert [p.params for p in a] == [p.params for p in b]  # seeded
    c = expand(_config_file(tmp_path, {**random, "seed": 8}))
    assert [p.params for p in a] != [p.params for p in c]
    w = np.array([p.config.weights.end_effector for p in a])
    steps = [p.config.mpc.steps for p in a]
    assert (w >= 0.1).all() and (w <= 100).all() and (w < 1).any() and (w > 10).any()  # log-uniform
    assert all(isinstance(s, int) and 5 <= s <= 30 for s in steps)
    assert {p.config.simulation.noise for p in a} == {"ideal", "default"}


def test_the_schema_of_the_sweep_section():
    with pytest.raises(ValueError, match="equal lengths"):
        SweepConfig.model_validate({"kind": "zip", "axes": [{"path": "a.b", "values": [1, 2]},
                                                           {"path": "a.c", "values": [1]}]})
    with pytest.raises(ValueError, match="ranges are for kind random or tune"):
        SweepConfig.model_validate({"axes": [{"path": "a.b", "low": 1, "high": 2}]})
    with pytest.raises(ValueError, match="needs samples"):
        SweepConfig.model_validate({"kind": "random", "axes": [{"path": "a.b", "low": 1, "high": 2}]})
    with pytest.raises(ValueError, match="log range needs low > 0"):
        SweepConfig.model_validate({"kind": "tune", "trials": 3,
                                    "axes": [{"path": "a.b", "low": 0, "high": 2, "log": True}]})
    with pytest.raises(ValueError, match="swept once"):
        SweepConfig.model_validate({"axes": [{"path": "a.b", "values": [1]}, {"path": "a.b", "values": [2]}]})
    assert parse_constraint("status == ok").holds(1.0) and not parse_constraint("status == ok").holds(0.5)
    c = parse_constraint("min_env_clearance_m >= 0.02")
    assert c.holds(0.03) and not c.holds(0.01) and not c.holds(math.nan)
    assert c.violation(0.01) == pytest.approx(0.01) and c.violation(0.05) == 0.0
    with pytest.raises(ValueError, match="unknown figure"):
        parse_constraint("mu_poss_m <= 1")


# --------------------------------------------------------------------------- figures
def test_point_figures_reduce_each_column_as_declared():
    rows = pd.DataFrame({"status": ["ok", "ok", "collision"], "mu_pos_m": [1.0, 2.0, 6.0],
                         "max_pos_m": [1.0, 5.0, 2.0], "min_env_clearance_m": [0.3, 0.1, 0.2],
                         "qp_failures": [1, 0, 2], "env_collision_steps": [0, 0, 7],
                         "realtime_factor": [30.0, 20.0, 40.0]})
    f = point_figures(rows)
    assert f["mu_pos_m"] == pytest.approx(3.0) and f["mu_pos_m_std"] == pytest.approx(np.std([1, 2, 6]))
    assert f["max_pos_m"] == 5.0 and f["min_env_clearance_m"] == 0.1 and f["realtime_factor"] == 20.0
    assert f["qp_failures"] == 3 and f["env_collision_steps"] == 7
    assert f["ok_share"] == pytest.approx(2 / 3) and f["trials"] == 3
    assert f["statuses"] == "collision:1 ok:2"
    assert math.isnan(f["max_slack_m"])  # a column no row has
    assert set(FIGURES) <= set(f)


def test_pareto_front_against_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(20):
        values = rng.integers(0, 8, size=(30, 2)).astype(float)
        values[rng.random(30) < 0.1] = np.nan
        front = set(pareto_front(values).tolist())
        for i in range(len(values)):
            if not np.isfinite(values[i]).all():
                assert i not in front
                continue
            dominated = any(np.isfinite(values[j]).all() and (values[j] <= values[i]).all()
                            and (values[j] < values[i]).any() for j in range(len(values)))
            assert (i in front) == (not dominated), (i, values[i])


# --------------------------------------------------------------------------- bad sweeps
@pytest.mark.parametrize("edit, expected", [
    (lambda s: s["axes"][0].update(path="weights.end_efector"),
     r"sweep.yaml:\d+:\d+: sweep.axes\[0\].path: weights has no field 'end_efector'; its fields: .*end_effector"),
    (lambda s: s["axes"][0].update(values=[1.0, -10.0]),
     r"sweep.yaml:\d+:\d+: sweep.axes\[0\].values\[1\]: weights.end_effector = -10.0: weights.end_effector: "
     r"Input should be greater than or equal to 0"),
    (lambda s: s["axes"][1].update(values=[]),
     r"sweep.yaml:\d+:\d+: sweep.axes\[1\].values: List should have at least 1 item"),
    (lambda s: s["axes"][1].update(values=list(range(5, 35))),
     r"sweep.yaml:\d+:\d+: sweep.axes: 60 points \(2 x 30\) exceed --max-points 50"),
    (lambda s: s["constraints"].append("min_clearence_m >= 0.02"),
     r"sweep.yaml:\d+:\d+: sweep.constraints\[1\]: unknown figure 'min_clearence_m'; figures: mu_pos_m"),
    (lambda s: s["axes"][1].update(path="trajectories[dash_9].line.speed", values=[0.1]),
     r"sweep.yaml:\d+:\d+: sweep.axes\[1\].path: trajectories\[dash_9\]: no item named 'dash_9'; names: dash_0, dash_1"),
    (lambda s: s["constraints"].append("min_env_clearance_m >= 0.02"),
     r"sweep.constraints\[1\]: min_env_clearance_m needs an environment: section"),
    (lambda s: s["axes"][1].update(path="mpc.steps", values=[10, 500]),
     r"sweep.axes\[1\].values\[1\]: mpc.steps = 500: mpc.steps: Input should be less than or equal to 400"),
])
def test_bad_sweeps_are_exit_2_naming_file_line_and_field_and_run_nothing(tmp_path, edit, expected):
    import copy
    import re
    sweep = copy.deepcopy(GRID)
    edit(sweep)
    path = _write(tmp_path, {**BASE, "sweep": sweep})
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["sweep", str(path), "--out", str(out), "--max-points", "50"])
    assert result.exit_code == 2, result.output
    assert re.search(expected, result.output), result.output
    assert not out.exists()  # nothing run, nothing written


def test_set_axes_on_the_command_line_and_their_errors(tmp_path):
    path = _write(tmp_path, BASE)
    runner = CliRunner()
    result = runner.invoke(main, ["sweep", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "no sweep: section in the config and no --set" in result.output
    result = runner.invoke(main, ["sweep", str(path), "--set", "weights.end_efector=1,2",
                                  "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "--set weights.end_efector (path): weights has no field" in result.output
    result = runner.invoke(main, ["sweep", str(path), "--set", "mpc.steps=10,abc",
                                  "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "--set mpc.steps (value 1): mpc.steps = 'abc'" in result.output
    result = runner.invoke(main, ["sweep", str(path), "--set", "weights.end_effector",
                                  "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "give PATH=V1,V2" in result.output
    assert not (tmp_path / "o").exists()
    result = runner.invoke(main, ["validate", str(_write(tmp_path, {**BASE, "sweep": GRID}, "s.yaml"))])
    assert result.exit_code == 0 and "a grid sweep of 4 points, 8 trials" in result.output


def test_evaluate_refuses_a_sweep_config(tmp_path):
    path = _write(tmp_path, {**BASE, "sweep": GRID})
    result = CliRunner().invoke(main, ["evaluate", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "run it with `wbmpc sweep" in result.output
    assert not (tmp_path / "o").exists()


def test_a_tune_sweep_without_optuna_is_exit_2_naming_the_pip_command(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna raises ImportError
    sweep = {"kind": "tune", "trials": 3, "axes": [{"path": "weights.end_effector", "low": 1, "high": 10}]}
    path = _write(tmp_path, {**BASE, "sweep": sweep})
    result = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert "sweep.kind: a tune sweep needs Optuna" in result.output
    assert "pip install 'wbmpc[tune]'" in result.output


# --------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("grid")
    path = _write(folder, {**BASE, "sweep": GRID})
    result = _cli("sweep", path, "--sim", "kinematic", "--out", folder / "out", "--workers", "2")
    assert result.returncode == 0, result.stderr
    return folder


def test_a_sweep_writes_one_row_per_point_and_the_parameters_on_every_row(grid_run):
    out = grid_run / "out"
    points = pd.read_csv(out / "points.csv")
    assert list(points["point"]) == [0, 1, 2, 3]
    assert list(points["weights.end_effector"]) == [1.0, 1.0, 10.0, 10.0]
    assert list(points["mpc.steps"]) == [10, 20, 10, 20]
    assert points["feasible"].all() and points["best"].sum() == 1 and points["pareto"].any()
    table = pd.read_csv(out / "table1.csv")
    assert len(table) == 8 and set(table["config"]) == {f"tiny_sweep.p000{i}" for i in range(4)}
    for _, row in table.iterrows():  # each trial row carries its point's parameters
        point = points[points["config"] == row["config"]].iloc[0]
        assert row["weights.end_effector"] == point["weights.end_effector"]
        assert row["mpc.steps"] == point["mpc.steps"]
        assert row["point"] == point["point"]
    # the point's figures are the reductions of its rows
    for _, point in points.iterrows():
        mine = table[table["config"] == point["config"]]
        assert point["mu_pos_m"] == pytest.approx(mine["mu_pos_m"].mean(), rel=1e-9)
        assert point["max_pos_m"] == pytest.approx(mine["max_pos_m"].max(), rel=1e-9)
    # the best point minimises mu_pos_m among the feasible ones
    assert points.loc[points["best"], "mu_pos_m"].iloc[0] == points["mu_pos_m"].min()
    # Parquet holds the same rows
    assert pd.read_parquet(out / "points.parquet")["mu_pos_m"].tolist() == pytest.approx(points["mu_pos_m"].tolist())
    assert len(pd.read_parquet(out / "table1.parquet")) == 8
    assert (out / "plots" / "sensitivity.png").stat().st_size > 10_000
    assert (out / "plots" / "pareto.png").stat().st_size > 10_000
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["best"]["point"] == int(points.loc[points["best"], "point"].iloc[0])
    report = (out / "report.md").read_text()
    assert "## Best point" in report and "## Pareto front" in report and "git commit" in report


def test_only_the_front_keeps_its_time_series_and_motion(grid_run):
    out = grid_run / "out"
    points = pd.read_csv(out / "points.csv")
    kept = set(points.loc[points["pareto"] | points["best"], "config"])
    assert {p.name for p in (out / "points").iterdir()} == kept
    lines = (out / "trials.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert len(records) == 8 and all(r.get("series") is None and "motion" not in r for r in records)
    assert max(len(line) for line in lines) < 33_000  # 6000 trials (1000 points x 6 lines) < 200 MB
    best = points.loc[points["best"], "config"].iloc[0]
    full = [json.loads(line) for line in (out / "points" / best / "trials.jsonl").read_text().splitlines()]
    assert len(full) == 2 and all(r["series"]["position_error_m"] and r["motion"] for r in full)
    assert (out / "points" / best / "report.md").is_file() and (out / "points" / best / "plots").is_dir()


def test_the_best_point_yaml_is_a_config_evaluate_runs_to_the_same_rows(grid_run, tmp_path):
    out = grid_run / "out"
    result = _cli("evaluate", out / "best.yaml", "--out", tmp_path / "again", "--no-plots")
    assert result.returncode == 0, result.stderr
    again = pd.read_csv(tmp_path / "again" / "table1.csv")
    swept = pd.read_csv(out / "table1.csv")
    swept = swept[swept["config"] == again["config"].iloc[0]][list(again.columns)]
    assert _accuracy(again).equals(_accuracy(swept))


def test_resume_reuses_every_trial_and_diff_compares_two_sweeps(grid_run):
    out = grid_run / "out"
    before = (out / "trials.jsonl").read_text()
    result = _cli("sweep", grid_run / "sweep.yaml", "--sim", "kinematic", "--out", out, "--resume")
    assert result.returncode == 0, result.stderr
    assert "resumed: 8 trials reused from trials.jsonl, 0 run" in result.stderr
    assert (out / "trials.jsonl").read_text() == before
    diff = _cli("diff", out, out)
    assert diff.returncode == 0 and "regress" not in diff.stdout.lower().replace("0 regressions", "")


def test_a_tuning_study_resumes_where_it_stopped(tmp_path):
    optuna = pytest.importorskip("optuna")
    sweep = {"kind": "tune", "trials": 4, "seed": 3,
             "axes": [{"path": "weights.end_effector", "low": 0.5, "high": 50.0, "log": True},
                      {"path": "mpc.steps", "values": [10, 20]}],
             "objectives": ["mu_pos_m"], "constraints": ["status == ok", "max_pos_m <= 0.05"]}
    data = {**BASE, "trajectories": BASE["trajectories"][:1], "sweep": sweep}
    path = _write(tmp_path, data)
    out = tmp_path / "out"
    result = _cli("sweep", path, "--sim", "kinematic", "--out", out, "--workers", "2")
    assert result.returncode == 0, result.stderr
    study = optuna.load_study(study_name="tiny_sweep", storage=f"sqlite:///{out / 'study.db'}")
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 4
    # the first point is the config as written (its weight, its steps)
    assert study.trials[0].params == {"weights.end_effector": 10.0, "mpc.steps": 20}
    points = pd.read_csv(out / "points.csv")
    for trial in study.trials:  # the values told are the points' figures
        row = points[points["point"] == trial.number].iloc[0]
        assert trial.values[0] == pytest.approx(row["mu_pos_m"], rel=1e-12)
        assert trial.params["weights.end_effector"] == pytest.approx(row["weights.end_effector"])
    first = points[["weights.end_effector", "mpc.steps"]].values.tolist()
    data["sweep"]["trials"] = 6
    _write(tmp_path, data)
    result = _cli("sweep", path, "--sim", "kinematic", "--out", out, "--workers", "2", "--resume")
    assert result.returncode == 0, result.stderr
    assert "4 trials reused from trials.jsonl, 2 run" in result.stderr
    study = optuna.load_study(study_name="tiny_sweep", storage=f"sqlite:///{out / 'study.db'}")
    assert len(study.trials) == 6
    points = pd.read_csv(out / "points.csv")
    assert list(points["point"]) == list(range(6))
    assert points[["weights.end_effector", "mpc.steps"]].values.tolist()[:4] == first
    new = points[["weights.end_effector", "mpc.steps"]].values.tolist()[4:]
    assert all(p not in first for p in new)  # the resumed sampler does not repeat its draws
    assert (out / "best.yaml").is_file()


# --------------------------------------------------------------------------- Dask
def test_a_dask_worker_killed_mid_sweep_loses_nothing_and_duplicates_nothing(tmp_path, grid_run):
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    from wbmpc.evaluation.executors import DaskExecutor
    from wbmpc.evaluation.sweep import run_sweep

    cf = load_config_file(grid_run / "sweep.yaml")
    points = expand(cf)
    out = tmp_path / "out"
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      env={"PYTHONPATH": str(ROOT)}) as cluster, Client(cluster) as client:
        def kill_one(record, done, total):
            if killed:
                return
            busy = [addr for addr, keys in client.processing().items() if keys]
            if busy:
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)  # a worker dies with a trial on it
                killed.append(pid)

        result = run_sweep(cf.config.sweep, points, str(cf.path), sim="kinematic",
                           executor=DaskExecutor(cluster.scheduler_address), out_dir=out,
                           progress=kill_one)
    assert killed, "no worker was busy to kill"
    records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert len(records) == 8 and len({r["key"] for r in records}) == 8  # none lost, none twice
    assert all(r["status"] == "ok" for r in records)
    from wbmpc.evaluation.record_store import write_csv_atomic
    write_csv_atomic(result.table, tmp_path / "dask.csv")
    local = pd.read_csv(grid_run / "out" / "table1.csv")
    assert _accuracy(pd.read_csv(tmp_path / "dask.csv")[list(local.columns)]).equals(_accuracy(local))


def test_an_interrupted_sweep_keeps_its_trials_and_resume_completes_it(grid_run, tmp_path):
    import time
    out = tmp_path / "out"
    run = subprocess.Popen([sys.executable, "-m", "wbmpc.cli", "sweep", str(grid_run / "sweep.yaml"),
                            "--sim", "kinematic", "--out", str(out)], env=_env(),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "trials.jsonl").exists() or not (out / "trials.jsonl").read_text().strip():
        assert time.monotonic() < deadline and run.poll() is None, run.communicate()
        time.sleep(0.1)
    run.send_signal(signal.SIGINT)
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 130, stderr
    assert "interrupted by SIGINT" in stderr
    finished = len((out / "trials.jsonl").read_text().splitlines())
    assert 1 <= finished < 8
    result = _cli("sweep", grid_run / "sweep.yaml", "--sim", "kinematic", "--out", out, "--resume")
    assert result.returncode == 0, result.stderr
    assert f"resumed: {finished} trials reused from trials.jsonl, {8 - finished} run" in result.stderr
    local = pd.read_csv(grid_run / "out" / "table1.csv")
    assert _accuracy(pd.read_csv(out / "table1.csv")).equals(_accuracy(local))
    assert set(pd.read_csv(out / "points.csv")["config"]) == set(local["config"])


def test_report_and_replay_on_a_sweep_folder_point_to_its_kept_points(grid_run):
    out = grid_run / "out"
    before = (out / "report.md").read_text()
    for command in ("report", "replay"):
        result = CliRunner().invoke(main, [command, str(out)])
        assert result.exit_code == 2, result.output
        assert "the output of wbmpc sweep" in result.output and f"{out}/points/" in result.output
    assert (out / "report.md").read_text() == before  # the sweep's report is not overwritten
