"""The batch tool: bad input (exit 2, FILE:LINE:COL), outputs, resume, crash isolation, Dask."""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.resources import robots_dir
from wbmpc.evaluation.evaluate import TIMING_COLUMNS

from test_backends import _wheel

TINY = {
    "name": "tiny",
    "solvers": ["riccati"],
    "mpc": {"terminal_weight": 50.0},
    "recording": {"poses": 20},
    "trajectories": [
        {"name": f"dash_{i}", "approach_time": 0.6, "settle_time": 0.2, "tail_time": 0.1,
         "line": {"start": [0.0, 0.01 * i, 0.0], "end": [0.0, 0.01 * i - 0.02, 0.01],
                  "speed": 0.05, "ramp_time": 0.3}}
        for i in range(4)
    ],
}


def _write(folder: Path, data, name="cfg.yaml") -> Path:
    path = folder / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def _env():
    root = str(Path(__file__).resolve().parent.parent)
    return dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))


def _cli(*args, env=None, **kwargs):
    return subprocess.run([sys.executable, "-m", "wbmpc.cli", *map(str, args)], env=env or _env(),
                          capture_output=True, text=True, **kwargs)


# --------------------------------------------------------------------------- bad input
def _robot_copy(tmp_path, urdf_edit=None, spec_edit=None) -> Path:
    folder = tmp_path / "robot"
    shutil.copytree(robots_dir() / "mabi_mobile", folder)
    if urdf_edit:
        urdf = folder / "mabi_mobile.urdf"
        urdf.write_text(urdf_edit(urdf.read_text()))
    if spec_edit:
        spec = folder / "robot.yaml"
        spec.write_text(spec_edit(spec.read_text()))
    return folder / "robot.yaml"


def _swap_first_limit(text: str) -> str:
    # SH_FLE's limits swapped: lower > upper
    swapped = text.replace('lower="-3.14159" upper="0"', 'lower="0" upper="-3.14159"')
    assert swapped != text
    return swapped


