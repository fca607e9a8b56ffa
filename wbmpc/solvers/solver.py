"""Base class of the OCP solvers and their shared settings."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..ocp import OptimalControlProblem
from ..plan import Plan
from .backends import QPSettings

__all__ = ["SolverSettings", "OCPSolver"]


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


class OCPSolver(ABC):
    """Solves an :class:`~wbmpc.ocp.OptimalControlProblem` from an initial guess."""

    name: str = "solver"
    #: Whether the solver enforces hard limits (QP inequalities); see :class:`~wbmpc.ocp.HardBounds`.
    supports_inequalities: bool = False
    description: str = ""

    def __init__(self, ocp: OptimalControlProblem, settings: SolverSettings = SolverSettings()):
        if ocp.hard_bounds.any and not self.supports_inequalities:
            from ..errors import SolverUnavailableError
            raise SolverUnavailableError(
                f"solver {self.name!r} cannot enforce hard limits; use an inequality-capable "
                "backend (see `wbmpc solvers`)")
        self.ocp = ocp
        self.settings = settings

    @abstractmethod
    def solve(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray) -> Plan:
        """Improve the guess (X (N+1, nq), U (N, nu)) for initial state x0 on ``ocp.times``."""
