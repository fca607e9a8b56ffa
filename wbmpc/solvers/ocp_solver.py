"""Base class of the OCP solvers and their shared settings."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..control.ocp import OptimalControlProblem
from ..control.plan import Plan
from ..errors import SolverUnavailableError
from .qp.backend import QPSettings

__all__ = ["SolverSettings", "SolveTimes", "OCPSolver"]


@dataclass(frozen=True)
class SolverSettings:
    """Iteration control shared by every OCP solver.

    Attributes:
        max_iterations: Iterations per solve; 1 is a real-time iteration (RTI).
        tolerance: Converged when the max-norm of the input step [input units] and of the
            shooting defects [tangent units] fall below it.
        line_search: Backtracking on the merit function (cost + nu |defects|_1).
        max_line_search_steps: Halvings of the step before giving up on a decrease.
        armijo: Sufficient-decrease constant of the line search.
        qp: Settings of the QP backend (ignored by the built-in Riccati and SLQ solvers).
    """

    max_iterations: int = 1
    tolerance: float = 1e-6
    line_search: bool = False
    max_line_search_steps: int = 12
    armijo: float = 1e-4
    qp: QPSettings = field(default_factory=QPSettings)


@dataclass
class SolveTimes:
    """Wall time [s] of one solve, accumulated over its iterations (see :class:`~wbmpc.control.Plan`)."""

    linearize_s: float = 0.0
    solve_s: float = 0.0
    qp_s: float = 0.0
    gains_s: float = 0.0
    transcription_s: float = 0.0


class OCPSolver(ABC):
    """Solves an :class:`~wbmpc.control.OptimalControlProblem` from an initial guess.

    A solver is a :class:`~wbmpc.control.mpc.PlanSolver`: the MPC only calls :meth:`solve`.
    """

    name: str = "solver"
    #: Whether the solver enforces hard limits (QP inequalities); see :class:`~wbmpc.control.HardBounds`.
    supports_inequalities: bool = False
    #: Whether the solver enforces hard state constraints (:mod:`wbmpc.control.constraints`).
    supports_constraints: bool = False
    description: str = ""

    def __init__(self, ocp: OptimalControlProblem, settings: SolverSettings = SolverSettings()):
        if ocp.hard_bounds.any and not self.supports_inequalities:
            raise SolverUnavailableError(
                f"solver {self.name!r} cannot enforce hard limits; use an inequality-capable "
                "backend (see `wbmpc solvers`)")
        if getattr(ocp, "constraints", None) is not None and not self.supports_constraints:
            raise SolverUnavailableError(
                f"solver {self.name!r} cannot enforce hard collision constraints; use a QP "
                "backend that takes them (see `wbmpc solvers`)")
        self.ocp = ocp
        self.settings = settings

    @abstractmethod
    def solve(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray) -> Plan:
        """Improve the guess (X (N+1, nq), U (N, nu)) for initial state x0 on ``ocp.times``."""

    def make_plan(self, X: np.ndarray, U: np.ndarray, gains: np.ndarray, status: str,
                  iterations: int, times: SolveTimes, **diagnostics) -> Plan:
        """The :class:`~wbmpc.control.Plan` of a solve on the OCP's current horizon: states X
        (N+1, nq), inputs U (N, nu), gains (N, nu, nx), the status (``solved``,
        ``max_iterations`` or why it failed), the iterations, the :class:`SolveTimes`, and
        diagnostics by the names of :class:`~wbmpc.control.Plan`'s fields."""
        return Plan(self.ocp.t0, self.ocp.dt, X, U, gains, status=status, iterations=iterations,
                    linearize_s=times.linearize_s, solve_s=times.solve_s, qp_s=times.qp_s,
                    gains_s=times.gains_s, transcription_s=times.transcription_s,
                    backend=self.name, **diagnostics)
