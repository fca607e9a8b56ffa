"""Every backend qpsolvers supports, through ``qpsolvers.solve_problem`` (its one-shot API)."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as spa

from .backend import QPBackend, QPResult, QPSettings
from .settings import backend_settings
from .transcription import QPData

__all__ = ["QpsolversBackend", "BACKEND_INFO"]

#: Backends (through qpsolvers) given the sparse form's hard bounds as lb/ub with infinite
#: entries instead of +-G rows; empty: qpsolvers' box conversion does not filter infinities.
_BOX_BOUNDS: set[str] = set()


#: Wrappers of qpsolvers that ignore (and warn about) initial values.
_NO_INITVALS = {"ecos", "highs"}


#: Per backend: (natural QP form, pip package or "" when not on PyPI, kind) -- kind is how it converges, which sets
#: the tolerance the tests hold it to: interior-point and active-set backends solve to
#: numerical precision, first-order ones (ADMM, augmented Lagrangian, splitting) to ~eps.
BACKEND_INFO: dict[str, tuple[str, str, str]] = {
    "proxqp": ("sparse", "proxsuite", "augmented-lagrangian"),
    "piqp": ("sparse", "piqp", "interior-point"),
    "osqp": ("sparse", "osqp", "first-order"),
    "clarabel": ("sparse", "clarabel", "interior-point"),
    "scs": ("sparse", "scs", "first-order"),
    "qpalm": ("sparse", "qpalm", "augmented-lagrangian"),
    # HiGHS's active-set QP solver stops ~6e-5 short of feasibility on the sparse form's
    # dynamics rows once hard bounds are active; the condensed form has no equalities.
    "highs": ("condensed", "highspy", "active-set"),
    # CVXOPT's rank test (rank [P; A; G] = n) trips on the sparse form's PSD state Hessian
    "cvxopt": ("condensed", "cvxopt", "interior-point"),
    "kvxopt": ("condensed", "kvxopt", "interior-point"),
    "daqp": ("condensed", "daqp", "active-set"),
    "quadprog": ("condensed", "quadprog", "active-set"),
    "ecos": ("condensed", "ecos", "interior-point"),
    "pyqpmad": ("condensed", "pyqpmad", "active-set"),
    "gurobi": ("sparse", "gurobipy", "interior-point"),
    "mosek": ("sparse", "mosek", "interior-point"),
    "copt": ("sparse", "coptpy", "interior-point"),
    "qpoases": ("condensed", "", "active-set"),
    "qpswift": ("condensed", "", "interior-point"),
    "sip": ("sparse", "sip-python", "interior-point"),
    "nppro": ("condensed", "", "active-set"),
    "jaxopt_osqp": ("condensed", "jaxopt", "first-order"),
    "qpax": ("condensed", "qpax", "interior-point"),
    "pdhcg": ("sparse", "pdhcg", "first-order"),
    "qtqp": ("sparse", "qtqp", "interior-point"),
}


class QpsolversBackend(QPBackend):
    """Any backend through ``qpsolvers.solve_problem`` (one-shot API).

    Warm start: the SQP's QP variables are *steps* from the current guess, which is the
    previous MPC plan shifted in time, so the previous solution is ``x = 0``; it is passed as
    ``initvals`` to the backends that accept initial values.
    """

    def __init__(self, backend: str, form: str, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self.name = backend
        self.form = form
        self.bounds_as_box = backend in _BOX_BOUNDS
        self._kwargs = backend_settings(backend, settings)
        import qpsolvers
        self._sparse_only = backend not in qpsolvers.dense_solvers
        self._initvals: np.ndarray | None = None

    def solve(self, qp: QPData) -> QPResult:
        import qpsolvers

        tic = time.perf_counter()
        P, G, A = qp.P, qp.G, qp.A
        if self._sparse_only and not spa.issparse(P):  # a condensed QP for a sparse-only backend
            P = spa.csc_matrix(P)
            G = None if G is None else spa.csc_matrix(G)
            A = None if A is None else spa.csc_matrix(A)
        problem = qpsolvers.Problem(P, qp.q, G, qp.h, A, qp.b, qp.lb, qp.ub)
        try:
            if self._initvals is None or self._initvals.shape[0] != qp.n:
                self._initvals = np.zeros(qp.n)  # the zero step (see the class docstring)
            initvals = None if self.name in _NO_INITVALS else self._initvals
            solution = qpsolvers.solve_problem(problem, solver=self.name, initvals=initvals,
                                               **self._kwargs)
        except Exception as err:  # noqa: BLE001 - the adapter boundary, see module docstring
            return QPResult(None, "qp_error", time.perf_counter() - tic,
                            f"{type(err).__name__}: {err}")
        return self.finish(solution.x, bool(solution.found), tic, y=solution.y, z=solution.z,
                            z_box=solution.z_box)
