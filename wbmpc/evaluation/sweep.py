"""Running a sweep: every point's trials through :func:`~wbmpc.evaluation.evaluate.evaluate`,
one figure row per point, the feasible points, the best one and the Pareto front.

Storage: ``OUT/trials.jsonl`` holds one record per trial *without* its time series and
motion log (about 2 kB each); the full records of the points worth looking at (the best point
and the Pareto front, or every point, or none: ``sweep.keep_motion``) go to
``OUT/points/<point>/trials.jsonl``, each such folder a complete ``wbmpc evaluate`` output
(``wbmpc replay`` and ``wbmpc report`` read it). Points that drop out of the front while the
sweep runs lose their folder at once, so the disk holds the front, not the sweep.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from .config import ExperimentConfig
from .evaluate import EvaluationResult, evaluate, table_from_records
from .record_store import RecordStore
from .sweep_config import FIGURES, SweepConfig
from .sweep_points import SweepPoint
from .trial_tasks import make_tasks

__all__ = ["SweepResult", "point_figures", "point_row", "points_table", "pareto_front", "run_sweep",
           "MotionKeeper", "FAILED_STATUSES"]

#: Trial statuses that are the tool's failure, not the point's result (exit 3).
FAILED_STATUSES = ("error", "crashed")


def point_figures(rows: pd.DataFrame) -> dict[str, float]:
    """The :data:`~wbmpc.evaluation.sweep_config.FIGURES` of one point from its Table I rows
    (each figure's reduction over the rows; NaN where no row has the column), the spread
    ``<figure>_std`` of the ``mean`` figures, ``trials`` and a ``statuses`` summary."""
    out: dict[str, float] = {}
    for name, (reduction, _) in FIGURES.items():
        if name == "ok_share":
            out[name] = float((rows["status"] == "ok").mean()) if len(rows) else float("nan")
            continue
        values = pd.to_numeric(rows[name], errors="coerce").to_numpy(dtype=float) \
            if name in rows else np.zeros(0)
        values = values[np.isfinite(values)]
        if not len(values):
            out[name] = float("nan")
        elif reduction == "mean":
            out[name] = float(values.mean())
        elif reduction == "min":
            out[name] = float(values.min())
        elif reduction == "max":
            out[name] = float(values.max())
        else:
            out[name] = float(values.sum())
        if reduction == "mean":
            out[f"{name}_std"] = float(values.std()) if len(values) else float("nan")
    out["trials"] = int(len(rows))
    counts = rows["status"].value_counts() if len(rows) else {}
    out["statuses"] = " ".join(f"{s}:{int(n)}" for s, n in sorted(dict(counts).items()))
    return out


def pareto_front(values: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of ``values`` (n, 2), both columns minimised (a row
    is dominated by one at least as good in both and better in one); rows with a non-finite
    value are never on the front."""
    values = np.asarray(values, dtype=float)
    finite = np.flatnonzero(np.isfinite(values).all(axis=1))
    order = finite[np.lexsort((values[finite, 1], values[finite, 0]))]
    front, best_second, last_first = [], math.inf, math.nan
    for i in order:
        duplicate = values[i, 1] == best_second and values[i, 0] == last_first  # equal rows both stay
        if values[i, 1] < best_second or duplicate:
            front.append(i)
            best_second, last_first = values[i, 1], values[i, 0]
    return np.array(sorted(front), dtype=int)


def _ranked(sweep: SweepConfig, figures: pd.DataFrame) -> pd.DataFrame:
    """``figures`` with the columns ``feasible`` (every constraint holds and no trial failed),
    ``pareto`` (on the front of the sweep's two front figures, among the feasible points) and
    ``best`` (the feasible point best in the first objective)."""
    figures = figures.copy()
    if not len(figures):
        for column in ("feasible", "pareto", "best"):
            figures[column] = pd.Series(dtype=bool)
        return figures
    feasible = np.ones(len(figures), dtype=bool)
    for constraint in sweep.parsed_constraints:
        feasible &= figures[constraint.figure].map(constraint.holds).to_numpy(dtype=bool)
    failed = figures["statuses"].str.contains("|".join(f"{s}:" for s in FAILED_STATUSES))
    feasible &= ~failed.to_numpy(dtype=bool)
    figures["feasible"] = feasible
    first, second = sweep.front_objectives
    keys = np.column_stack([figures[first.figure].map(first.key), figures[second.figure].map(second.key)])
    keys[~feasible] = np.inf
    pareto = np.zeros(len(figures), dtype=bool)
    pareto[pareto_front(keys)] = True
    figures["pareto"] = pareto
    objective = sweep.objectives[0]
    score = np.array(figures[objective.figure].map(objective.key), dtype=float)
    score[~feasible] = np.inf
    best = np.zeros(len(figures), dtype=bool)
    if np.isfinite(score).any():
        best[int(np.argmin(score))] = True
    figures["best"] = best
    return figures


def points_table(sweep: SweepConfig, points: list[SweepPoint], table: pd.DataFrame) -> pd.DataFrame:
    """One row per point that has trials: its number and name, its parameters (one column per
    swept path), its figures, ``feasible``, ``pareto``, ``best`` and its config hash."""
    by_config = {name: group for name, group in table.groupby("config", sort=False)} if len(table) else {}
    rows = [point_row(point, by_config[point.name]) for point in points
            if point is not None and point.name in by_config]
    return _ranked(sweep, pd.DataFrame(rows))


def point_row(point: SweepPoint, rows: pd.DataFrame) -> dict:
    """The row of ``points.csv`` of one point from its Table I rows (before the ranking)."""
    return {"point": point.index, "config": point.name, **point.params, **point_figures(rows),
            "config_hash": str(rows["config_hash"].iloc[0])}


class MotionKeeper:
    """Full records of the points worth keeping, under ``OUT/points/<point>/``.

    :meth:`store` takes each new record: with ``keep_motion`` other than ``none`` it appends
    the whole record to the point's folder, and it returns the record as ``trials.jsonl``
    keeps it (no time series, no motion log, the point's parameters added). When a point's
    last trial arrives, the points that can no longer be the best or on the front lose their
    folder (``keep_motion: front``).
    """

    def __init__(self, sweep: SweepConfig, out_dir: Path | None, points: dict[str, SweepPoint],
                 trials_per_point: int, finished: list[dict] = ()):
        self.sweep, self.out_dir, self.points = sweep, out_dir, points
        self.trials_per_point = trials_per_point
        self.rows: dict[str, list[dict]] = {}
        self.complete: dict[str, dict] = {}  # point name -> its points.csv row, once complete
        for record in finished:
            self.rows.setdefault(record["config"], []).append(record)
        for name in list(self.rows):
            self._completed(name)

    def _completed(self, name: str) -> bool:
        """Whether the point has all its trials (its row is computed once, when it has)."""
        if name not in self.complete and name in self.points and \
                len(self.rows.get(name, ())) >= self.trials_per_point:
            self.complete[name] = point_row(self.points[name], table_from_records(self.rows[name]))
        return name in self.complete

    def folder(self, name: str) -> Path:
        return Path(self.out_dir) / "points" / name

    def store(self, record: dict) -> dict:
        point = self.points.get(record.get("config"))
        if point is None:
            return record
        record = {**record, "point": point.index, **point.params}
        if self.out_dir is not None and self.sweep.keep_motion != "none":
            self.folder(point.name).mkdir(parents=True, exist_ok=True)
            RecordStore(self.folder(point.name) / "trials.jsonl").append(record)
        slim = {k: v for k, v in record.items() if k != "motion"}
        slim["series"] = None
        self.rows.setdefault(point.name, []).append(slim)
        if self._completed(point.name):
            self.prune()
        return slim

    def kept(self) -> set[str]:
        """The complete points that are the best or on the front so far."""
        if not self.complete:
            return set()
        ranked = _ranked(self.sweep, pd.DataFrame(list(self.complete.values())))
        return set(ranked.loc[ranked["pareto"] | ranked["best"], "config"])

    def prune(self) -> None:
        if self.out_dir is None or self.sweep.keep_motion != "front":
            return
        keep = self.kept()
        for name in self.complete:
            if name not in keep:
                shutil.rmtree(self.folder(name), ignore_errors=True)


@dataclass
class SweepResult:
    """What a sweep produced.

    Attributes:
        points: Every point (in order).
        table: Table I rows of every trial, the point's parameters as columns.
        figures: One row per point with trials (see :func:`points_table`).
        records: The trial records as ``trials.jsonl`` keeps them.
        evaluation: The evaluation(s) behind it (interruption, resume notes).
        wall_s: Wall time of the trials [s].
        notes: Lines for the report (a tune sweep's failed trials).
    """

    points: list[SweepPoint]
    table: pd.DataFrame
    figures: pd.DataFrame
    records: list[dict]
    evaluation: EvaluationResult
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def best(self) -> SweepPoint | None:
        rows = self.figures[self.figures["best"]] if len(self.figures) else []
        return self.points[int(rows["point"].iloc[0])] if len(rows) else None

    @property
    def front(self) -> list[SweepPoint]:
        if not len(self.figures):
            return []
        return [self.points[int(i)] for i in self.figures.loc[self.figures["pareto"], "point"]]


def trials_per_point(config: ExperimentConfig, solvers: list[str] | None) -> int:
    return len(config.trajectories) * len(solvers or config.solvers) * len(config.simulation.seeds)


def run_sweep(sweep: SweepConfig, points: list[SweepPoint], config_path: str, *,
              solvers: list[str] | None = None, sim: str | None = None, executor=None,
              out_dir: Path | None = None, resume: bool = False,
              progress: Callable[[dict, int, int], None] | None = None) -> SweepResult:
    """Run every trial of every point (``grid``, ``zip`` and ``random`` sweeps).

    The trials go through :func:`~wbmpc.evaluation.evaluate.evaluate` (so ``--resume``, the
    executors, crash isolation and interruption behave as for ``wbmpc evaluate``).
    """
    pairs = [(config_path, p.config) for p in points]
    by_name = {p.name: p for p in points}
    previous = []
    if resume and out_dir is not None:
        keys = {t.key for t in make_tasks(pairs, solvers, sim)}
        previous = [r for r in RecordStore(Path(out_dir) / "trials.jsonl").read() if r.get("key") in keys]
    keeper = MotionKeeper(sweep, out_dir, by_name,
                          trials_per_point(points[0].config, solvers) if points else 1, previous)
    start = time.perf_counter()
    result = evaluate(pairs, solvers, sim=sim, executor=executor, out_dir=out_dir, resume=resume,
                      progress=progress, on_record=keeper.store)
    wall = time.perf_counter() - start
    return finish(sweep, points, result, wall)


def finish(sweep: SweepConfig, points: list[SweepPoint], result: EvaluationResult,
           wall_s: float) -> SweepResult:
    """The sweep's tables from the records of its evaluation."""
    records = result.records  # each with its point's number and parameters (MotionKeeper.store)
    table = table_from_records(records)
    figures = points_table(sweep, points, table)
    return SweepResult(points, table, figures, records, result, wall_s)

