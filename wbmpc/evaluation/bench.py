"""Benchmark of one MPC update: median / p95 wall time, split into linearisation and solve.

Runs the closed loop of the config's first trajectory (the approach to the line, long enough for
the requested number of updates) in the chosen plant — the kinematic one, or PyBullet with the
config's state-estimation noise — and times every update after a short warm-up, for several
horizon discretisations N over the same horizon. Timings are wall-clock ``time.perf_counter``
on the current machine; only the MPC update is timed, not the plant.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..model.robot import Robot
from ..jit import is_compiled
from .builders import build_robot
from .compilation import warm_up
from .config import ExperimentConfig, config_hash
from .provenance import machine_description
from .record_store import RecordStore
from .statistics import median_p95
from .trial import run_trial

__all__ = ["bench_table", "benchmark", "pinocchio_floor_ms", "result_key", "run_benchmarks"]


def pinocchio_floor_ms(robot: Robot, N: int, repeats: int = 30) -> np.ndarray:
    """The pinocchio work an update cannot avoid, timed: per repeat, one Python loop over N
    nodes of ``computeJointJacobians``, ``updateFramePlacement``, ``getFrameJacobian`` (LOCAL)
    and ``dIntegrate`` (ARG0 and ARG1) on the robot's model; returns the ``repeats`` times [ms]."""
    model, data, frame = robot.model, robot.model.createData(), robot.ee_frame_id
    rng = np.random.default_rng(0)
    Q = [robot.configuration(base_xyz=rng.uniform(-1, 1, 3), base_yaw=rng.uniform(-3, 3),
                             arm=rng.uniform(robot.arm_q_lower, robot.arm_q_upper)) for _ in range(N)]
    V = [rng.normal(0.0, 0.01, robot.nv) for _ in range(N)]
    local, arg0, arg1 = pin.ReferenceFrame.LOCAL, pin.ArgumentPosition.ARG0, pin.ArgumentPosition.ARG1
    times = np.empty(repeats)
    for r in range(repeats):
        tic = time.perf_counter()
        for q, v in zip(Q, V):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, frame)
            pin.getFrameJacobian(model, data, frame, local)
            pin.dIntegrate(model, q, v, arg0)
            pin.dIntegrate(model, q, v, arg1)
        times[r] = (time.perf_counter() - tic) * 1e3
    return times


def benchmark(config: ExperimentConfig, steps_list=(10, 20, 40, 80), solver: str = "riccati",
              updates: int = 300, warmup: int = 20, sim: str | None = None) -> Iterator[dict]:
    """Yield one result dict per N, as soon as it is measured.

    ``sim``: the plant (default: the config's ``simulation.engine``). Keys: N, solver, sim,
    updates, horizon_s, config_hash, machine, compiled, update_ms_*, linearize_ms_*,
    solve_ms_*, qp_ms_* (the LQ solve; a QP backend's call alone), gains_ms_* and
    transcription_ms_* (a QP backend's gains and QP refresh) (``_median`` and ``_p95`` of each,
    in ms over ``updates`` MPC updates after ``warmup``); for a QP backend ``active_share`` (the
    share of the timed updates with an active hard bound) and ``qp_iterations_median``; ``floor_ms`` (the median of :func:`pinocchio_floor_ms`, 30 repeats just
    before and 30 just after the timed trial), ``update_over_floor`` and ``compile_s`` (the
    kernels' compilation or cache load before the first N, :func:`~wbmpc.evaluation.compilation.warm_up`).
    A config with obstacles and their cost adds ``update_ms_median_without_obstacles`` (the same
    trial without the obstacle term, timed right after), ``update_over_floor_without_obstacles``,
    ``obstacle_ms`` (the difference) and ``obstacles`` (how many).
    """
    trajectory = config.trajectories[0]
    duration = (updates + warmup + 1) / config.mpc.rate_hz
    # the approach to the line, stretched to the requested number of updates; the trial stops there
    trajectory = trajectory.model_copy(update={"approach_time": duration, "settle_time": 0.0,
                                               "tail_time": 0.0})
    hash_, machine = config_hash(config), machine_description()
    sim = sim or config.simulation.engine
    robot = build_robot(config)
    compile_s = warm_up([(config, solver)])
    for N in steps_list:
        cfg = config.model_copy(update={"mpc": config.mpc.model_copy(update={"steps": int(N)})})
        floor_before = pinocchio_floor_ms(robot, int(N))
        trial = run_trial(cfg, trajectory, solver, robot=robot, sim=sim, until_s=duration)
        floor = float(np.median(np.concatenate([floor_before, pinocchio_floor_ms(robot, int(N))])))
        timed = {name: values[warmup:warmup + updates] for name, values in
                 (("update", trial.update_ms), ("linearize", trial.linearize_ms),
                  ("solve", trial.solve_ms), ("qp", trial.qp_ms), ("gains", trial.gains_ms),
                  ("transcription", trial.transcription_ms))}
        result = {"N": int(N), "solver": solver, "sim": sim, "updates": int(len(timed["update"])),
                  "horizon_s": float(config.mpc.horizon), "config_hash": hash_, "machine": machine,
                  "compiled": is_compiled()}
        for name, values in timed.items():
            result[f"{name}_ms_median"], result[f"{name}_ms_p95"] = median_p95(values)
        result.update(floor_ms=floor, update_over_floor=result["update_ms_median"] / floor,
                      compile_s=compile_s)
        stats = trial.qp_stats[warmup:warmup + updates]
        if len(stats) and np.isfinite(stats[:, 2]).any():  # a QP backend: how often bounds bound
            result["active_share"] = float(((stats[:, 5] + stats[:, 6]) > 0).mean())
            result["qp_iterations_median"] = float(np.median(stats[:, 1]))
        if cfg.environment is not None and cfg.environment.cost:
            # the same trial without the obstacle term (the obstacles stay in the plant), timed
            # right after: what the obstacles cost per update
            env = cfg.environment.model_copy(update={"cost": False})
            bare = run_trial(cfg.model_copy(update={"environment": env}), trajectory, solver,
                             robot=robot, sim=sim, until_s=duration)
            without, _ = median_p95(bare.update_ms[warmup:warmup + updates])
            result.update(update_ms_median_without_obstacles=without,
                          update_over_floor_without_obstacles=without / floor,
                          obstacle_ms=result["update_ms_median"] - without,
                          obstacles=len(cfg.environment.obstacles))
        yield result


