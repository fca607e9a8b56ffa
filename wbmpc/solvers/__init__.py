"""How the OCP is solved: SQP with Riccati LQ solves, the paper's SLQ, SQP with any QP backend,
and the registry that names them (see :mod:`wbmpc.solvers.registry`)."""

from __future__ import annotations

from .ocp_solver import OCPSolver, SolverSettings, SolveTimes
from .qp import QPBackend, QPResult, QPSettings
from .qp_sqp import QPSQPSolver
from .registry import (ENTRY_POINT_GROUP, SolverEntry, check_solver, make_solver,
                       registered_solvers, solver_entry, solver_names)
from .mpc_factory import INITIAL_SOLVE, make_mpc, make_ocp, paper_mpc
from .riccati import LQSolution, RiccatiSolver
from .slq import SLQSolver
from .sqp import SQPSolver

__all__ = [
    "OCPSolver", "SolverSettings", "SolveTimes", "SQPSolver", "SLQSolver", "QPSQPSolver",
    "RiccatiSolver", "LQSolution", "QPBackend", "QPResult", "QPSettings", "SolverEntry",
    "ENTRY_POINT_GROUP", "registered_solvers", "solver_entry", "solver_names", "check_solver",
    "make_solver", "make_mpc", "make_ocp", "paper_mpc", "INITIAL_SOLVE",
]
