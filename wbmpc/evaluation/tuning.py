"""Tuning: Optuna chooses the points of a ``kind: tune`` sweep.

The study is Optuna's ask-and-tell loop over batches of points (``batch`` at a time, so that
the executor's workers stay busy): each asked trial becomes a point (its number is the point's),
its trials run through :func:`~wbmpc.evaluation.evaluate.evaluate`, and the point's figures are
told back, one value per objective. Constraints go to the sampler through its
``constraints_func`` (each a violation >= 0, 0 when met), so TPE and NSGA-II prefer feasible
points. The study lives in ``OUT/study.db`` (Optuna's RDB storage on SQLite): ``--resume``
loads it and runs the trials still to do; trials a stopped run had asked but not told are
marked failed and asked again. A fresh study's first trial is the config as written (its own
values of the axes, where they lie in the axes' ranges), so the report shows the baseline
beside what the tuning found.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

from pydantic import ValidationError

from ..errors import WbmpcError
from .evaluate import EvaluationResult, evaluate, table_from_records
from .record_store import RecordStore
from .sweep import MotionKeeper, SweepResult, finish, point_figures, trials_per_point
from .sweep_config import SweepConfig
from .sweep_points import SweepPoint, get_path, make_point, validation_messages
from .yaml_loader import ConfigFile

__all__ = ["run_tuning", "require_optuna", "STUDY_FILE"]

STUDY_FILE = "study.db"
_INSTALL = "pip install 'wbmpc[tune]'"


def require_optuna():
    """Optuna, or a :class:`~wbmpc.errors.WbmpcError` naming the pip command."""
    try:
        import optuna
    except ImportError:
        raise WbmpcError(f"a tune sweep needs Optuna, which is not installed: {_INSTALL}") from None
    return optuna


def _sampler(optuna, sweep: SweepConfig, offset: int = 0):
    """TPE or NSGA-II, seeded with ``sweep.seed`` (plus ``offset``, the trials a resumed
    study has, so that its random draws do not repeat the first run's)."""
    def constraints(trial) -> list[float]:
        return trial.user_attrs.get("constraints", [0.0] * len(sweep.constraints))

    # Optuna >= 5 reads the values a trial was given with Trial.set_constraint; before, the
    # sampler asked a constraints_func
    legacy = sweep.constraints and not hasattr(optuna.trial.Trial, "set_constraint")
    kwargs = {"seed": sweep.seed + offset, "constraints_func": constraints if legacy else None}
    if sweep.sampler_name == "tpe":
        return optuna.samplers.TPESampler(**kwargs)
    population = min(50, max(4, (sweep.trials or 12) // 3))
    return optuna.samplers.NSGAIISampler(population_size=population, **kwargs)


def _config_values(cf: ConfigFile, sweep: SweepConfig) -> dict | None:
    """The config's own value of every axis, if each lies in its range or among its choices
    (Optuna then starts from the config as written: point 0 is its baseline)."""
    data = cf.config.model_dump(mode="json")
    values = {}
    for axis in sweep.axes:
        try:
            value = get_path(data, axis.path)
        except KeyError:
            return None
        if axis.is_range:
            if not isinstance(value, (int, float)) or isinstance(value, bool) \
                    or not axis.low <= value <= axis.high or (axis.integer and value != int(value)):
                return None
            values[axis.path] = int(value) if axis.integer else float(value)
        elif value in axis.values and all(v is None or isinstance(v, (bool, int, float, str))
                                          for v in axis.values):
            values[axis.path] = value
        else:
            return None
    return values


def _set_constraints(trial, values: list[float]) -> None:
    """Hand the constraints' violations to the sampler (both Optuna APIs)."""
    trial.set_user_attr("constraints", values)
    if hasattr(trial, "set_constraint"):
        for i, value in enumerate(values):
            trial.set_constraint(f"c{i}", float(value))


def _suggest(trial, sweep: SweepConfig) -> dict:
    """The trial's value of every axis (a choice among values that are not plain scalars is
    asked as its index)."""
    params = {}
    for axis in sweep.axes:
        if axis.is_range and axis.integer:
            params[axis.path] = trial.suggest_int(axis.path, int(axis.low), int(axis.high), log=axis.log)
        elif axis.is_range:
            params[axis.path] = trial.suggest_float(axis.path, axis.low, axis.high, log=axis.log)
        elif all(v is None or isinstance(v, (bool, int, float, str)) for v in axis.values):
            params[axis.path] = trial.suggest_categorical(axis.path, axis.values)
        else:
            params[axis.path] = axis.values[trial.suggest_int(axis.path + "#index", 0, len(axis.values) - 1)]
    return params


def run_tuning(cf: ConfigFile, sweep: SweepConfig, config_path: str, *,
               solvers: list[str] | None = None, sim: str | None = None, executor=None,
               out_dir: Path | None = None, resume: bool = False, batch: int = 1,
               progress: Callable[[dict, int, int], None] | None = None) -> SweepResult:
    """Run a ``tune`` sweep: ``sweep.trials`` points chosen by Optuna, ``batch`` at a time."""
    optuna = require_optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = None
    if out_dir is not None:
        db = Path(out_dir) / STUDY_FILE
        if not resume and db.exists():
            db.unlink()  # a fresh run starts a fresh study, as trials.jsonl starts afresh
        storage = f"sqlite:///{db}"
    study = optuna.create_study(
        study_name=cf.config.name, storage=storage, sampler=_sampler(optuna, sweep),
        directions=[o.direction for o in sweep.objectives], load_if_exists=True)
    TrialState = optuna.trial.TrialState
    if not study.trials:  # the config as written is the first point, where the axes allow it
        start = _config_values(cf, sweep)
        if start is not None:
            study.enqueue_trial(start)
    if study.trials:  # a resumed study: the sampler's draws go on from where they were
        study.sampler = _sampler(optuna, sweep, offset=len(study.trials))
    points: dict[int, SweepPoint] = {}
    notes: list[str] = []
    for t in study.get_trials(deepcopy=False):
        if t.state == TrialState.RUNNING:  # asked by a run that was stopped: ask again
            study.tell(t.number, state=TrialState.FAIL)
        elif "params" in t.user_attrs and t.state == TrialState.COMPLETE:
            points[t.number] = make_point(cf, t.number, json.loads(t.user_attrs["params"]))
    told = sum(1 for t in study.get_trials(deepcopy=False)
               if t.state in (TrialState.COMPLETE,) or t.user_attrs.get("evaluated"))
    per_point = trials_per_point(cf.config, solvers)
    previous = []
    if resume and out_dir is not None:
        names = {p.name for p in points.values()}
        previous = [r for r in RecordStore(Path(out_dir) / "trials.jsonl").read() if r.get("config") in names]
    keeper = MotionKeeper(sweep, out_dir, {p.name: p for p in points.values()}, per_point, previous)
    records = list(previous)
    interrupted, compile_s, first = "", 0.0, True
    start = time.perf_counter()
    done_trials = len(previous)
    while told < sweep.trials and not interrupted:
        asked = [study.ask() for _ in range(min(batch, sweep.trials - told))]
        batch_points = []
        for trial in asked:
            params = _suggest(trial, sweep)
            trial.set_user_attr("params", json.dumps(params))
            try:
                point = make_point(cf, trial.number, params)
            except ValueError as err:  # a combination the schema refuses: a failed trial
                why = "; ".join(validation_messages(err)) if isinstance(err, ValidationError) \
                    else str(err)
                trial.set_user_attr("evaluated", True)
                _set_constraints(trial, [1e9] * len(sweep.constraints))
                study.tell(trial, state=TrialState.FAIL)
                notes.append(f"trial {trial.number} ({params}) is not a valid config: {why}")
                told += 1
                continue
            points[trial.number] = point
            keeper.points[point.name] = point
            batch_points.append((trial, point))
        if not batch_points:
            continue
        pairs = [(config_path, p.config) for _, p in batch_points]
        total = sweep.trials * per_point

        def report_progress(record, done, _total, offset=done_trials):
            if progress is not None:
                progress(record, offset + done, total)

        result = evaluate(pairs, solvers, sim=sim, executor=executor, out_dir=out_dir,
                          resume=resume or not first, progress=report_progress,
                          on_record=keeper.store)
        first = False
        compile_s += result.compile_s
        records += result.records
        done_trials += len(result.records)
        if result.interrupted:
            interrupted = result.interrupted  # the asked trials stay RUNNING: asked again on resume
            break
        table = table_from_records(result.records)
        for trial, point in batch_points:
            figures = point_figures(table[table["config"] == point.name])
            values = [figures[o.figure] for o in sweep.objectives]
            trial.set_user_attr("evaluated", True)
            _set_constraints(trial, [c.violation(figures[c.figure]) for c in sweep.parsed_constraints])
            if all(v == v for v in values):
                study.tell(trial, values)
            else:
                study.tell(trial, state=TrialState.FAIL)
                notes.append(f"trial {trial.number}: no value of {[o.figure for o in sweep.objectives]} "
                             f"(statuses {figures['statuses']})")
            told += 1
    wall = time.perf_counter() - start
    ordered = [points[i] for i in sorted(points)]
    merged = EvaluationResult(table_from_records(records), records, [], compile_s,
                              {"reused": len(previous), "not run before": done_trials - len(previous)}
                              if resume else {}, interrupted,
                              sweep.trials * per_point)
    swept = finish(sweep, _dense(ordered), merged, wall)
    swept.notes += notes
    return swept


def _dense(points: list[SweepPoint]) -> list:
    """Points indexed by their number (Optuna's trial numbers have gaps where a trial failed)."""
    if not points:
        return []
    out: list = [None] * (max(p.index for p in points) + 1)
    for p in points:
        out[p.index] = p
    return out