BAD_CASES = {
    "malformed_yaml": ("name: x\nmpc: {horizon: 2.0\n", r"cfg.yaml:\d+:\d+: \(yaml\): malformed YAML"),
    "empty_file": ("", r"cfg.yaml:1:1: \(top level\): empty config file"),
    "top_level_list": ("- 1\n- 2\n", r"cfg.yaml:1:1: \(top level\): the top level must be a mapping"),
    "duplicate_key": ("name: a\nname: b\ntrajectories: []\n", r"cfg.yaml:2:1: .*duplicate key 'name'"),
    "unknown_key": (dict(TINY, colour="red"), r"cfg.yaml:\d+:1: colour: unknown key"),
    "wrong_type": (dict(TINY, mpc={"steps": "many"}), r"cfg.yaml:\d+:\d+: mpc.steps: .*valid integer"),
    "nan": ("name: x\nmpc:\n  horizon: .nan\ntrajectories:\n  - {name: a, line: {start: [0,0,0], end: [0,1,0]}}\n",
            r"cfg.yaml:3:12: mpc.horizon: must be a finite number"),
    "non_positive_horizon": (dict(TINY, mpc={"horizon": 0.0}), r"cfg.yaml:\d+:\d+: mpc.horizon: .*greater than 0"),
    "non_positive_rate": (dict(TINY, mpc={"rate_hz": -100}), r"cfg.yaml:\d+:\d+: mpc.rate_hz: .*greater than 0"),
    "unknown_solver": (dict(TINY, solvers=["riccati", "fancy"]),
                       r"cfg.yaml:\d+:\d+: solvers\[1\]: unknown solver 'fancy'; valid solvers: riccati, slq"),
    "unknown_robot": (dict(TINY, robot="robby"), r"cfg.yaml:\d+:\d+: robot: .*robby.*mabi_mobile"),
    "empty_trajectories": (dict(TINY, trajectories=[]), r"cfg.yaml:\d+:\d+: trajectories: .*at least 1"),
    "unknown_named_arm_configuration": (
        dict(TINY, initial_arm_configuration="paint"),
        r"cfg.yaml:\d+:\d+: initial_arm_configuration: .*robot.yaml has no named arm configuration "
        r"'paint'; named: spray_forward"),
    "arm_configuration_of_the_wrong_length": (
        dict(TINY, initial_arm_configuration=[0.0, -1.0]),
        r"cfg.yaml:\d+:\d+: initial_arm_configuration: 2 values for the 6 arm joints"),
    "arm_configuration_outside_the_limits": (
        dict(TINY, initial_arm_configuration=[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]),
        r"cfg.yaml:\d+:\d+: initial_arm_configuration: .*outside the limits of \['SH_FLE'\]"),
    "zero_length_line": (dict(TINY, trajectories=[{"name": "z", "line": {"start": [0, 0, 0], "end": [0, 0, 0]}}]),
                         r"cfg.yaml:\d+:\d+: trajectories\[0\].line: .*zero-length"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_exits_2_with_file_line_column_and_field(tmp_path, case):
    data, pattern = BAD_CASES[case]
    path = _write(tmp_path, data)
    result = CliRunner().invoke(main, ["evaluate", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert re.search(pattern, result.output), result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out" / "trials.jsonl").exists()  # nothing ran


def test_every_error_of_a_file_is_reported_at_once(tmp_path):
    data = dict(TINY, mpc={"horizon": -1.0, "steps": 0}, colour="red")
    result = CliRunner().invoke(main, ["validate", str(_write(tmp_path, data))])
    assert result.exit_code == 2
    for field in ("mpc.horizon", "mpc.steps", "colour"):
        assert f": {field}: " in result.output, result.output


def test_frame_not_in_model(tmp_path):
    spec = _robot_copy(tmp_path, spec_edit=lambda t: t.replace("end_effector_frame: ENDEFFECTOR",
                                                               "end_effector_frame: NOZZLE"))
    path = _write(tmp_path, dict(TINY, robot=str(spec.relative_to(tmp_path))))  # relative to the config
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 2
    assert re.search(r"cfg.yaml:\d+:\d+: robot: .*NOZZLE.*ENDEFFECTOR", result.output), result.output


def test_lower_above_upper_limit(tmp_path):
    spec = _robot_copy(tmp_path, urdf_edit=_swap_first_limit)
    path = _write(tmp_path, dict(TINY, robot=str(spec)))
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 2
    assert re.search(r"cfg.yaml:\d+:\d+: robot: .*lower.*upper", result.output), result.output


def test_missing_file_and_unwritable_output(tmp_path):
    result = CliRunner().invoke(main, ["evaluate", str(tmp_path / "nope.yaml")])
    assert result.exit_code == 2 and "nope.yaml: config file not found" in result.output
    blocker = tmp_path / "file"
    blocker.write_text("x")
    path = _write(tmp_path, TINY)
    result = CliRunner().invoke(main, ["evaluate", str(path), "--out", str(blocker / "out")])
    assert result.exit_code == 2 and "--out: cannot create the output folder" in result.output
    assert "Traceback" not in result.output


def test_validate_accepts_the_bundled_experiment():
    from wbmpc.resources import default_config_path
    result = CliRunner().invoke(main, ["validate", str(default_config_path())])
    assert result.exit_code == 0, result.output
    assert "ok (airbrush: 6 trajectories, 12 trials)" in result.output


def test_validate_accepts_every_bundled_config():
    """Every config the wheel ships (the collision study's folder too) is valid here: robot,
    meshes, scene, solvers, physics model."""
    from wbmpc.resources import configs_dir
    paths = sorted(configs_dir().glob("*.yaml")) + sorted(configs_dir().glob("collisions/*.yaml"))
    assert len(paths) >= 13
    result = CliRunner().invoke(main, ["validate", *map(str, paths)])
    assert result.exit_code == 0, result.output
    assert result.output.count("ok (") == len(paths)


def test_every_command_has_help():
    for command in ("evaluate", "compare", "validate", "solvers", "bench", "report", "sweep"):
        result = CliRunner().invoke(main, [command, "--help"])
        assert result.exit_code == 0 and len(result.output) > 200, command


# --------------------------------------------------------------------------- outputs
@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """An uninterrupted local run of TINY: the oracle for resume and Dask."""
    folder = tmp_path_factory.mktemp("reference")
    path = _write(folder, TINY)
    result = _cli("evaluate", path, "--out", folder / "out", "--workers", "2")
    assert result.returncode == 0, result.stderr
    return folder / "out"


def _table(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "table1.csv").drop(columns=TIMING_COLUMNS)


def test_outputs_of_evaluate(reference_run):
    lines = (reference_run / "trials.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert sorted(r["trajectory"] for r in records) == [f"dash_{i}" for i in range(4)]
    assert all(len(r["series"]["position_error_m"]) == 20 for r in records)
    assert all(r["blas_threads"] == 1 for r in records)  # trials are the unit of parallelism
    table = pd.read_csv(reference_run / "table1.csv")
    assert list(table["trajectory"]) == [f"dash_{i}" for i in range(4)]  # task order
    for column in ("config", "robot", "seed", "max_pos_m", "mpc_step_ms_p95", "qp_failures"):
        assert column in table
    report = (reference_run / "report.md").read_text()
    assert "## Table I: tiny" in report and "## Provenance" in report
    for needle in ("pin ", "coal ", "pybullet ", "qpsolvers ", "git commit", "config hash", "command"):
        assert needle in report, needle
    plots = sorted(p.name for p in (reference_run / "plots").iterdir())
    assert plots == ["tiny_base_collision.png", "tiny_clearance.png",
                     *[f"tiny_dash_{i}_motion.gif" for i in range(4)],
                     "tiny_riccati_errors.png", "tiny_riccati_wall.png"]


def test_report_rebuilds_the_same_table(reference_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(reference_run, copy)
    (copy / "table1.csv").unlink()
    (copy / "report.md").unlink()
    result = CliRunner().invoke(main, ["report", str(copy), "--no-plots"])
    assert result.exit_code == 0, result.output
    pd.testing.assert_frame_equal(_table(copy), _table(reference_run))
    assert (copy / "report.md").exists()


def test_resume_after_sigkill_runs_no_trial_twice(reference_run, tmp_path):
    path = _write(tmp_path, TINY)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "wbmpc.cli", "evaluate", str(path), "--out", str(out),
                             "--workers", "1"], env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    trials = out / "trials.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if trials.exists() and len(trials.read_text().splitlines()) >= 1:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = [json.loads(line)["key"] for line in trials.read_text().splitlines() if line.strip()]
    assert 1 <= len(before) < 4, "the kill must land part-way"
    with open(trials, "a") as f:  # a record cut off mid-write
        f.write('{"key": "truncated", "status": "o')
    result = _cli("evaluate", path, "--out", out, "--resume")
    assert result.returncode == 0, result.stderr
    keys = [json.loads(line)["key"] for line in trials.read_text().splitlines()]
    assert len(keys) == len(set(keys)) == 4  # every trial once, the truncated line dropped
    assert keys[:len(before)] == before  # the recorded ones were kept, not rerun
    pd.testing.assert_frame_equal(_table(out), _table(reference_run))


def test_resume_with_other_solvers_keeps_the_recorded_trials(reference_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference_run, out)
    before = (out / "trials.jsonl").read_text().splitlines()
    result = _cli("evaluate", _write(tmp_path, TINY), "--out", out, "--resume", "--solver", "slq",
                  "--no-plots")
    assert result.returncode == 0, result.stderr
    after = (out / "trials.jsonl").read_text().splitlines()
    assert after[:len(before)] == before  # riccati's trials are still on file, untouched
    assert sorted(json.loads(line)["solver"] for line in after[len(before):]) == ["slq"] * 4
    assert set(pd.read_csv(out / "table1.csv")["solver"]) == {"slq"}  # the table is this run's


def test_resume_after_adding_a_trajectory_runs_only_the_new_one(reference_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference_run, out)
    extra = dict(TINY["trajectories"][0], name="dash_new")
    grown = dict(TINY, trajectories=TINY["trajectories"] + [extra], gates={"mu_pos_m": 0.5})
    result = _cli("evaluate", _write(tmp_path, grown), "--out", out, "--resume", "--no-plots")
    assert result.returncode == 0, result.stderr
    records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert [r["trajectory"] for r in records[4:]] == ["dash_new"]  # the only trial that ran
    table = _table(out).drop(columns="config_hash")
    reference = _table(reference_run).drop(columns="config_hash")
    pd.testing.assert_frame_equal(table.iloc[:4], reference)
    # the same trajectory under another name is the same trial
    assert table.iloc[4].drop("trajectory").equals(reference.iloc[0].drop("trajectory"))


def test_trial_hash_changes_only_with_what_changes_the_trial():
    from wbmpc.evaluation.trial_tasks import trial_hash
    from wbmpc.evaluation.config import ExperimentConfig
    base = ExperimentConfig.model_validate(TINY)
    same = [dict(TINY, trajectories=TINY["trajectories"][:2]), dict(TINY, solvers=["slq"]),
            dict(TINY, gates={"mu_pos_m": 0.1}), dict(TINY, simulation={"seeds": [3, 4]}),
            dict(TINY, description="another run")]
    different = [dict(TINY, weights={"end_effector": 11.0}), dict(TINY, mpc={"terminal_weight": 5.0}),
                 dict(TINY, recording={"poses": 21}),
                 dict(TINY, trajectories=[dict(TINY["trajectories"][0], approach_time=0.7)])]
    for data in same:
        assert trial_hash(ExperimentConfig.model_validate(data), "dash_0") == trial_hash(base, "dash_0")
    for data in different:
        assert trial_hash(ExperimentConfig.model_validate(data), "dash_0") != trial_hash(base, "dash_0")


SEGFAULT_MODULE = '''
import ctypes
from wbmpc.solvers import SQPSolver


class CrashingSolver(SQPSolver):
    """Test-only: segfaults the process on its first solve."""

    def solve(self, x0, X, U):
        ctypes.string_at(0)
'''


def test_a_segfaulting_trial_is_recorded_and_the_others_complete(tmp_path):
    import test_backends
    wheel = _wheel(tmp_path, module=SEGFAULT_MODULE, name="wbmpc_crash_plugin",
                   entry="segfault = wbmpc_crash_plugin:CrashingSolver")
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                    "--target", str(target), str(wheel)], check=True)
    env = _env()
    env["PYTHONPATH"] = os.pathsep.join([str(target), env["PYTHONPATH"]])
    data = dict(TINY, solvers=["riccati", "segfault"], trajectories=TINY["trajectories"][:2])
    path = _write(tmp_path, data)
    result = _cli("evaluate", path, "--out", tmp_path / "out", "--workers", "2", "--no-plots", env=env)
    assert result.returncode == 3, result.stderr
    table = pd.read_csv(tmp_path / "out" / "table1.csv")
    status = dict(zip(table["trajectory"] + "/" + table["solver"], table["status"]))
    assert status == {"dash_0/riccati": "ok", "dash_0/segfault": "crashed",
                      "dash_1/riccati": "ok", "dash_1/segfault": "crashed"}
    assert "SIGSEGV" in (tmp_path / "out" / "report.md").read_text()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dask_executor_gives_the_same_table(reference_run, tmp_path):
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = _env()
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                           "--nthreads", "1", "--no-dashboard", "--name", f"w{len(procs)}"],
                                          env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        deadline = time.monotonic() + 60
        with Client(address, timeout="60s") as client:
            while len(client.scheduler_info()["workers"]) < 2:
                assert time.monotonic() < deadline, "dask workers did not start"
                time.sleep(0.2)
            assert len(client.scheduler_info()["workers"]) == 2
        path = _write(tmp_path, TINY)
        result = _cli("evaluate", path, "--out", tmp_path / "out", "--executor", "dask",
                      "--scheduler", address, "--no-plots")
        assert result.returncode == 0, result.stderr
        pd.testing.assert_frame_equal(_table(tmp_path / "out"), _table(reference_run))
    finally:
        for proc in procs[::-1]:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_reports_name_files_relative_to_the_working_directory(tmp_path):
    """No absolute path of this machine in report.md or provenance.json: the command is
    `wbmpc ...` and a config inside the working directory is named relative to it."""
    (tmp_path / "cfgs").mkdir()
    _write(tmp_path / "cfgs", dict(TINY, trajectories=TINY["trajectories"][:1]))
    result = _cli("evaluate", "cfgs/cfg.yaml", "--out", "out", "--no-plots", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    report = (tmp_path / "out" / "report.md").read_text()
    provenance = json.loads((tmp_path / "out" / "provenance.json").read_text())
    assert provenance["command"] == "wbmpc evaluate cfgs/cfg.yaml --out out --no-plots"
    assert "| tiny | cfgs/cfg.yaml |" in report
    assert "- BLAS: " in report and provenance["blas"]
    assert str(tmp_path) not in report and str(tmp_path) not in json.dumps(provenance)


def test_the_base_collision_plot_is_left_out_when_its_weight_is_zero(tmp_path):
    """A config without the base-collision term (weight 0) has a flat cost: no plot (matplotlib
    cannot draw a log scale over a constant), and the report is still written."""
    from wbmpc.evaluation import ExperimentConfig
    from wbmpc.evaluation.plots import plot_base_collision

    def config(weight):
        return ExperimentConfig.model_validate({
            **TINY, "weights": {**TINY.get("weights", {}), "base_collision": weight}})

    assert plot_base_collision(config(0.0), tmp_path) is None
    drawn = plot_base_collision(config(1e-3), tmp_path)
    assert drawn is not None and drawn.exists()


def test_counts_in_messages_agree_with_their_number(tmp_path):
    from wbmpc.evaluation.wording import counted
    assert [counted(n, "regression") for n in (0, 1, 2)] == ["0 regressions", "1 regression", "2 regressions"]
    assert counted(1, "trajectory") == "1 trajectory" and counted(6, "trajectory") == "6 trajectories"
    data = dict(TINY, trajectories=TINY["trajectories"][:1])
    result = CliRunner().invoke(main, ["validate", str(_write(tmp_path, data))])
    assert result.exit_code == 0 and "(tiny: 1 trajectory, 1 trial)" in result.output
