"""Benchmark of one MPC update: median / p95 wall time, split into linearisation and solve.

Runs the closed loop of the paper's first airbrush trajectory against the kinematic plant and
times every update (after a short warm-up), for several horizon discretisations N over the
same 2 s horizon. Timings are wall-clock ``time.perf_counter`` on the current machine.
"""

from __future__ import annotations

import os
import platform

import numpy as np

from .config import ExperimentConfig
from .simulation import run_trial

__all__ = ["benchmark", "machine_description"]


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, {platform.system()}"


def benchmark(config: ExperimentConfig, steps_list=(10, 20, 40, 80), solver: str = "riccati",
              updates: int = 300, warmup: int = 20) -> list[dict]:
    """One result dict per N with keys N, solver, updates, update_ms_*, linearize_ms_*,
    solve_ms_*, qp_ms_* (median and p95)."""
    trajectory = config.trajectories[0]
    duration = (updates + warmup + 1) / config.mpc.rate_hz
    # a short trajectory: approach only, long enough for the requested number of updates
    trajectory = trajectory.model_copy(update={"approach_time": duration, "settle_time": 0.0,
                                               "tail_time": 0.0})
    results = []
    for N in steps_list:
        cfg = config.model_copy(update={"mpc": config.mpc.model_copy(update={"steps": int(N)})})
        trial = run_trial(cfg, trajectory, solver)
        u, lin, sol, qp = (a[warmup:warmup + updates] for a in
                           (trial.update_ms, trial.linearize_ms, trial.solve_ms, trial.qp_ms))
        results.append({
            "N": int(N), "solver": solver, "updates": int(len(u)),
            "update_ms_median": float(np.median(u)), "update_ms_p95": float(np.percentile(u, 95)),
            "linearize_ms_median": float(np.median(lin)), "linearize_ms_p95": float(np.percentile(lin, 95)),
            "solve_ms_median": float(np.median(sol)), "solve_ms_p95": float(np.percentile(sol, 95)),
            "qp_ms_median": float(np.median(qp)), "qp_ms_p95": float(np.percentile(qp, 95)),
        })
    return results
