"""Trials as units of batch work: tasks, their resume keys, and the records they produce.

A :class:`TrialTask` is one (config, trajectory, solver, seed, plant). :func:`run_task` runs it
and returns a JSON-able *record*: the Table I row plus the time series the plots need. A task
that raises gives a record with status ``error``; this is the layer that catches broadly (the
executors of :mod:`wbmpc.evaluation.executors` turn a crashed process into a ``crashed`` record).
"""

from __future__ import annotations

import functools
import hashlib
import json
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import WbmpcError
from ..model.robot import resolve_robot_spec_path, robot_description_files
from .config import ExperimentConfig, canonical_dump, config_hash
from .record_store import encode_motion
from .statistics import median_p95, table1_statistics

__all__ = ["TrialTask", "make_tasks", "run_task", "failed_record", "task_key", "trial_hash",
           "source_hash", "robot_files_hash", "rerun_reason"]


@dataclass(frozen=True)
class TrialTask:
    """One closed-loop trial to run.

    Attributes:
        config: The validated config (paths already resolved).
        config_path: Where it came from (for reports).
        trajectory, solver, seed, sim: What to run.
        index: Position in the batch (tables are sorted by it, whatever the finishing order).
    """

    config: ExperimentConfig
    config_path: str
    trajectory: str
    solver: str
    seed: int
    sim: str
    index: int
    gui: bool = False

    @property
    def config_hash(self) -> str:
        return config_hash(self.config)

    @property
    def hashes(self) -> dict[str, str]:
        """What the trial's result depends on: the config (:func:`trial_hash`), wbmpc's own
        code (:func:`source_hash`) and the robot's files (:func:`robot_files_hash`)."""
        return {"trial_hash": trial_hash(self.config, self.trajectory),
                "source_hash": source_hash(), "robot_hash": robot_files_hash(self.config.robot)}

    @property
    def key(self) -> str:
        h = self.hashes
        return task_key(f"{h['trial_hash']}-{h['source_hash'][:8]}-{h['robot_hash'][:8]}",
                        self.trajectory, self.solver, self.seed, self.sim)

    @property
    def identity(self) -> tuple:
        """The trial regardless of what it depends on: config name, trajectory, solver, seed,
        plant."""
        return (self.config.name, self.trajectory, self.solver, self.seed, self.sim)


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """Hash of the Python sources of the wbmpc package that runs (checkout or installed)."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=64)
def _files_hash(files: tuple[tuple[str, float, int], ...]) -> str:
    """Hash of the files' names (not their folders) and contents, in the order given. The
    (path, modification time, size) stamps are the cache's key: a file is read again only
    when its stamp changes."""
    digest = hashlib.sha256()
    for name, _, _ in files:
        path = Path(name)
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def robot_files_hash(robot: str) -> str:
    """Hash of the contents, and the file names, of every file the robot is read from (spec,
    URDFs, meshes; see :func:`~wbmpc.model.robot.robot_description_files`), in their sorted
    order; ``unreadable`` if they cannot be read.

    Not their folders: the same robot in another clone or virtual environment (a bundled
    robot, or meshes from an installed package) has the same hash, so ``--resume`` there
    reuses what was recorded here. Each file is read once per process while its modification
    time and size stay the same."""
    try:
        files = robot_description_files(robot)
        stamps = tuple((str(p), p.stat().st_mtime, p.stat().st_size) for p in files)
        return _files_hash(stamps)
    except (WbmpcError, OSError):
        return "unreadable"


def rerun_reason(task: TrialTask, previous: dict | None) -> str:
    """Why a recorded trial of the same identity was not reused for ``task`` (or that there was
    none)."""
    if previous is None:
        return "not run before"
    if "source_hash" not in previous:
        return "recorded by a wbmpc without code hashes"
    h = task.hashes
    reasons = [why for field, why in (("trial_hash", "config changed"),
                                      ("source_hash", "wbmpc's code changed"),
                                      ("robot_hash", "robot files changed"))
               if previous.get(field) != h[field]]
    return ", ".join(reasons) or "recorded with another key"


def trial_hash(config: ExperimentConfig, trajectory: str) -> str:
    """Short hash of everything in ``config`` that can change the trial of ``trajectory``.

    The config's canonical JSON without what the trial key names separately or what cannot
    change a trial: the other trajectories, the solver list, the seed list, the plant
    (``simulation.engine``), the gates (but ``gates.degraded_share``, which sets a trial's
    status) and the description. So adding a trajectory, a solver or a seed to a config, or
    tightening a gate, keeps the recorded trials valid for ``--resume``; changing a weight or the
    trajectory itself does not. A trajectory read from a poses file, a mesh obstacle and a
    hardware profile are keyed by their files' contents (editing a file invalidates its trials;
    moving it does not).
    """
    data = canonical_dump(config)
    degraded_share = data["gates"]["degraded_share"]
    for field in ("solvers", "gates", "description"):
        data.pop(field, None)
    data["degraded_share"] = degraded_share
    data["simulation"].pop("seeds", None)
    data["simulation"].pop("engine", None)
    data["trajectories"] = [t for t in data["trajectories"] if t["name"] == trajectory]
    for t in data["trajectories"]:
        if t.get("path"):
            try:
                t["path"] = {"sha256": hashlib.sha256(Path(t["path"]["file"]).read_bytes()).hexdigest()}
            except OSError:
                pass  # unreadable now: keyed by its name (the trial itself reports the problem)
    for obstacle in (data.get("environment") or {}).get("obstacles", []):
        if obstacle.get("file"):  # a mesh: keyed by its content, like a poses file
            try:
                obstacle["file"] = hashlib.sha256(Path(obstacle["file"]).read_bytes()).hexdigest()
            except OSError:
                pass
    hardware = data.get("hardware")
    if hardware and hardware.get("profile"):  # a profile: keyed by its content
        try:
            profile = (resolve_robot_spec_path(config.robot).parent / "hardware.yaml"
                       if hardware["profile"] == "robot" else Path(hardware["profile"]))
            hardware["profile"] = hashlib.sha256(profile.read_bytes()).hexdigest()
        except (OSError, WbmpcError):
            pass  # unreadable now: keyed by its name (the config check reports it)
    blob = json.dumps(data, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def task_key(trial_hash_: str, trajectory: str, solver: str, seed: int, sim: str) -> str:
    """Identity of a trial for ``--resume``: same trial hash (:func:`trial_hash`), trajectory,
    solver, seed and plant."""
    return f"{trial_hash_}/{trajectory}/{solver}/{seed}/{sim}"


def make_tasks(configs: list[tuple[str, ExperimentConfig]], solvers: list[str] | None = None,
               sim: str | None = None) -> list[TrialTask]:
    """Every trajectory x solver x seed of every config (``solvers`` overrides the configs')."""
    tasks = []
    for path, config in configs:
        engine = sim or config.simulation.engine
        for trajectory in config.trajectories:
            for solver in solvers or config.solvers:
                for seed in config.simulation.seeds:
                    tasks.append(TrialTask(config, str(path), trajectory.name, solver, int(seed),
                                           engine, len(tasks)))
    return tasks


def _base_record(task: TrialTask) -> dict:
    return {"key": task.key, **task.hashes, "index": task.index, "config": task.config.name,
            "config_path": task.config_path, "config_hash": task.config_hash,
            "robot": task.config.robot, "trajectory": task.trajectory, "solver": task.solver,
            "seed": task.seed, "sim": task.sim}


def failed_record(task: TrialTask, status: str, error: str) -> dict:
    """Record of a trial that produced no result (``error``, ``crashed``)."""
    record = _base_record(task)
    record.update({"status": status, "error": error, "qp_failures": 0,
                   **table1_statistics(np.array([]), np.array([])), "series": None})
    return record


def qp_summary(trial) -> dict:
    """What the QP solves of a trial returned (record field ``qp``; see
    :func:`~wbmpc.evaluation.evaluate.solver_summary`): updates, solved QPs, the median of
    the backend's iterations (-1: not reported), the largest primal residual, duality gap
    and plan bound violation over the solved QPs, the updates with an active input bound and
    with an active joint bound (and any), and the medians of the gains' and the QP refresh's
    times [ms]. NaN where a figure does not exist (the built-in solvers have no QP)."""
    stats = trial.qp_stats
    solved = stats[stats[:, 0] > 0] if len(stats) else np.zeros((0, 9))

    def largest(column: int) -> float:
        values = solved[:, column]
        values = values[np.isfinite(values)]
        return float(values.max()) if len(values) else float("nan")

    def median(values) -> float:
        return float(np.median(values)) if len(values) else float("nan")

    return {
        "updates": int(len(stats)), "solved": int(len(solved)),
        "iterations_median": median(solved[:, 1]),
        "primal_residual_max": largest(2), "duality_gap_max": largest(3),
        "bound_violation_max": largest(4),
        "input_active_updates": int((solved[:, 5] > 0).sum()),
        "joint_active_updates": int((solved[:, 6] > 0).sum()),
        "active_updates": int(((solved[:, 5] + solved[:, 6]) > 0).sum()),
        "constraint_active_updates": int((solved[:, 7] > 0).sum()),
        "max_slack_m": largest(8),
        "gains_ms_median": median(trial.gains_ms),
        "transcription_ms_median": median(trial.transcription_ms),
    }


def run_task(task: TrialTask) -> dict:
    """Run one trial and return its record (never raises).

    BLAS runs single-threaded inside a trial: trials are the unit of parallelism, and two
    trials whose dense QP backends each spread OpenBLAS over every core slow each other down
    about 2x (daqp at N = 20: 9.5 ms per update with two trials at once, 4.9 ms with one BLAS
    thread each, 4.9 ms alone). The record's ``blas_threads`` says what the trial ran with.
    """
    from threadpoolctl import threadpool_info, threadpool_limits

    from ..jit import is_compiled
    from .trial import run_trial

    try:
        config = task.config
        trajectory = next(t for t in config.trajectories if t.name == task.trajectory)
        with threadpool_limits(limits=1, user_api="blas"):
            blas_threads = max((pool["num_threads"] for pool in threadpool_info()
                                if pool["user_api"] == "blas"), default=1)
            trial = run_trial(config, trajectory, task.solver, seed=task.seed, sim=task.sim,
                              gui=task.gui)
    except Exception as err:  # the batch layer: a failed trial is a record, not a crash
        return failed_record(task, "error", f"{type(err).__name__}: {err}\n{traceback.format_exc()}")
    record = _base_record(task)
    step_median, step_p95 = median_p95(trial.update_ms)
    qp_median, _ = median_p95(trial.qp_ms)
    record.update({
        "status": trial.status, "error": "",
        **table1_statistics(trial.position_errors, trial.rotation_errors),
        "qp_failures": int(trial.qp_failures), "scored_window": trial.scored_window,
        "mpc_step_ms_median": step_median, "mpc_step_ms_p95": step_p95, "qp_ms_median": qp_median,
        **trial.extra_metrics,
        "qp": qp_summary(trial),
        "sim_time_s": trial.sim_time_s, "wall_time_s": trial.wall_time_s,
        "blas_threads": int(blas_threads), "compiled": is_compiled(),
        "series": {
            "time_s": trial.record_times[:len(trial.position_errors)].tolist(),
            "position_error_m": trial.position_errors.tolist(),
            "rotation_error_deg": trial.rotation_errors.tolist(),
            "ee_position_m": trial.ee_positions.tolist(),
            "reference_position_m": trial.reference_positions.tolist(),
            "ee_position_est_m": trial.ee_positions_est.tolist(),
            "heading_frame": trial.heading_frame.tolist(),
            "update_ms": np.round(trial.update_ms, 4).tolist(),
            "qp_ms": np.round(trial.qp_ms, 4).tolist(),
            "qp_solved": [int(v) for v in trial.qp_stats[:, 0]] if len(trial.qp_stats) else [],
            "blocked_spans": [list(span) for span in trial.blocked_spans],
        },
        "motion": (encode_motion(config.recording.motion_hz, trial.motion_times, trial.motion_states)
                   if len(trial.motion_times) else None),
    })
    return record
