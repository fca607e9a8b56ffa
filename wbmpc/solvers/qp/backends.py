"""QP backends: every solver qpsolvers supports, plus native warm-started proxsuite and piqp.

A backend takes a validated :class:`~wbmpc.solvers.qp.transcription.QPData` and returns a
:class:`QPResult`. It never raises for a failed solve: a backend that fails, raises or returns
non-finite values gives a result whose ``status`` says so (the MPC then keeps its previous plan).
This boundary is the one place below the batch runner that catches broadly, because the native
libraries behind qpsolvers raise whatever they like.

Generic settings (absolute / relative tolerance, iteration limit, time limit) are translated per
backend by :data:`SETTING_NAMES`; a backend without a native time limit is timed here and its
result is discarded when it ran over.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as spa

from .transcription import QPData

__all__ = ["QPSettings", "QPResult", "QPBackend", "QpsolversBackend", "ProxqpNativeBackend",
           "PiqpNativeBackend", "SETTING_NAMES", "BACKEND_INFO", "backend_settings"]


@dataclass(frozen=True)
class QPSettings:
    """Settings of the QP backends, translated per backend.

    Attributes:
        form: ``auto`` (the backend's natural form, see :data:`BACKEND_INFO`), ``sparse``
            (multiple shooting) or ``condensed`` (dense, inputs only).
        eps_abs: Absolute tolerance (primal/dual residuals, duality gap where the backend has one).
        eps_rel: Relative tolerance.
        max_iter: Iteration limit (None: the backend's default).
        time_limit_s: Wall-time limit per QP [s] (None: none).
        options: Extra backend-specific options, passed through unchanged.
    """

    form: str = "auto"
    eps_abs: float = 1e-9
    eps_rel: float = 0.0
    max_iter: int | None = None
    time_limit_s: float | None = None
    options: dict = field(default_factory=dict)


#: Generic setting -> the backend's own option name(s). Missing: the backend has no such option.
SETTING_NAMES: dict[str, dict[str, tuple[str, ...]]] = {
    "proxqp": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",)},
    "piqp": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",)},
    "osqp": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",),
             "time_limit_s": ("time_limit",)},
    "clarabel": {"eps_abs": ("tol_gap_abs", "tol_feas"), "eps_rel": ("tol_gap_rel",),
                 "max_iter": ("max_iter",), "time_limit_s": ("time_limit",)},
    "scs": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iters",),
            "time_limit_s": ("time_limit_secs",)},
    "qpalm": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",),
              "time_limit_s": ("time_limit",)},
    "highs": {"eps_abs": ("primal_feasibility_tolerance", "dual_feasibility_tolerance"),
              "time_limit_s": ("time_limit",)},
    "daqp": {"eps_abs": ("primal_tol",), "max_iter": ("iter_limit",),
             "time_limit_s": ("time_limit",)},
    "quadprog": {},
    "cvxopt": {"eps_abs": ("abstol", "feastol"), "eps_rel": ("reltol",), "max_iter": ("maxiters",)},
    "kvxopt": {"eps_abs": ("abstol", "feastol"), "eps_rel": ("reltol",), "max_iter": ("maxiters",)},
    "ecos": {"eps_abs": ("abstol", "feastol"), "eps_rel": ("reltol",), "max_iter": ("max_iters",)},
    "pyqpmad": {"eps_abs": ("tolerance",), "max_iter": ("max_iter",)},
    "gurobi": {"eps_abs": ("OptimalityTol", "FeasibilityTol"), "max_iter": ("BarIterLimit",),
               "time_limit_s": ("TimeLimit",)},
}

# Values a backend cannot take: a floor on tolerances (an interior-point method stops making
# progress below ~1e-10 in double precision; 0 relative tolerance is refused by some).
_FLOORS = {"eps_abs": 1e-12, "eps_rel": 0.0}
# ECOS refuses a zero relative tolerance and reports "inaccurate" below ~1e-8 on these QPs
_BACKEND_FLOORS = {"ecos": {"eps_abs": 1e-7, "eps_rel": 1e-7}}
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
    "hpipm": ("condensed", "", "interior-point"),
    "sip": ("sparse", "sip-python", "interior-point"),
    "nppro": ("condensed", "", "active-set"),
    "jaxopt_osqp": ("condensed", "jaxopt", "first-order"),
    "qpax": ("condensed", "qpax", "interior-point"),
    "pdhcg": ("sparse", "pdhcg", "first-order"),
    "qtqp": ("sparse", "qtqp", "interior-point"),
}

# Options every solve of a backend gets unless the config overrides them. OSQP's solution
# polishing (an active-set refinement) makes its answers exact when it succeeds.
_DEFAULT_OPTIONS = {"osqp": {"polishing": True, "raise_error": False},
                    "highs": {"output_flag": False}}


def backend_settings(backend: str, settings: QPSettings) -> dict:
    """The backend's own keyword arguments for the generic settings (:data:`SETTING_NAMES`)."""
    names = SETTING_NAMES.get(backend, {})
    out = dict(_DEFAULT_OPTIONS.get(backend, {}))
    for generic in ("eps_abs", "eps_rel", "max_iter", "time_limit_s"):
        value = getattr(settings, generic)
        if value is None:
            continue
        floor = _BACKEND_FLOORS.get(backend, {}).get(generic, _FLOORS.get(generic))
        if floor is not None:
            value = max(value, floor)
        for name in names.get(generic, ()):
            out[name] = value
    out.update(settings.options)
    return out


@dataclass
class QPResult:
    """Outcome of one QP solve: ``x`` (None on failure), a status, the wall time [s]."""

    x: np.ndarray | None
    status: str
    solve_s: float
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "solved"


class QPBackend:
    """One QP solver behind a uniform call; ``form`` is the transcription it wants."""

    name = "qp"
    form = "sparse"
    upper_triangular_cost = False
    #: Hard bounds as lb/ub with infinite entries (True) or as finite G rows (False).
    bounds_as_box = False

    def __init__(self, settings: QPSettings = QPSettings()):
        self.settings = settings

    def solve(self, qp: QPData) -> QPResult:  # pragma: no cover - interface
        raise NotImplementedError

    def _finish(self, x, found: bool, tic: float, message: str = "") -> QPResult:
        elapsed = time.perf_counter() - tic
        limit = self.settings.time_limit_s
        if limit is not None and elapsed > limit:
            return QPResult(None, "qp_time_limit", elapsed, f"{elapsed:.3g} s > {limit:g} s")
        if not found or x is None:
            return QPResult(None, "qp_failed", elapsed, message or "backend found no solution")
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            return QPResult(None, "qp_non_finite", elapsed, "backend returned non-finite values")
        return QPResult(x, "solved", elapsed)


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
        return self._finish(solution.x, bool(solution.found), tic)


class ProxqpNativeBackend(QPBackend):
    """proxsuite's sparse ProxQP, set up once and then updated in place each solve.

    Keeps the factorisation's symbolic structure and the preconditioner between solves and
    warm-starts from the previous result's multipliers (primal: the zero step, see
    :class:`QpsolversBackend`). Box limits go to ``C x <= u`` rows as built by the transcription.
    """

    name = "proxqp-native"
    form = "sparse"

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._qp = None
        self._y = self._z = None

    def _setup(self, qp: QPData):
        from proxsuite import proxqp

        n_eq = 0 if qp.A is None else qp.A.shape[0]
        n_in = 0 if qp.G is None else qp.G.shape[0]
        solver = proxqp.sparse.QP(qp.n, n_eq, n_in)
        for key, value in backend_settings("proxqp", self.settings).items():
            setattr(solver.settings, key, value)
        solver.settings.initial_guess = proxqp.InitialGuess.WARM_START
        solver.settings.verbose = False
        C = qp.G if qp.G is not None else spa.csc_matrix((0, qp.n))
        lower = np.full(n_in, -1e20)
        solver.init(qp.P, qp.q, qp.A, qp.b, C, lower, qp.h if qp.h is not None else np.zeros(0))
        self._lower = lower
        self._qp = solver
        self._C = C

    def solve(self, qp: QPData) -> QPResult:
        from proxsuite import proxqp

        tic = time.perf_counter()
        try:
            if self._qp is None:
                self._setup(qp)
            else:
                self._qp.update(qp.P, qp.q, qp.A, qp.b, self._C, self._lower,
                                qp.h if qp.h is not None else np.zeros(0), False)
            solver = self._qp
            x0 = np.zeros(qp.n)
            solver.solve(x0, self._y, self._z)
            status = solver.results.info.status
            found = status == proxqp.QPSolverOutput.PROXQP_SOLVED
            if found:
                self._y = np.array(solver.results.y)
                self._z = np.array(solver.results.z)
            else:
                self._y = self._z = None
            return self._finish(np.array(solver.results.x), found, tic, str(status))
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._qp = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")


class PiqpNativeBackend(QPBackend):
    """piqp's sparse interior-point solver, set up once and updated in place each solve.

    ``update`` keeps the symbolic factorisation of the KKT system (same pattern); the cost is
    passed as its upper triangle, which is what piqp reads. Hard bounds go to its native box
    ``x_l <= x <= x_u`` (infinite entries for free variables).
    """

    name = "piqp-native"
    form = "sparse"
    upper_triangular_cost = True
    bounds_as_box = True

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._solver = None

    def solve(self, qp: QPData) -> QPResult:
        import piqp

        tic = time.perf_counter()
        try:
            if self._solver is None:
                solver = piqp.SparseSolver()
                for key, value in backend_settings("piqp", self.settings).items():
                    setattr(solver.settings, key, value)
                solver.settings.verbose = False
                solver.setup(qp.P, qp.q, qp.A, qp.b, qp.G, None, qp.h, qp.lb, qp.ub)
                self._solver = solver
            else:
                self._solver.update(P=qp.P, c=qp.q, A=qp.A, b=qp.b, G=qp.G, h_u=qp.h,
                                    x_l=qp.lb, x_u=qp.ub)
            status = self._solver.solve()
            found = status == piqp.PIQP_SOLVED
            return self._finish(np.array(self._solver.result.x), found, tic, str(status))
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._solver = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")
