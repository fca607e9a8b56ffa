"""Solver registry: the built-in OCP solvers by name.

``riccati``: multiple-shooting Gauss-Newton SQP whose LQ subproblems are solved exactly by
the built-in Riccati recursion. ``slq``: the paper's single-shooting SLQ.
"""

from __future__ import annotations

from ..errors import SolverNotFoundError
from .riccati import LQSolution, RiccatiSolver
from .slq import SLQSolver
from .solver import OCPSolver, SolverSettings
from .sqp import SQPSolver

__all__ = [
    "OCPSolver",
    "SolverSettings",
    "SQPSolver",
    "SLQSolver",
    "RiccatiSolver",
    "LQSolution",
    "SOLVERS",
    "solver_names",
    "solver_class",
    "make_solver",
]

SOLVERS: dict[str, type[OCPSolver]] = {"riccati": SQPSolver, "slq": SLQSolver}


def solver_names() -> list[str]:
    """Names of every registered solver, sorted."""
    return sorted(SOLVERS)


def solver_class(name: str) -> type[OCPSolver]:
    """The solver class registered as ``name``.

    Raises:
        SolverNotFoundError: no solver of that name; the message lists the valid ones.
    """
    try:
        return SOLVERS[name]
    except KeyError:
        raise SolverNotFoundError(
            f"unknown solver {name!r}; valid solvers: {', '.join(solver_names())}"
        ) from None


def make_solver(name: str, ocp, settings: SolverSettings = SolverSettings()) -> OCPSolver:
    """Instantiate the solver registered as ``name`` for ``ocp`` (see :func:`solver_class`)."""
    return solver_class(name)(ocp, settings)
