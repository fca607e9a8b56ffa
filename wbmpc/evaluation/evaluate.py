"""Batch evaluation: run the trials of each config, build Table I, check the gates.

Trials go through an executor of :mod:`wbmpc.evaluation.executors` (local processes or Dask) and
their records through a :class:`~wbmpc.evaluation.record_store.RecordStore` (``trials.jsonl``)
when an output folder is given; the tables are built from the records, in task order, so they do not depend on which
trial finished first, on the executor, or on a resume.
"""

from __future__ import annotations

import signal

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from ..errors import OutputError, WbmpcError
from ..solvers import check_solver
from .compilation import warm_up
from .config import ExperimentConfig
from .executors import LocalExecutor
from .record_store import RecordStore
from .statistics import goal_reached, median_p95
from .trial_tasks import make_tasks, rerun_reason

__all__ = ["TABLE1_COLUMNS", "TIMING_COLUMNS", "SOLVERS_COLUMNS", "EvaluationResult", "evaluate",
           "compare", "solver_summary", "table_from_records", "check_gates", "timing_summary",
           "failed_rows", "run_notes", "Terminated", "on_sigterm", "shifted_geometric_mean",
           "SGM_SHIFT_MS", "performance_profile", "Outcome", "outcome", "write_compare_outputs"]

TABLE1_COLUMNS = [
    "config", "robot", "trajectory", "solver", "seed", "sim",
    "mu_pos_m", "sigma_pos_m", "mu_rot_deg", "sigma_rot_deg", "max_pos_m",
    "status", "qp_failures", "mpc_step_ms_median", "mpc_step_ms_p95", "qp_ms_median",
    "config_hash",
]
#: Wall-clock measurements: the only columns that differ between two runs of the same config.
TIMING_COLUMNS = ["mpc_step_ms_median", "mpc_step_ms_p95", "qp_ms_median", "realtime_factor"]
#: Record fields that never go to table1.csv (time series, bookkeeping).
_NOT_IN_TABLE = {"series", "motion", "qp", "key", "index", "config_path", "error", "sim_time_s", "wall_time_s",
                 "blas_threads", "compiled", "trial_hash", "source_hash", "robot_hash"}


@dataclass
class EvaluationResult:
    """Table I rows (task order), the records behind them and the gate failures.

    Attributes:
        compile_s: Wall time [s] spent compiling (or loading) the numba kernels before the trials.
        resume: How the trials came about: ``{"reused": n, "<why it ran>": m, ...}`` (why: "not
            run before", "config changed", "wbmpc's code changed", "robot files changed", ...).
        interrupted: ``SIGINT`` / ``SIGTERM`` if the run was stopped by that signal: the table
            and records then hold the trials that finished (and the reused ones); the rest can be
            completed with ``--resume``. Empty otherwise.
        planned: Number of trials the run was to have.
    """

    table: pd.DataFrame
    records: list[dict]
    gate_failures: list[str]
    compile_s: float = 0.0
    resume: dict[str, int] = field(default_factory=dict)
    interrupted: str = ""
    planned: int = 0


def table_from_records(records: list[dict]) -> pd.DataFrame:
    """Table I rows of the records (in their order); extra metrics after the core columns."""
    rows = [{k: v for k, v in r.items() if k not in _NOT_IN_TABLE} for r in records]
    table = pd.DataFrame(rows)
    for column in TABLE1_COLUMNS:
        if column not in table:
            table[column] = np.nan
    extra = [c for c in table.columns if c not in TABLE1_COLUMNS]
    return table[TABLE1_COLUMNS + extra]


def failed_rows(table: pd.DataFrame, configs: list[ExperimentConfig]) -> pd.DataFrame:
    """The rows that fail a run (exit 3): every status but ``ok``, except ``degraded`` and
    ``blocked`` rows of a config that allows them (``gates.allow_degraded``,
    ``gates.allow_blocked``)."""
    bad = table["status"] != "ok"
    for status, allows in (("degraded", lambda c: c.gates.allow_degraded),
                           ("blocked", lambda c: c.gates.allow_blocked)):
        allowed = {c.name for c in configs if allows(c)}
        if allowed:
            bad &= ~((table["status"] == status) & table["config"].isin(allowed))
    return table[bad]


