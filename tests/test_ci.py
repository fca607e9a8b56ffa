"""Accuracy reports for CI: baselines and regressions, JUnit / Markdown / timing outputs, resume
keyed on code and robot files, degraded trials, size limits, interrupts, a busy or failing
output folder, a Dask worker killed mid-trial."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import xmlschema
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.evaluation.trial_tasks import robot_files_hash
from wbmpc.resources import robots_dir

from test_cli import TINY, _cli, _env, _free_port, _write

SCHEMA = xmlschema.XMLSchema(Path(__file__).parent / "schemas" / "junit.xsd")
TWO = dict(TINY, trajectories=TINY["trajectories"][:2])


def _records(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "trials.jsonl").read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def baseline_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("baseline")
    path = _write(folder, TWO)
    result = _cli("evaluate", path, "--out", folder / "out", "--no-plots")
    assert result.returncode == 0, result.stderr
    return folder / "out"


# --------------------------------------------------------------------------- baselines
def test_an_identical_rerun_passes_against_its_baseline(baseline_run, tmp_path):
    path = _write(tmp_path, TWO)
    result = _cli("evaluate", path, "--out", tmp_path / "out", "--no-plots", "--baseline", baseline_run,
                  "--junit", tmp_path / "junit.xml", "--summary", tmp_path / "summary.md",
                  "--timing-json", tmp_path / "timing.json")
    assert result.returncode == 0, result.stderr
    assert "2 rows compared: 0 regressions, 0 improvements, 0 new, 0 missing" in result.stderr
    SCHEMA.validate(str(tmp_path / "junit.xml"))
    summary = (tmp_path / "summary.md").read_text()
    assert summary.startswith("## wbmpc evaluation: passed") and "(+0.000" not in summary
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert {e["name"] for e in timing} == {"tiny riccati: MPC update median", "tiny riccati: MPC update p95",
                                           "tiny riccati: QP median"}
    assert all(e["unit"] == "ms" and e["value"] > 0 for e in timing)
    diff = _cli("diff", baseline_run, tmp_path / "out")
    assert diff.returncode == 0 and "0 regressions" in diff.stdout


def test_a_deliberate_regression_fails_with_the_rows_named(baseline_run, tmp_path):
    worse = dict(TWO, weights={"end_effector": 1.0})  # a tenth of the tracking weight
    path = _write(tmp_path, worse)
    result = _cli("evaluate", path, "--out", tmp_path / "out", "--no-plots", "--baseline", baseline_run,
                  "--junit", tmp_path / "junit.xml", "--summary", tmp_path / "summary.md")
    assert result.returncode == 1, result.stderr
    assert "regression: tiny/dash_0/riccati/seed 0/kinematic: mu_pos_m" in result.stderr
    assert "regression: tiny/dash_1/riccati/seed 0/kinematic: mu_pos_m" in result.stderr
    SCHEMA.validate(str(tmp_path / "junit.xml"))
    junit = (tmp_path / "junit.xml").read_text()
    assert 'classname="tiny.regression"' in junit and "<failure" in junit
    assert "❌" in (tmp_path / "summary.md").read_text()
    # wbmpc diff on the two folders says the same, with the tolerances of configs.json
    diff = _cli("diff", baseline_run, tmp_path / "out", "--summary", tmp_path / "diff.md")
    assert diff.returncode == 1 and "regression: tiny/dash_0/riccati/seed 0/kinematic: mu_pos_m" in diff.stdout
    # and a tolerance wide enough passes it
    lenient = _cli("diff", baseline_run, tmp_path / "out", "--position-tol", "1", "--rotation-tol", "90")
    assert lenient.returncode == 0, lenient.stdout


def test_diff_lists_new_and_missing_rows_and_refuses_a_folder_without_a_table(baseline_run, tmp_path):
    table = pd.read_csv(baseline_run / "table1.csv")
    current = table.copy()
    current.loc[1, "trajectory"] = "dash_new"
    current.loc[0, "mu_pos_m"] *= 0.5
    current.to_csv(tmp_path / "table1.csv", index=False)
    diff = _cli("diff", baseline_run / "table1.csv", tmp_path / "table1.csv")
    assert diff.returncode == 1, diff.stdout  # a row of the covered config, solver and plant is gone
    assert "new row (not in the baseline): tiny/dash_new/riccati/seed 0/kinematic" in diff.stdout
    assert "missing row (in the baseline, not run): tiny/dash_1/riccati/seed 0/kinematic" in diff.stdout
    assert "improvement: tiny/dash_0/riccati/seed 0/kinematic: mu_pos_m" in diff.stdout
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = _cli("diff", empty, baseline_run)
    assert bad.returncode == 2 and "no table1.csv here" in bad.stderr and "Traceback" not in bad.stderr


def _variant(table: pd.DataFrame, case: str) -> pd.DataFrame:
    table = table.copy()
    if case == "row missing":  # the baseline has a row the run does not
        extra = table.iloc[[0]].copy()
        extra["trajectory"] = "dash_9"
        return pd.concat([table, extra], ignore_index=True)
    if case == "row new":  # the run has a row the baseline does not
        return table.iloc[[0]]
    if case == "out of scope":  # a solver the run did not run
        extra = table.iloc[[0]].copy()
        extra["solver"] = "slq"
        return pd.concat([table, extra], ignore_index=True)
    if case == "below tolerance":
        table.loc[0, "mu_pos_m"] *= 1.01
        return table
    if case == "above tolerance":  # the run looks twice as bad as the baseline
        table.loc[0, "mu_pos_m"] *= 0.5
        return table
    if case == "column missing":
        return table.drop(columns=["mu_rot_deg"])
    raise AssertionError(case)


@pytest.mark.parametrize("case, code, junit_failures, first_line, words", [
    ("row missing", 1, 1, "## wbmpc evaluation: FAILED: 1 missing row",
     "missing row (in the baseline, not run): tiny/dash_9/riccati/seed 0/kinematic"),
    ("row new", 0, 0, "## wbmpc evaluation: passed", "new row (not in the baseline): tiny/dash_1"),
    ("out of scope", 0, 0, "## wbmpc evaluation: passed", "1 baseline row of configs, solvers or plants"),
    ("below tolerance", 0, 0, "## wbmpc evaluation: passed", "2 rows compared: 0 regressions"),
    ("above tolerance", 1, 1, "## wbmpc evaluation: FAILED: 1 regression", "regression: tiny/dash_0"),
    ("column missing", 2, None, None, "columns ['mu_rot_deg'] are missing"),
    ("not a CSV", 2, None, None, "not a CSV table"),
])
def test_exit_code_junit_and_summary_agree_on_every_baseline_case(baseline_run, tmp_path, case, code,
                                                                   junit_failures, first_line, words):
    baseline = tmp_path / "baseline.csv"
    if case == "not a CSV":
        baseline.write_bytes(bytes(range(256)) * 8)
    else:
        _variant(pd.read_csv(baseline_run / "table1.csv"), case).to_csv(baseline, index=False)
    path = _write(tmp_path, TWO)
    junit, summary = tmp_path / "junit.xml", tmp_path / "summary.md"
    run = _cli("evaluate", path, "--out", tmp_path / "out", "--no-plots", "--baseline", baseline,
               "--junit", junit, "--summary", summary)
    assert run.returncode == code, run.stderr
    assert words in run.stderr, run.stderr
    if junit_failures is None:  # refused before any trial: nothing written
        assert "Traceback" not in run.stderr and not junit.exists()
        assert "pandas" not in run.stderr and "codec" not in run.stderr
        return
    SCHEMA.validate(str(junit))
    root = __import__("xml.etree.ElementTree", fromlist=["parse"]).parse(junit).getroot()
    assert int(root.get("failures")) == junit_failures
    text = summary.read_text()
    assert text.splitlines()[0] == first_line
    assert "(+0.000" not in text and "(-0.000" not in text
    if junit_failures:
        assert "❌" in text or "missing row" in text


def test_junit_reports_failed_trials_and_gates_and_validates(tmp_path):
    data = dict(TWO, gates={"mu_pos_m": 1e-9})
    path = _write(tmp_path, data)
    result = _cli("evaluate", path, "--out", tmp_path / "out", "--no-plots", "--junit", tmp_path / "j.xml")
    assert result.returncode == 1
    SCHEMA.validate(str(tmp_path / "j.xml"))
    root = xmlschema.XMLResource(str(tmp_path / "j.xml")).root
    assert root.get("tests") == "4" and root.get("failures") == "2"
    messages = [f.get("message") for f in root.iter("failure")]
    assert any("mu_pos_m = " in m and "> gate 1e-09" in m for m in messages)


# --------------------------------------------------------------------------- resume keys
def _robot_config(tmp_path) -> Path:
    robot = tmp_path / "robot"
    shutil.copytree(robots_dir() / "mabi_mobile", robot)
    return _write(tmp_path, dict(TWO, robot=str(robot / "robot.yaml")))


def test_the_robot_hash_follows_the_files_contents_not_their_folder(tmp_path):
    """A copy of the robot elsewhere (another clone, another venv) keeps the hash, so --resume
    there reuses what was recorded; an edit changes it."""
    bundled = robot_files_hash("mabi_mobile")
    copies = []
    for where in ("a", "b/c"):
        shutil.copytree(robots_dir() / "mabi_mobile", tmp_path / where)
        copies.append(robot_files_hash(str(tmp_path / where / "robot.yaml")))
    assert copies == [bundled, bundled] and bundled != "unreadable"
    urdf = tmp_path / "a" / "mabi_mobile.urdf"
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    assert robot_files_hash(str(tmp_path / "a" / "robot.yaml")) not in (bundled, "unreadable")
    assert robot_files_hash(str(tmp_path / "b" / "c" / "robot.yaml")) == bundled


def test_resume_reuses_everything_when_nothing_changed_and_reruns_after_a_urdf_edit(tmp_path):
    path = _robot_config(tmp_path)
    out = tmp_path / "out"
    assert _cli("evaluate", path, "--out", out, "--no-plots").returncode == 0
    first = _records(out)
    again = _cli("evaluate", path, "--out", out, "--no-plots", "--resume")
    assert again.returncode == 0, again.stderr
    assert "resumed: 2 trials reused from trials.jsonl, 0 run" in again.stderr
    assert _records(out) == first  # nothing ran, nothing was written twice
    urdf = tmp_path / "robot" / "mabi_mobile.urdf"
    urdf.write_text(urdf.read_text().replace('<robot name="mabi_mobile">', '<robot name="mabi_mobile">\n  <!-- edited -->'))
    edited = _cli("evaluate", path, "--out", out, "--no-plots", "--resume")
    assert edited.returncode == 0, edited.stderr
    assert "resumed: 0 trials reused from trials.jsonl, 2 run (robot files changed: 2)" in edited.stderr
    assert "robot files changed: 2" in (out / "report.md").read_text()
    records = _records(out)
    assert len(records) == 4 and len({r["robot_hash"] for r in records}) == 2


# --------------------------------------------------------------------------- status, bad input
def test_a_trial_whose_updates_all_fail_is_degraded_and_fails_the_run(tmp_path):
    data = dict(TWO, trajectories=TWO["trajectories"][:1], solvers=["daqp"],
                mpc={"terminal_weight": 50.0, "qp": {"time_limit_s": 1e-9}})
    result = _cli("evaluate", _write(tmp_path, data), "--out", tmp_path / "out", "--no-plots")
    assert result.returncode == 3 and "trial degraded: tiny/dash_0/daqp/seed 0" in result.stderr
    allowed = dict(data, gates={"allow_degraded": True})
    result = _cli("evaluate", _write(tmp_path, allowed, "b.yaml"), "--out", tmp_path / "b", "--no-plots")
    assert result.returncode == 0, result.stderr
    assert pd.read_csv(tmp_path / "b" / "table1.csv")["status"].tolist() == ["degraded"]


@pytest.mark.parametrize("mutate, expected", [
    (lambda d: d.update(solvers=[]), r"solvers: .*at least 1 item"),
    (lambda d: d.update(trajectories=[]), r"trajectories: List should have at least 1 item"),
    (lambda d: d["trajectories"][0].pop("line") and d["trajectories"][0].update(
        circle={"center": [0, 0, 0], "radius": 0.1, "axis_1": [0, 1, 0], "axis_2": [0, 2, 0]}),
     r"trajectories\[0\].*circle axes .* are parallel"),
    (lambda d: d["trajectories"][0].pop("line") and d["trajectories"][0].update(
        circle={"center": [0, 0, 0], "radius": 0.1, "axis_1": [0, 0, 0]}), r"circle axes must be non-zero"),
    (lambda d: d.update(mpc={"horizon": 1.0, "dt": 2 ** -10}), r"mpc: horizon / dt = 1024 stages; at most 400"),
    (lambda d: d.update(mpc={"steps": 10 ** 9}), r"mpc.steps: Input should be less than or equal to 400"),
    (lambda d: d.update(recording={"poses": 10 ** 8}), r"recording.poses: Input should be less than or equal to 100000"),
    (lambda d: d.update(simulation={"seeds": list(range(2000))}), r"simulation.seeds: .*at most 1000"),
    (lambda d: d["trajectories"][0]["line"].update(speed=1e-9),
     r"trajectories\[0\]: .*lasts .* s of simulated time; at most 3600 s"),
])
def test_bad_sizes_and_degenerate_geometry_are_refused_naming_the_field(tmp_path, mutate, expected):
    import re
    data = json.loads(json.dumps(TWO))
    mutate(data)
    result = CliRunner().invoke(main, ["validate", str(_write(tmp_path, data))])
    assert result.exit_code == 2, result.output
    assert re.search(expected, result.output), result.output
    assert "Traceback" not in result.output and not (result.exception and not isinstance(result.exception, SystemExit))


# --------------------------------------------------------------------------- interrupts, busy, failing folder
LONGER = dict(TINY, trajectories=[dict(t, approach_time=5.0) for t in TINY["trajectories"]])
# a run that outlasts another's start-up (a kinematic trial runs at 20x real time: 1.5 s each)
LONGEST = dict(TINY, trajectories=[dict(t, approach_time=30.0) for t in TINY["trajectories"]])


def _start(tmp_path, *extra, data=LONGER):
    path = _write(tmp_path, data)
    return subprocess.Popen([sys.executable, "-m", "wbmpc.cli", "evaluate", str(path), "--out",
                             str(tmp_path / "out"), "--no-plots", *map(str, extra)],
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_records(folder: Path, n: int, proc, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (folder / "trials.jsonl").exists() and len(_records(folder)) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("no trial finished in time")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_run_keeps_its_trials_reports_them_and_resumes(tmp_path, sig, code):
    proc = _start(tmp_path)
    _wait_for_records(tmp_path / "out", 1, proc)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert f"interrupted by {sig.name}" in stderr
    kept = _records(tmp_path / "out")
    assert 1 <= len(kept) < 4
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"interrupted by {sig.name}: {len(kept)} of 4 trials finished" in report
    assert len(pd.read_csv(tmp_path / "out" / "table1.csv")) == len(kept)
    resumed = _cli("evaluate", tmp_path / "cfg.yaml", "--out", tmp_path / "out", "--no-plots", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    records = _records(tmp_path / "out")
    assert len(records) == 4 and len({r["key"] for r in records}) == 4  # none twice
    assert [r["key"] for r in records[:len(kept)]] == [r["key"] for r in kept]


def test_a_second_run_on_the_same_folder_is_refused_while_the_first_runs(tmp_path):
    first = _start(tmp_path, data=LONGEST)
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "out" / ".wbmpc.lock").exists():
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.05)
        time.sleep(0.5)
        second = _cli("evaluate", tmp_path / "cfg.yaml", "--out", tmp_path / "out", "--no-plots")
        assert first.poll() is None, "the first run ended before the second started"
        assert second.returncode == 2
        assert f"another wbmpc run (pid {first.pid}) is writing to this folder" in second.stderr
    finally:
        first.terminate()
        first.communicate(timeout=60)
    # once the first is gone, the folder is free again
    assert _cli("evaluate", tmp_path / "cfg.yaml", "--out", tmp_path / "out", "--no-plots",
                "--resume").returncode == 0


def test_a_failing_write_mid_run_ends_with_a_clear_error_and_keeps_the_written_records(tmp_path, monkeypatch):
    import errno

    from wbmpc.evaluation import record_store

    original = record_store.RecordStore.append
    calls = {"n": 0}

    def full_disk(self, record):  # the second record hits a full disk
        calls["n"] += 1
        if calls["n"] >= 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
        original(self, record)

    monkeypatch.setattr(record_store.RecordStore, "append", full_disk)
    path = _write(tmp_path, TINY)
    result = CliRunner().invoke(main, ["evaluate", str(path), "--out", str(tmp_path / "out"), "--no-plots"])
    assert result.exit_code == 4, result.output
    assert f"{tmp_path / 'out' / 'trials.jsonl'}: cannot write: No space left on device" in result.output
    assert "Traceback" not in result.output
    kept = _records(tmp_path / "out")
    assert len(kept) == 1 and kept[0]["status"] == "ok"  # the record written before is intact


# --------------------------------------------------------------------------- Dask
def test_a_dask_worker_killed_mid_trial_costs_nothing(tmp_path):
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = _env()
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        for name in ("w1", "w2"):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                           "--nthreads", "1", "--no-dashboard", "--name", name, "--no-nanny"],
                                          env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          start_new_session=True))
        from distributed import Client
        deadline = time.monotonic() + 60
        with Client(address, timeout="60s") as client:
            while len(client.scheduler_info()["workers"]) < 2:
                assert time.monotonic() < deadline, "dask workers did not start"
                time.sleep(0.2)
            w1 = next(a for a, info in client.scheduler_info()["workers"].items() if info["name"] == "w1")
            run = _start(tmp_path, "--executor", "dask", "--scheduler", address)
            while not client.processing().get(w1):  # w1 is running a trial
                assert time.monotonic() < deadline + 60 and run.poll() is None, "w1 got no trial"
                time.sleep(0.05)
            time.sleep(0.5)
            os.killpg(procs[1].pid, signal.SIGKILL)  # worker w1 dies mid-trial
        stdout, stderr = run.communicate(timeout=300)
        assert run.returncode == 0, stderr
        records = _records(tmp_path / "out")
        assert len(records) == 4 and len({r["key"] for r in records}) == 4  # none lost, none twice
        assert all(r["status"] == "ok" for r in records)
    finally:
        for proc in procs[::-1]:
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
