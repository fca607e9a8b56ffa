"""Benchmark of one MPC update: median / p95 wall time, split into linearisation and solve.

Runs the closed loop of the config's first trajectory (the approach to the line, long enough for
the requested number of updates) in the chosen plant — the kinematic one, or PyBullet with the
config's state-estimation noise — and times every update after a short warm-up, for several
horizon discretisations N over the same horizon. Timings are wall-clock ``time.perf_counter``
on the current machine; only the MPC update is timed, not the plant.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from .config import ExperimentConfig, config_hash
from .provenance import machine_description
from .record_store import RecordStore
from .statistics import median_p95
from .trial import run_trial

__all__ = ["benchmark", "result_key", "run_benchmarks"]


def benchmark(config: ExperimentConfig, steps_list=(10, 20, 40, 80), solver: str = "riccati",
              updates: int = 300, warmup: int = 20, sim: str | None = None) -> Iterator[dict]:
    """Yield one result dict per N, as soon as it is measured.

    ``sim``: the plant (default: the config's ``simulation.engine``). Keys: N, solver, sim,
    updates, horizon_s, config_hash, machine, update_ms_*, linearize_ms_*, solve_ms_*,
    qp_ms_* (``_median`` and ``_p95`` of each, in ms over ``updates`` MPC updates after
    ``warmup``).
    """
    trajectory = config.trajectories[0]
    duration = (updates + warmup + 1) / config.mpc.rate_hz
    # the approach to the line, stretched to the requested number of updates; the trial stops there
    trajectory = trajectory.model_copy(update={"approach_time": duration, "settle_time": 0.0,
                                               "tail_time": 0.0})
    hash_, machine = config_hash(config), machine_description()
    sim = sim or config.simulation.engine
    for N in steps_list:
        cfg = config.model_copy(update={"mpc": config.mpc.model_copy(update={"steps": int(N)})})
        trial = run_trial(cfg, trajectory, solver, sim=sim, until_s=duration)
        timed = {name: values[warmup:warmup + updates] for name, values in
                 (("update", trial.update_ms), ("linearize", trial.linearize_ms),
                  ("solve", trial.solve_ms), ("qp", trial.qp_ms))}
        result = {"N": int(N), "solver": solver, "sim": sim, "updates": int(len(timed["update"])),
                  "horizon_s": float(config.mpc.horizon), "config_hash": hash_, "machine": machine}
        for name, values in timed.items():
            result[f"{name}_ms_median"], result[f"{name}_ms_p95"] = median_p95(values)
        yield result


def result_key(result: dict) -> tuple:
    """What makes two benchmark results the same measurement (for resuming a results file)."""
    return (result.get("config_hash"), result.get("machine"), result.get("sim"), result["solver"],
            int(result["N"]), int(result["updates"]))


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
              "sim": sim or config.simulation.engine, "updates": updates}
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