def check_gates(config: ExperimentConfig, table: pd.DataFrame) -> list[str]:
    """Messages naming each row and metric that misses the config's gates."""
    failures = []
    rows = table[table["config"] == config.name]
    for metric in ("mu_pos_m", "mu_rot_deg", "qp_failures"):
        limit = getattr(config.gates, metric)
        if limit is None:
            continue
        for _, row in rows.iterrows():
            value = row[metric]
            if not (value <= limit):
                failures.append(f"{config.name}/{row['trajectory']}/{row['solver']}/seed {row['seed']}: "
                                f"{metric} = {value:.6g} > gate {limit:g}")
    if config.gates.goal_success and "goal_success" in rows:
        goal_names = {t.name for t in config.trajectories if t.goal is not None}
        for _, row in rows[rows["trajectory"].isin(goal_names)].iterrows():
            if not goal_reached(row["goal_success"]):
                failures.append(
                    f"{config.name}/{row['trajectory']}/{row['solver']}/seed {row['seed']}: goal not "
                    f"reached (max axis error {row['goal_pos_axis_m'] * 1e3:.3g} mm, max quaternion "
                    f"component error {row['goal_quat_comp']:.3g}, collision steps "
                    f"{row['collision_steps']})")
    elif config.gates.goal_success and any(t.goal is not None for t in config.trajectories):
        failures.append(f"{config.name}: gate goal_success set but no goal row was scored")
    return failures


def evaluate(configs: list[tuple[str, ExperimentConfig]] | list[ExperimentConfig],
             solvers: list[str] | None = None, sim: str | None = None, executor=None,
             out_dir: Path | None = None, resume: bool = False,
             progress: Callable[[dict, int, int], None] | None = None,
             on_record: Callable[[dict], dict] | None = None) -> EvaluationResult:
    """Run every trajectory x solver x seed of every config.

    Args:
        configs: ``(path, config)`` pairs (or bare configs).
        solvers: Overrides the configs' solver lists.
        sim: Overrides the configs' plant.
        executor: :class:`~wbmpc.evaluation.executors.LocalExecutor` (default, one worker) or
            :class:`~wbmpc.evaluation.executors.DaskExecutor`.
        out_dir: Where ``trials.jsonl`` goes (records appended as trials finish); None: memory only.
        resume: Reuse the records already in ``out_dir/trials.jsonl`` whose task is part of this
            run (same trial hash, trajectory, solver, seed, plant; see
            :func:`~wbmpc.evaluation.trial_tasks.trial_hash`) and run only the others.
            Records of other tasks stay in the file (not in this run's table); only a truncated
            tail is dropped. Without ``resume`` the file is started afresh.
        progress: Called with (record, done, total) after each trial.
        on_record: Called with each new record before it is stored; what it returns is stored
            and kept (a sweep adds its point's parameters and moves the time series aside).

    A ``KeyboardInterrupt`` (SIGINT, or SIGTERM through :class:`Terminated`) while trials run
    ends the run early: the finished trials are in the file and in the result
    (``interrupted`` says which signal). A failing write of ``trials.jsonl`` raises
    :class:`~wbmpc.errors.OutputError`; the records written before it stay.
    """
    pairs = [c if isinstance(c, tuple) else ("<memory>", c) for c in configs]
    tasks = make_tasks(pairs, solvers, sim)
    by_key = {t.key: t for t in tasks}
    done: dict[str, dict] = {}
    resume_summary: dict[str, int] = {}
    store = RecordStore(Path(out_dir) / "trials.jsonl") if out_dir is not None else None
    if store is not None:
        previous = store.read() if resume else []
        done = {r["key"]: r for r in previous if r.get("key") in by_key}
        for key, record in done.items():  # valid for this run's config (same trial hash)
            task = by_key[key]
            record.update(config_hash=task.config_hash, config_path=task.config_path)
        if resume:
            latest = {(r.get("config"), r.get("trajectory"), r.get("solver"), r.get("seed"),
                       r.get("sim")): r for r in previous}
            resume_summary["reused"] = len(done)
            for task in tasks:
                if task.key not in done:
                    why = rerun_reason(task, latest.get(task.identity))
                    resume_summary[why] = resume_summary.get(why, 0) + 1
        try:
            store.reset(previous)  # never discard a computed trial; drops only a truncated tail
        except OSError as err:
            raise OutputError(store.path, err) from err
    todo = [t for t in tasks if t.key not in done]
    # compile once here, so that the forked trial processes inherit the kernels
    compile_s = warm_up((t.config, t.solver) for t in todo)
    executor = executor or LocalExecutor(1)
    finished = len(done)
    interrupted = ""
    _signals_received.clear()
    try:
        for record in executor.run(todo):
            if on_record is not None:
                record = on_record(record)
            done[record["key"]] = record
            if store is not None:
                try:
                    store.append(record)
                except OSError as err:
                    raise OutputError(store.path, err) from err
            finished += 1
            if progress is not None:
                progress(record, finished, len(tasks))
            if _signals_received:  # the handler's exception was swallowed (e.g. in a finaliser)
                interrupted = _signals_received[0]
                break
    except KeyboardInterrupt as err:
        interrupted = getattr(err, "signal_name", "SIGINT")
    records = [done[t.key] for t in tasks if t.key in done]
    for task in tasks:
        if task.key in done:
            done[task.key]["index"] = task.index
    table = table_from_records(records)
    gate_failures = []
    for _, config in pairs:
        gate_failures += check_gates(config, table)
    return EvaluationResult(table, records, gate_failures, compile_s, resume_summary, interrupted,
                            len(tasks))


