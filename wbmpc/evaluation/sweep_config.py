"""The schema of a config's ``sweep:`` section and the figures a sweep can rank points by.

A sweep turns one config into many (*points*): each axis names a config field by its dotted
path (``weights.end_effector``, ``mpc.steps``, ``trajectories[lateral_long].line.speed``,
``mpc.qp.options.max_iter``) and the values it takes. ``kind`` says how the axes combine:

- ``grid``: every combination (the product of the axes' ``values``);
- ``zip``: the i-th value of every axis together (the axes have equal lengths);
- ``random``: ``samples`` points drawn with ``seed``, each axis uniform in ``[low, high]``,
  log-uniform (``log: true``), integer (``integer: true``) or a choice among ``values``;
- ``tune``: Optuna chooses ``trials`` points (TPE for one objective, NSGA-II for several),
  the axes as for ``random``.

Every point is scored by the *figures* of :data:`FIGURES` (each a reduction of a Table I column
over the point's trajectories, solvers and seeds); ``objectives`` rank the points,
``constraints`` (``"min_env_clearance_m >= 0.02"``, ``"status == ok"``) make them feasible.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, field_validator, model_validator

from ..strict_model import StrictModel

__all__ = ["FIGURES", "SweepAxis", "Objective", "Constraint", "SweepConfig", "parse_constraint",
           "MAX_POINTS"]

#: Points a sweep may have unless ``--max-points`` says otherwise.
MAX_POINTS = 1000

#: The figures of a point: Table I column -> (reduction over the point's trials, meaning).
#: ``mean`` figures also get a ``<name>_std`` column (the spread over the trials).
FIGURES: dict[str, tuple[str, str]] = {
    "mu_pos_m": ("mean", "mean position error [m]"),
    "sigma_pos_m": ("mean", "standard deviation of the position error [m]"),
    "mu_rot_deg": ("mean", "mean rotation error [deg]"),
    "sigma_rot_deg": ("mean", "standard deviation of the rotation error [deg]"),
    "max_pos_m": ("max", "largest position error [m]"),
    "final_pos_m": ("mean", "position error at the end [m]"),
    "final_rot_deg": ("mean", "rotation error at the end [deg]"),
    "mu_pos_est_m": ("mean", "mean position error against the estimate [m]"),
    "mu_rot_est_deg": ("mean", "mean rotation error against the estimate [deg]"),
    "qp_failures": ("sum", "failed QP solves"),
    "mpc_step_ms_median": ("mean", "median MPC update time [ms] (wall clock)"),
    "mpc_step_ms_p95": ("max", "95th percentile of the MPC update time [ms] (wall clock)"),
    "qp_ms_median": ("mean", "median QP time [ms] (wall clock)"),
    "min_clearance_m": ("min", "smallest arm-base and arm-arm clearance [m]"),
    "min_arm_base_clearance_m": ("min", "smallest arm-base clearance [m]"),
    "min_self_clearance_m": ("min", "smallest arm-arm clearance [m]"),
    "min_env_clearance_m": ("min", "smallest robot-obstacle clearance [m]"),
    "collision_steps": ("sum", "steps in self-contact"),
    "env_collision_steps": ("sum", "steps in contact with an obstacle"),
    "max_joint_limit_violation_rad": ("max", "largest joint-limit violation [rad]"),
    "max_base_pitch_deg": ("max", "largest base pitch [deg]"),
    "max_slack_m": ("max", "largest hard-constraint slack [m]"),
    "blocked_s": ("sum", "time a hard constraint held the stroke [s]"),
    "realtime_factor": ("min", "simulated / wall time of the slowest trial"),
    "ok_share": ("share", "share of the point's trials whose status is ok"),
}
#: Figures that exist only when the config has an ``environment:`` section.
ENVIRONMENT_FIGURES = ("min_env_clearance_m", "env_collision_steps")

_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(>=|<=|>|<|==)\s*(\S+)\s*$")


def _known_figure(name: str) -> str:
    if name not in FIGURES:
        raise ValueError(f"unknown figure {name!r}; figures: {', '.join(FIGURES)}")
    return name


class Objective(StrictModel):
    """A figure to minimise or maximise (a plain figure name means minimise)."""

    figure: str
    direction: Literal["minimize", "maximize"] = "minimize"

    @model_validator(mode="before")
    @classmethod
    def _from_name(cls, data):
        return {"figure": data} if isinstance(data, str) else data

    @field_validator("figure")
    @classmethod
    def _figure(cls, value: str) -> str:
        return _known_figure(value)

    def key(self, value: float) -> float:
        """``value`` in the minimising sense (NaN: the worst)."""
        if not math.isfinite(value):
            return math.inf
        return value if self.direction == "minimize" else -value


class Constraint(StrictModel):
    """``figure op bound``; ``status == ok`` is ``ok_share >= 1``."""

    figure: str
    op: Literal[">=", "<=", ">", "<"]
    bound: float

    def holds(self, value: float) -> bool:
        """Whether ``value`` meets the constraint (NaN never does)."""
        if not math.isfinite(value):
            return False
        return {">=": value >= self.bound, "<=": value <= self.bound, ">": value > self.bound,
                "<": value < self.bound}[self.op]

    def violation(self, value: float) -> float:
        """How far ``value`` is from meeting it (0 when it does; Optuna's convention: > 0 infeasible)."""
        if not math.isfinite(value):
            return 1e9
        if self.op in (">=", ">"):
            return max(0.0, self.bound - value) + (1e-12 if self.op == ">" and value == self.bound else 0.0)
        return max(0.0, value - self.bound) + (1e-12 if self.op == "<" and value == self.bound else 0.0)

    def __str__(self) -> str:
        return f"{self.figure} {self.op} {self.bound:g}"


def parse_constraint(text: str) -> Constraint:
    """``"min_env_clearance_m >= 0.02"`` or ``"status == ok"`` as a :class:`Constraint`."""
    match = _CONSTRAINT.match(text)
    if not match:
        raise ValueError(f"{text!r} is not 'FIGURE OP NUMBER' (OP one of >=, <=, >, <) or "
                         "'status == ok'")
    figure, op, bound = match.groups()
    if figure == "status":
        if op != "==" or bound != "ok":
            raise ValueError(f"{text!r}: the only status constraint is 'status == ok'")
        return Constraint(figure="ok_share", op=">=", bound=1.0)
    _known_figure(figure)
    if op == "==":
        raise ValueError(f"{text!r}: a figure is a real number; use >= or <=")
    try:
        value = float(bound)
    except ValueError:
        raise ValueError(f"{text!r}: {bound!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{text!r}: the bound must be finite")
    return Constraint(figure=figure, op=op, bound=value)


def _valid_constraint(text: str) -> str:
    parse_constraint(text)
    return text


class SweepAxis(StrictModel):
    """One swept config field: its dotted ``path`` and its ``values`` (grid, zip, and choices of
    random and tune), or a range ``[low, high]`` (random and tune)."""

    path: str = Field(min_length=1, description="dotted path of a config field, e.g. "
                                                "weights.end_effector or "
                                                "trajectories[lateral_long].line.speed")
    values: list[Any] | None = Field(None, min_length=1, max_length=MAX_POINTS,
                                     description="the values (grid, zip; a choice for random, tune)")
    low: float | None = Field(None, description="random, tune: the range's lower end")
    high: float | None = Field(None, description="random, tune: the range's upper end")
    log: bool = Field(False, description="random, tune: log-uniform in [low, high] (low > 0)")
    integer: bool = Field(False, description="random, tune: whole numbers in [low, high]")

    @model_validator(mode="after")
    def _values_or_range(self):
        has_range = self.low is not None or self.high is not None
        if self.values is not None and has_range:
            raise ValueError("give values or a range (low, high), not both")
        if self.values is None and not has_range:
            raise ValueError("give values, or a range with low and high")
        if has_range:
            if self.low is None or self.high is None:
                raise ValueError("a range needs both low and high")
            if not self.low < self.high:
                raise ValueError(f"low ({self.low:g}) must be below high ({self.high:g})")
            if self.log and self.low <= 0:
                raise ValueError(f"a log range needs low > 0 (got {self.low:g})")
            if self.integer and (self.low != int(self.low) or self.high != int(self.high)):
                raise ValueError("an integer range needs whole numbers for low and high")
        elif self.log or self.integer:
            raise ValueError("log and integer apply to a range (low, high), not to values")
        return self

    @property
    def is_range(self) -> bool:
        return self.values is None


class SweepConfig(StrictModel):
    """How a config becomes many: the axes, how they combine, what ranks the points."""

    kind: Literal["grid", "zip", "random", "tune"] = Field(
        "grid", description="grid: every combination; zip: the i-th values together; random: "
                            "seeded samples; tune: Optuna's choice")
    axes: list[SweepAxis] = Field(min_length=1, max_length=32)
    samples: int | None = Field(None, ge=1, le=100_000, description="random: how many points")
    trials: int | None = Field(None, ge=1, le=100_000, description="tune: how many points")
    seed: int = Field(0, ge=0, description="random and tune: the sampler's seed")
    sampler: Literal["tpe", "nsga2"] | None = Field(
        None, description="tune: Optuna's sampler (default: tpe for one objective, nsga2 for more)")
    objectives: list[Objective] = Field(
        default_factory=lambda: [Objective(figure="mu_pos_m")], min_length=1, max_length=4,
        description="the figures that rank the points (the first picks the best point)")
    constraints: list[Annotated[str, AfterValidator(_valid_constraint)]] = Field(
        default_factory=list, max_length=32,
        description="a point is feasible when every one holds, e.g. 'min_env_clearance_m >= 0.02', "
                    "'status == ok'")
    pareto: tuple[Objective, Objective] | None = Field(
        None, description="the two figures of the Pareto front (default: the first two "
                          "objectives, or the first and mpc_step_ms_median)")
    keep_motion: Literal["front", "all", "none"] = Field(
        "front", description="whose trials keep their time series and motion logs "
                             "(points/<point>/): the best point and the Pareto front, every "
                             "point, or none")

    @model_validator(mode="after")
    def _kind_fits(self):
        if self.kind in ("grid", "zip"):
            ranged = [a.path for a in self.axes if a.is_range]
            if ranged:
                raise ValueError(f"a {self.kind} sweep lists values; axes {ranged} give a range "
                                 "(ranges are for kind random or tune)")
        if self.kind == "zip":
            lengths = {a.path: len(a.values) for a in self.axes}
            if len(set(lengths.values())) > 1:
                raise ValueError(f"a zip sweep's axes need equal lengths; got {lengths}")
        if self.kind == "random" and self.samples is None:
            raise ValueError("a random sweep needs samples (the number of points)")
        if self.kind == "tune" and self.trials is None:
            raise ValueError("a tune sweep needs trials (the number of points Optuna chooses)")
        if self.kind != "random" and self.samples is not None:
            raise ValueError("samples is for kind random")
        if self.kind != "tune" and (self.trials is not None or self.sampler is not None):
            raise ValueError("trials and sampler are for kind tune")
        paths = [a.path for a in self.axes]
        repeated = sorted({p for p in paths if paths.count(p) > 1})
        if repeated:
            raise ValueError(f"each path may be swept once; repeated: {repeated}")
        return self

    @property
    def parsed_constraints(self) -> list[Constraint]:
        return [parse_constraint(c) for c in self.constraints]

    @property
    def front_objectives(self) -> tuple[Objective, Objective]:
        """The two figures of the Pareto front."""
        if self.pareto is not None:
            return self.pareto
        if len(self.objectives) >= 2:
            return self.objectives[0], self.objectives[1]
        return self.objectives[0], Objective(figure="mpc_step_ms_median")

    @property
    def sampler_name(self) -> str:
        return self.sampler or ("tpe" if len(self.objectives) == 1 else "nsga2")