def result_key(result: dict) -> tuple:
    """What makes two benchmark results the same measurement (for resuming a results file);
    results without ``compiled`` predate the compiled kernels (the reference path)."""
    return (result.get("config_hash"), result.get("machine"), result.get("sim"), result["solver"],
            int(result["N"]), int(result["updates"]), bool(result.get("compiled", False)))


def run_benchmarks(config: ExperimentConfig, solvers: list[str], steps_list, updates: int,
                   sim: str | None = None, results_file: Path | None = None,
                   on_result: Callable[[dict], None] | None = None) -> list[dict]:
    """:func:`benchmark` for each solver; results in (solver, N) order.

    With ``results_file`` (JSON Lines), each new result is appended as soon as it is measured
    (flushed and fsynced, so a cut run keeps it), and results already in the file for the same
    config, machine, plant, solver, N and updates are reused instead of measured again.
    ``on_result`` is called with each newly measured result.
    """
    store, done = None, {}
    if results_file is not None:
        store = RecordStore(results_file)
        kept = [r for r in store.read() if isinstance(r, dict) and {"solver", "N", "updates"} <= r.keys()]
        store.reset(kept)  # drops a tail truncated by a cut run, so appends start on a fresh line
        done = {result_key(r): r for r in kept}
    wanted = {"config_hash": config_hash(config), "machine": machine_description(),
              "sim": sim or config.simulation.engine, "updates": updates, "compiled": is_compiled()}
    results = []
    for solver in solvers:
        keys = {n: result_key(dict(wanted, solver=solver, N=n)) for n in steps_list}
        measured = benchmark(config, [n for n in steps_list if keys[n] not in done], solver=solver,
                             updates=updates, sim=wanted["sim"])
        for result in measured:
            if store is not None:
                store.append(result)
            if on_result is not None:
                on_result(result)
            done[keys[result["N"]]] = result
        results += [done[keys[n]] for n in steps_list]
    return results


def bench_table(results: list[dict], machine: str, updates: int, horizon_s: float, sim: str) -> list[str]:
    """The lines of ``wbmpc bench``'s table: per (solver, N) the update's median and p95, its
    linearisation, solve and QP parts, the floor and the ratio to it [ms]; for QP backends the
    gains, the QP's refresh, the share of updates with an active bound and the iterations; with
    obstacles the update without them and what they add."""
    lines = [f"machine: {machine}",
             f"{updates} updates per N, horizon {horizon_s} s, {sim} plant; times in ms"]
    with_obstacles = any("obstacle_ms" in r for r in results)
    with_qp = any("active_share" in r for r in results)
    lines.append(f"{'solver':>15} {'N':>4} {'update':>8} {'p95':>8} {'linearize':>10} {'solve':>8} "
                 f"{'qp':>8} {'floor':>8} {'/floor':>7}"
                 + (f" {'gains':>7} {'refresh':>7} {'active':>6} {'iters':>5}" if with_qp else "")
                 + (f" {'bare':>7} {'/floor':>6} obstacles" if with_obstacles else ""))
    for r in results:
        # "bare": the update without the obstacle term, and its ratio to the floor
        obstacles = (f" {r['update_ms_median_without_obstacles']:>7.3f} "
                     f"{r['update_over_floor_without_obstacles']:>6.2f} "
                     f"{r['obstacle_ms']:>+9.3f} ({r['obstacles']} obstacles)"
                     if "obstacle_ms" in r else "")
        qp = (f" {r['gains_ms_median']:>7.3f} {r['transcription_ms_median']:>7.3f} "
              f"{r['active_share']:>6.0%} {r['qp_iterations_median']:>5.0f}"
              if "active_share" in r else (" " * 29 if with_qp else ""))
        lines.append(f"{r['solver']:>15} {r['N']:>4} {r['update_ms_median']:>8.3f} "
                     f"{r['update_ms_p95']:>8.3f} {r['linearize_ms_median']:>10.3f} "
                     f"{r['solve_ms_median']:>8.3f} {r['qp_ms_median']:>8.3f} "
                     f"{r.get('floor_ms', float('nan')):>8.3f} "
                     f"{r.get('update_over_floor', float('nan')):>7.2f}{qp}{obstacles}")
    compile_s = {r["solver"]: r.get("compile_s") for r in results if r.get("compile_s") is not None}
    if compile_s:
        lines.append("kernels compiled or loaded from cache before timing: "
                     + ", ".join(f"{k} {v:.1f} s" for k, v in compile_s.items()))
    return lines
