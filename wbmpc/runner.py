"""Batch evaluation: every trajectory x solver of each config, Table I rows, gates.

Only this layer catches broadly: a trial that raises becomes a row with status ``error``
(and its message) instead of ending the run.
"""

from __future__ import annotations

import os
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .config import ExperimentConfig, config_hash
from .metrics import table1_statistics
from .robot import load_robot
from .simulation import TrialResult, run_trial

__all__ = ["TABLE1_COLUMNS", "TIMING_COLUMNS", "SOLVERS_COLUMNS", "EvaluationResult", "evaluate",
           "compare", "write_csv_atomic", "check_gates"]

TABLE1_COLUMNS = [
    "config", "robot", "trajectory", "solver", "seed",
    "mu_pos_m", "sigma_pos_m", "mu_rot_deg", "sigma_rot_deg", "max_pos_m",
    "status", "qp_failures", "mpc_step_ms_median", "mpc_step_ms_p95", "qp_ms_median",
    "config_hash",
]
#: Wall-clock measurements: the only columns that differ between two runs of the same config.
TIMING_COLUMNS = ["mpc_step_ms_median", "mpc_step_ms_p95", "qp_ms_median"]


@dataclass
class EvaluationResult:
    table: pd.DataFrame
    trials: list[TrialResult]
    gate_failures: list[str]


def _row(config: ExperimentConfig, trial: TrialResult | None, trajectory: str, solver: str,
         status: str | None = None) -> dict:
    stats = table1_statistics(trial.position_errors, trial.rotation_errors) if trial else \
        table1_statistics(np.array([]), np.array([]))
    update = trial.update_ms if trial is not None and len(trial.update_ms) else np.array([np.nan])
    qp = trial.qp_ms if trial is not None and len(trial.qp_ms) else np.array([np.nan])
    return {
        "config": config.name,
        "robot": config.robot,
        "trajectory": trajectory,
        "solver": solver,
        "seed": config.simulation.seed,
        **{k: stats[k] for k in ("mu_pos_m", "sigma_pos_m", "mu_rot_deg", "sigma_rot_deg", "max_pos_m")},
        "status": status or (trial.status if trial else "error"),
        "qp_failures": trial.qp_failures if trial else 0,
        "mpc_step_ms_median": float(np.median(update)),
        "mpc_step_ms_p95": float(np.percentile(update, 95)),
        "qp_ms_median": float(np.median(qp)),
        "config_hash": config_hash(config),
    }


def check_gates(config: ExperimentConfig, table: pd.DataFrame) -> list[str]:
    """Messages naming each row and metric that misses the config's gates."""
    failures = []
    rows = table[table["config"] == config.name]
    for metric in ("mu_pos_m", "mu_rot_deg"):
        limit = getattr(config.gates, metric)
        if limit is None:
            continue
        for _, row in rows.iterrows():
            value = row[metric]
            if not (value <= limit):
                failures.append(f"{config.name}/{row['trajectory']}/{row['solver']}: "
                                f"{metric} = {value:.6g} > gate {limit:g}")
    return failures


def evaluate(configs: list[ExperimentConfig], solvers: list[str] | None = None,
             progress=None) -> EvaluationResult:
    """Run every trajectory x solver of every config (solvers override the configs' lists)."""
    rows, trials, gate_failures = [], [], []
    for config in configs:
        robot = load_robot(config.robot)
        for trajectory in config.trajectories:
            for solver in solvers or config.solvers:
                try:
                    trial = run_trial(config, trajectory, solver, robot=robot)
                    rows.append(_row(config, trial, trajectory.name, solver))
                    trials.append(trial)
                except Exception as err:  # the batch runner keeps going: a failed row, not a crash
                    row = _row(config, None, trajectory.name, solver, status="error")
                    row["error"] = f"{type(err).__name__}: {err}"
                    rows.append(row)
                    traceback.print_exc()
                if progress is not None:
                    progress(rows[-1])
    table = pd.DataFrame(rows)
    for column in TABLE1_COLUMNS:
        if column not in table:
            table[column] = np.nan
    extra = [c for c in table.columns if c not in TABLE1_COLUMNS]
    table = table[TABLE1_COLUMNS + extra]
    for config in configs:
        gate_failures += check_gates(config, table)
    return EvaluationResult(table, trials, gate_failures)


SOLVERS_COLUMNS = ["solver", "usable", "trials", "failed_trials", "failures", "worst_mu_pos_m",
                   "worst_mu_rot_deg", "mpc_step_ms_median", "mpc_step_ms_p95", "qp_ms_median",
                   "reason"]


def compare(configs: list[ExperimentConfig], solvers: list[str], progress=None) -> tuple[pd.DataFrame, EvaluationResult]:
    """Run the same trials with each solver; one summary row per solver.

    ``failures`` counts failed QP solves over all trials (the MPC kept its previous plan),
    ``failed_trials`` trials whose status is not ``ok``. Timings pool every MPC update of the
    solver's trials. An unusable solver gets a row with ``usable = False`` and the reason.
    """
    from .solvers import check_solver
    from .errors import WbmpcError

    needs_ineq = any(c.limits.any_hard for c in configs)
    usable, reasons = [], {}
    for name in solvers:
        try:
            check_solver(name, needs_inequalities=needs_ineq)
            usable.append(name)
        except WbmpcError as err:
            reasons[name] = str(err)
    result = evaluate(configs, usable, progress=progress) if usable else \
        EvaluationResult(pd.DataFrame(columns=TABLE1_COLUMNS), [], [])
    rows = []
    for name in solvers:
        if name in reasons:
            rows.append({"solver": name, "usable": False, "trials": 0, "failed_trials": 0,
                         "failures": 0, "reason": reasons[name]})
            continue
        table = result.table[result.table["solver"] == name]
        trials = [t for t in result.trials if t.solver == name]
        update = np.concatenate([t.update_ms for t in trials]) if trials else np.array([np.nan])
        qp = np.concatenate([t.qp_ms for t in trials]) if trials else np.array([np.nan])
        rows.append({
            "solver": name, "usable": True, "trials": len(table),
            "failed_trials": int((table["status"] != "ok").sum()),
            "failures": int(table["qp_failures"].fillna(0).sum()),
            "worst_mu_pos_m": float(table["mu_pos_m"].max()),
            "worst_mu_rot_deg": float(table["mu_rot_deg"].max()),
            "mpc_step_ms_median": float(np.median(update)),
            "mpc_step_ms_p95": float(np.percentile(update, 95)),
            "qp_ms_median": float(np.median(qp)), "reason": "",
        })
    return pd.DataFrame(rows, columns=SOLVERS_COLUMNS), result


def write_csv_atomic(table: pd.DataFrame, path: Path) -> None:
    """Write a CSV through a temporary file and a rename, so a reader never sees half of it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        table.to_csv(tmp, index=False, float_format="%.10g")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)