def run_notes(result: EvaluationResult) -> list[str]:
    """Lines for the report about how this run went: interruption, reused trials, compiling."""
    notes = []
    if result.interrupted:
        notes.append(f"interrupted by {result.interrupted}: {len(result.records)} of {result.planned} "
                     "trials finished (the table holds those); run the same command with --resume "
                     "to complete it")
    if result.resume:
        reran = {k: v for k, v in result.resume.items() if k != "reused"}
        why = ", ".join(f"{k}: {v}" for k, v in reran.items())
        notes.append(f"resumed: {result.resume.get('reused', 0)} trials reused from trials.jsonl, "
                     f"{sum(reran.values())} run" + (f" ({why})" if why else ""))
    if result.compile_s:
        notes.append(f"the numba kernels were compiled or loaded in {result.compile_s:.1f} s "
                     "before the trials")
    return notes


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where SIGINT would raise ``KeyboardInterrupt`` (see :func:`on_sigterm`)."""

    signal_name = "SIGTERM"


_signals_received: list[str] = []


def on_sigterm(signum, frame):
    """A SIGTERM / SIGINT handler: stops a run the way Ctrl-C does (:class:`Terminated` for
    SIGTERM, ``KeyboardInterrupt`` for SIGINT).

    The signal is also recorded, and :func:`evaluate` stops after the trial that is running:
    Python swallows an exception raised while a finaliser or a ``logging`` lock release runs
    ("Exception ignored in ..."), so the exception alone can be lost.
    """
    if signum == signal.SIGINT:
        _signals_received.append("SIGINT")
        raise KeyboardInterrupt()
    _signals_received.append("SIGTERM")
    raise Terminated()


SOLVERS_COLUMNS = ["solver", "usable", "trials", "failed_trials", "failures", "success_rate",
                   "worst_mu_pos_m", "worst_mu_rot_deg", "mpc_step_ms_median", "mpc_step_ms_p95",
                   "qp_ms_median", "qp_ms_sgm", "qp_iterations_median", "primal_residual_max",
                   "duality_gap_max", "bound_violation_max", "active_share", "input_active_share",
                   "joint_active_share", "constraint_active_share", "max_slack_m", "gains_ms_median",
                   "transcription_ms_median", "reason"]
#: Shift of the shifted geometric mean of the QP times [ms]: ``exp(mean(log(t + s))) - s``
#: (qpbenchmark's measure: small times do not dominate it as they do a geometric mean).
SGM_SHIFT_MS = 0.1


def shifted_geometric_mean(values, shift: float = SGM_SHIFT_MS) -> float:
    """``exp(mean(log(v + shift))) - shift`` of the finite values (nan if there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return float("nan")
    return float(np.exp(np.mean(np.log(v + shift))) - shift)


def compare(configs, solvers: list[str], **evaluate_kwargs) -> tuple[pd.DataFrame, EvaluationResult]:
    """Run the same trials with each solver; one summary row per solver.

    ``failures`` counts failed QP solves over all trials (the MPC kept its previous plan),
    ``failed_trials`` trials whose status is neither ``ok`` nor ``blocked`` (a stroke a hard
    constraint held is the task's, not the solver's). Timings pool every MPC update of the
    solver's trials. An unusable solver gets a row with ``usable = False`` and the reason.
    """
    pairs = [c if isinstance(c, tuple) else ("<memory>", c) for c in configs]
    needs_ineq = any(c.needs_inequalities for _, c in pairs)
    needs_constraints = any(c.hard_constraints for _, c in pairs)
    usable, reasons = [], {}
    for name in solvers:
        try:
            check_solver(name, needs_inequalities=needs_ineq, needs_constraints=needs_constraints)
            usable.append(name)
        except WbmpcError as err:
            reasons[name] = str(err)
    result = evaluate(pairs, usable, **evaluate_kwargs) if usable else \
        EvaluationResult(table_from_records([]), [], [])
    return solver_summary(result.records, solvers, reasons), result


def solver_summary(records: list[dict], solvers: list[str], reasons: dict[str, str] | None = None
                   ) -> pd.DataFrame:
    """One ``SOLVERS_COLUMNS`` row per solver from trial records (as in ``trials.jsonl``).

    ``reasons`` maps unusable solvers to why (their rows get ``usable = False``). Worst errors
    are maxima over the solver's trials; timings pool every MPC update of its trials [ms].
    """
    reasons = reasons or {}
    table = table_from_records(records)
    rows = []
    for name in solvers:
        if name in reasons:
            rows.append({"solver": name, "usable": False, "trials": 0, "failed_trials": 0,
                         "failures": 0, "reason": reasons[name]})
            continue
        mine = table[table["solver"] == name]
        own = [r for r in records if r["solver"] == name]
        timing = timing_summary(own)
        rows.append({
            "solver": name, "usable": True, "trials": len(mine),
            "failed_trials": int((~mine["status"].isin(("ok", "blocked"))).sum()),
            "failures": int(mine["qp_failures"].fillna(0).sum()),
            "worst_mu_pos_m": float(mine["mu_pos_m"].max()),
            "worst_mu_rot_deg": float(mine["mu_rot_deg"].max()),
            **timing, **_qp_columns(own), "reason": "",
        })
    return pd.DataFrame(rows, columns=SOLVERS_COLUMNS)


def _qp_columns(records: list[dict]) -> dict:
    """The qpbenchmark-style columns of one solver's records: the share of its MPC updates
    whose solve succeeded, the shifted geometric mean of its QP times (every update pooled),
    the median of its trials' median iterations, the largest primal residual, duality gap and
    plan bound violation, the share of updates with an active hard bound (any, an input
    bound, a joint bound) and with an active hard collision constraint, the largest
    constraint slack [m], and the medians of the gains' and the QP refresh's times."""
    qp = [r["qp"] for r in records if r.get("qp")]
    updates = sum(q["updates"] for q in qp)
    series = [r["series"]["qp_ms"] for r in records if r.get("series")]

    def over(key: str, reduce) -> float:
        values = np.array([q[key] for q in qp], dtype=float)
        values = values[np.isfinite(values)]
        return float(reduce(values)) if len(values) else float("nan")

    return {
        "success_rate": sum(q["solved"] for q in qp) / updates if updates else float("nan"),
        "qp_ms_sgm": shifted_geometric_mean(np.concatenate(series)) if series else float("nan"),
        "qp_iterations_median": over("iterations_median", np.median),
        "primal_residual_max": over("primal_residual_max", np.max),
        "duality_gap_max": over("duality_gap_max", np.max),
        "bound_violation_max": over("bound_violation_max", np.max),
        "active_share": sum(q["active_updates"] for q in qp) / updates if updates else float("nan"),
        "input_active_share": sum(q["input_active_updates"] for q in qp) / updates if updates else float("nan"),
        "joint_active_share": sum(q["joint_active_updates"] for q in qp) / updates if updates else float("nan"),
        "constraint_active_share": (sum(q.get("constraint_active_updates", 0) for q in qp) / updates
                                    if updates else float("nan")),
        "max_slack_m": over("max_slack_m", np.max) if any("max_slack_m" in q for q in qp) else float("nan"),
        "gains_ms_median": over("gains_ms_median", np.median),
        "transcription_ms_median": over("transcription_ms_median", np.median),
    }


def timing_summary(records: list[dict]) -> dict[str, float]:
    """Median and p95 of every MPC update [ms] of the records' trials, and the QP median [ms]."""
    series = [r["series"] for r in records if r.get("series")]
    step_median, step_p95 = median_p95(*[s["update_ms"] for s in series])
    qp_median, _ = median_p95(*[s["qp_ms"] for s in series])
    return {"mpc_step_ms_median": step_median, "mpc_step_ms_p95": step_p95, "qp_ms_median": qp_median}


def performance_profile(records: list[dict], solvers: list[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Dolan-More performance profile of the QP times (as qpbenchmark draws it).

    A problem is the k-th MPC update of a trial (config, trajectory, seed, plant), matched
    across solvers (each solver's closed loop poses its own QPs, but the k-th ones of a trial
    are alike); only updates every solver reached count. The ratio of solver s on problem p is
    ``t_ps / min_s t_ps`` (inf where its solve failed), and its profile ``rho_s(tau)`` the share
    of problems with ratio <= tau. Returns ``(tau, {solver: rho})``."""
    by_trial: dict[tuple, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for r in records:
        if r["solver"] not in solvers or not r.get("series"):
            continue
        key = (r.get("config"), r.get("trajectory"), r.get("seed"), r.get("sim"))
        times = np.asarray(r["series"]["qp_ms"], dtype=float)
        solved = np.asarray(r["series"].get("qp_solved", np.ones(len(times))), dtype=bool)
        by_trial.setdefault(key, {})[r["solver"]] = (times, solved)
    ratios = {s: [] for s in solvers}
    for per_solver in by_trial.values():
        if set(per_solver) != set(solvers):
            continue
        n = min(len(t) for t, _ in per_solver.values())
        T = np.array([np.where(per_solver[s][1][:n], per_solver[s][0][:n], np.inf) for s in solvers])
        best = T.min(axis=0)
        ok = np.isfinite(best) & (best > 0)
        for i, s in enumerate(solvers):
            ratios[s].append(T[i, ok] / best[ok])
    tau = np.logspace(0, 3, 200)
    profile = {}
    for s in solvers:
        r = np.concatenate(ratios[s]) if ratios[s] else np.zeros(0)
        profile[s] = np.array([(r <= t).mean() if len(r) else np.nan for t in tau])
    return tau, profile


@dataclass
class Outcome:
    """How a run ended, for the command line: the exit code and what to say.

    Attributes:
        exit_code: 0 ok, 1 a gate failed or a figure regressed, 3 some trials failed, crashed,
            collided or degraded, 130 / 143 interrupted (SIGINT / SIGTERM).
        lines: What went wrong, one line each (for stderr).
    """

    exit_code: int
    lines: list[str]


#: Exit codes of interrupted runs, by signal.
SIGNAL_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


def outcome(result: EvaluationResult, configs: list[ExperimentConfig], diff=None) -> Outcome:
    """The :class:`Outcome` of an evaluation: interrupted, then failed trials (with the first
    line of each error), then gate misses and regressions against the baseline ``diff``."""
    lines = list(run_notes(result))
    if diff is not None:
        lines += diff.summary_lines()
    if result.interrupted:
        return Outcome(SIGNAL_EXIT_CODES.get(result.interrupted, 130), lines)
    bad = failed_rows(result.table, configs)
    if len(bad):
        reasons = {(r.get("config"), r.get("trajectory"), r.get("solver"), r.get("seed")):
                   str(r["error"]).strip().splitlines()[0] for r in result.records if r.get("error")}
        for _, row in bad.iterrows():
            reason = reasons.get((row["config"], row["trajectory"], row["solver"], row["seed"]))
            lines.append(f"trial {row['status']}: {row['config']}/{row['trajectory']}/"
                         f"{row['solver']}/seed {row['seed']}" + (f": {reason}" if reason else ""))
        return Outcome(3, lines)
    if result.gate_failures or (diff is not None and diff.failed):
        lines += [f"gate failed: {message}" for message in result.gate_failures]
        return Outcome(1, lines)
    return Outcome(0, lines)


def write_compare_outputs(out_dir: Path, summary: pd.DataFrame, result: EvaluationResult,
                          configs: list[ExperimentConfig], solvers: list[str], prov: dict,
                          plots: bool = True, workers: int = 1) -> None:
    """What ``wbmpc compare`` writes: ``solvers.csv``, the trials' Table I report and, with
    ``plots``, the performance profile of the solvers that ran."""
    from .plots import plot_performance_profile
    from .record_store import write_csv_atomic
    from .report import write_outputs

    write_csv_atomic(summary, out_dir / "solvers.csv")
    plots = plots and not result.interrupted
    write_outputs(out_dir, result.records, configs, plots=plots, prov=prov,
                  run_notes=run_notes(result), workers=workers)
    if plots:
        usable = set(summary.loc[summary["usable"].astype(bool), "solver"])
        ran = [n for n in solvers if n in usable]
        tau, profile = performance_profile(result.records, ran)
        plot_performance_profile(tau, profile, out_dir / "plots")
