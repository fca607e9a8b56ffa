"""Comparing a run's Table I with a baseline: regressions, improvements, new and missing rows.

Rows are matched on (config, trajectory, solver, seed, plant). A baseline row of a config,
solver and plant the run covered that the run does not have is **missing** and fails the
comparison (a trajectory or a seed dropped from the config); baseline rows of the configs,
solvers or plants the run did not cover (``--solver`` narrowed it, the baseline holds another
config) are out of its scope and only counted. For every accuracy column the
signed change ``current - baseline`` is a **regression** when it exceeds both the absolute
tolerance of its kind (position [m] or rotation [deg]) and ``relative`` times the baseline
value (:class:`~wbmpc.evaluation.config.RegressionConfig`, per config); an equally large
decrease is an improvement. A row whose status was ``ok`` and is not any more is a regression,
and so is a goal row that reached its goal in the baseline and does not now.
Timing columns are never gated: each row's MPC update time is divided by the median update time
of the config's reference solver (``riccati`` if it ran, else the first solver) *in the same
run*, and those ratios are shown next to each other (a run on a slower machine does not look
like a regression).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError
from .config import ExperimentConfig, RegressionConfig
from .statistics import goal_reached
from .wording import counted

__all__ = ["ROW_KEY", "POSITION_COLUMNS", "ROTATION_COLUMNS", "Change", "TableDiff",
           "read_table", "tolerances_beside", "diff_tables"]

ROW_KEY = ("config", "trajectory", "solver", "seed", "sim")
POSITION_COLUMNS = ("mu_pos_m", "sigma_pos_m", "max_pos_m", "final_pos_m", "goal_pos_m")
ROTATION_COLUMNS = ("mu_rot_deg", "sigma_rot_deg", "final_rot_deg", "goal_rot_deg")
#: Columns every Table I has; the others above are compared where both tables have them.
_REQUIRED = ("mu_pos_m", "sigma_pos_m", "max_pos_m", "mu_rot_deg", "sigma_rot_deg")


def _row_name(row: tuple) -> str:
    config, trajectory, solver, seed, sim = row
    return f"{config}/{trajectory}/{solver}/seed {seed}/{sim}"


@dataclass(frozen=True)
class Change:
    """One accuracy figure of one row, against the baseline.

    Attributes:
        row: The row key (config, trajectory, solver, seed, plant).
        column: The Table I column.
        baseline, current: The values [m or deg].
        allowed: The tolerance the change is held to: ``max(absolute, relative * |baseline|)``.
    """

    row: tuple
    column: str
    baseline: float
    current: float
    allowed: float

    @property
    def delta(self) -> float:
        return self.current - self.baseline

    @property
    def verdict(self) -> str:
        """``regression``, ``improvement`` or ``same`` (within the tolerance)."""
        if not np.isfinite(self.current) and np.isfinite(self.baseline):
            return "regression"
        if np.isfinite(self.current) and not np.isfinite(self.baseline):
            return "improvement"
        if self.delta > self.allowed:
            return "regression"
        if self.delta < -self.allowed:
            return "improvement"
        return "same"

    def describe(self) -> str:
        """``ROW: COLUMN OLD -> NEW UNIT (DELTA; tolerance T)``, positions in mm, rotations in
        degrees (as Table I shows them)."""
        position = self.column in POSITION_COLUMNS
        unit, scale = ("mm", 1e3) if position else ("deg", 1.0)
        rel = f", {100 * self.delta / self.baseline:+.1f} %" if self.baseline else ""
        return (f"{_row_name(self.row)}: {self.column} {self.baseline * scale:.4g} -> "
                f"{self.current * scale:.4g} {unit} ({self.delta * scale:+.3g} {unit}{rel}; "
                f"tolerance {self.allowed * scale:.3g} {unit})")


@dataclass
class TableDiff:
    """Everything that differs between a baseline table and a current one.

    Attributes:
        changes: Every accuracy figure of every matched row.
        status_changes: ``(row, baseline status, current status)`` where the status changed.
        new_rows: Rows only in the current table.
        missing_rows: Baseline rows of a (config, solver, plant) the run covered that it does
            not have (they fail the comparison).
        out_of_scope: Baseline rows of a (config, solver, plant) the run did not cover.
        timing: ``(row, baseline ratio, current ratio)``: MPC update time over the run's
            reference solver's (see the module docstring); informative, never gated.
    """

    changes: list[Change] = field(default_factory=list)
    status_changes: list[tuple[tuple, str, str]] = field(default_factory=list)
    new_rows: list[tuple] = field(default_factory=list)
    missing_rows: list[tuple] = field(default_factory=list)
    out_of_scope: list[tuple] = field(default_factory=list)
    timing: list[tuple[tuple, float, float]] = field(default_factory=list)

    @property
    def regressions(self) -> list[Change]:
        return [c for c in self.changes if c.verdict == "regression"]

    @property
    def improvements(self) -> list[Change]:
        return [c for c in self.changes if c.verdict == "improvement"]

    @property
    def status_regressions(self) -> list[tuple[tuple, str, str]]:
        return [s for s in self.status_changes if s[1] == "ok" and s[2] != "ok"]

    @property
    def failed(self) -> bool:
        return bool(self.regressions or self.status_regressions or self.missing_rows)

    def failure_counts(self) -> list[str]:
        """What fails the comparison, counted (``['1 regression', '2 missing rows']``)."""
        out = []
        if self.regressions or self.status_regressions:
            out.append(counted(len(self.regressions) + len(self.status_regressions), "regression"))
        if self.missing_rows:
            out.append(counted(len(self.missing_rows), "missing row"))
        return out

    def messages(self) -> list[str]:
        """One line per regression and missing row (what CI prints)."""
        lines = [f"regression: {c.describe()}" for c in self.regressions]
        lines += [f"regression: {_row_name(r)}: status {a} -> {b}" for r, a, b in self.status_regressions]
        lines += [f"missing row (in the baseline, not run): {_row_name(r)}" for r in self.missing_rows]
        return lines

    def change_of(self, row: tuple, column: str) -> Change | None:
        for c in self.changes:
            if c.row == row and c.column == column:
                return c
        return None

    def summary_lines(self) -> list[str]:
        """A human-readable account: regressions, improvements, status changes, new and
        missing rows, counts."""
        out = self.messages()
        out += [f"improvement: {c.describe()}" for c in self.improvements]
        out += [f"status: {_row_name(r)}: {a} -> {b}" for r, a, b in self.status_changes
                if (r, a, b) not in self.status_regressions]
        out += [f"new row (not in the baseline): {_row_name(r)}" for r in self.new_rows]
        matched = len({c.row for c in self.changes})
        out.append(f"{counted(matched, 'row')} compared: "
                   f"{counted(len(self.regressions) + len(self.status_regressions), 'regression')}, "
                   f"{counted(len(self.improvements), 'improvement')}, {len(self.new_rows)} new, "
                   f"{len(self.missing_rows)} missing")
        if self.out_of_scope:
            out.append(f"{counted(len(self.out_of_scope), 'baseline row')} of configs, solvers or "
                       "plants this run did not cover: not compared")
        return out


def read_table(path: str | Path) -> tuple[pd.DataFrame, Path]:
    """A run's table1.csv, given the file or its folder; returns the table and the folder.

    Raises:
        ConfigError: the path does not exist or holds no readable table1.csv.
    """
    path = Path(path)
    csv = path / "table1.csv" if path.is_dir() else path
    if not csv.is_file():
        raise ConfigError([(str(path), "no table1.csv here (a folder written by wbmpc evaluate, "
                                       "or a table1.csv file)")])
    try:
        table = pd.read_csv(csv)
    except UnicodeDecodeError as err:
        raise ConfigError([(str(csv), f"not a CSV table: byte {err.start} is not text (a "
                                      "table1.csv written by wbmpc evaluate is UTF-8)")]) from err
    except pd.errors.ParserError as err:
        where = str(err).split("line", 1)[-1].split(",")[0].strip() if "line" in str(err) else "?"
        raise ConfigError([(str(csv), f"not a CSV table: line {where} has another number of "
                                      "fields than the header")]) from err
    except pd.errors.EmptyDataError as err:
        raise ConfigError([(str(csv), "not a CSV table: the file is empty")]) from err
    except (OSError, ValueError) as err:
        raise ConfigError([(str(csv), f"cannot read the table: {err}")]) from err
    missing = [c for c in (*ROW_KEY, "status", *_REQUIRED) if c not in table]
    if missing:
        raise ConfigError([(str(csv), f"not a Table I of wbmpc: columns {missing} are missing")])
    return table, csv.parent


def tolerances_beside(folder: Path) -> dict[str, RegressionConfig]:
    """The ``gates.regression`` of every config in ``folder/configs.json`` (by config name)."""
    path = Path(folder) / "configs.json"
    if not path.is_file():
        return {}
    try:
        configs = [ExperimentConfig.model_validate(c) for c in json.loads(path.read_text()).values()]
    except (ValueError, OSError):
        return {}
    return {c.name: c.gates.regression for c in configs}


def _reference_times(table: pd.DataFrame) -> dict[str, float]:
    out = {}
    for config, rows in table.groupby("config", sort=False):
        solvers = list(dict.fromkeys(rows["solver"]))
        reference = "riccati" if "riccati" in solvers else solvers[0]
        out[config] = float(np.nanmedian(rows[rows["solver"] == reference]["mpc_step_ms_median"]))
    return out


def diff_tables(baseline: pd.DataFrame, current: pd.DataFrame,
                tolerances: dict[str, RegressionConfig] | None = None,
                default: RegressionConfig = RegressionConfig()) -> TableDiff:
    """Compare two Table I frames row by row (see the module docstring).

    ``tolerances`` maps a config name to its tolerances; configs not in it use ``default``.
    """
    tolerances = tolerances or {}
    key = list(ROW_KEY)
    base = {tuple(r[k] for k in key): r for _, r in baseline.iterrows()}
    cur = {tuple(r[k] for k in key): r for _, r in current.iterrows()}
    covered = {(k[0], k[2], k[4]) for k in cur}  # (config, solver, plant) the run covered
    absent = [k for k in base if k not in cur]
    diff = TableDiff(new_rows=[k for k in cur if k not in base],
                     missing_rows=[k for k in absent if (k[0], k[2], k[4]) in covered],
                     out_of_scope=[k for k in absent if (k[0], k[2], k[4]) not in covered])
    has_timing = "mpc_step_ms_median" in baseline and "mpc_step_ms_median" in current
    ref_base = _reference_times(baseline) if has_timing else {}
    ref_cur = _reference_times(current) if has_timing else {}
    for row, c in cur.items():
        if row not in base:
            continue
        b = base[row]
        tol = tolerances.get(row[0], default)
        for column in (*POSITION_COLUMNS, *ROTATION_COLUMNS):
            if column not in b or column not in c:
                continue
            absolute = tol.position_m if column in POSITION_COLUMNS else tol.rotation_deg
            old, new = float(b[column]), float(c[column])
            if not (np.isfinite(old) or np.isfinite(new)):
                continue
            allowed = max(absolute, tol.relative * abs(old)) if np.isfinite(old) else absolute
            diff.changes.append(Change(row, column, old, new, allowed))
        if b["status"] != c["status"]:
            diff.status_changes.append((row, str(b["status"]), str(c["status"])))
        elif "goal_success" in b and "goal_success" in c and goal_reached(b["goal_success"]) \
                and not goal_reached(c["goal_success"]):
            diff.status_changes.append((row, "ok", "ok but goal not reached"))
        if has_timing:
            rb, rc = ref_base.get(row[0]), ref_cur.get(row[0])
            if rb and rc:
                diff.timing.append((row, float(b["mpc_step_ms_median"]) / rb,
                                    float(c["mpc_step_ms_median"]) / rc))
    return diff
