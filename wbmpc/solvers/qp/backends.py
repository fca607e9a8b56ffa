"""QP backends: every solver qpsolvers supports, plus native proxsuite, piqp (its general
sparse and its multistage KKT solvers) and HPIPM (its own C API on the stage-wise LQ, and
CasADi's ``conic`` interface to it).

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

from .hpipm_c import HPIPM_STATUS
from .transcription import QPData

__all__ = ["QPSettings", "QPResult", "QPBackend", "QpsolversBackend", "ProxqpNativeBackend",
           "PiqpNativeBackend", "PiqpMultistageBackend", "HpipmBackend", "HpipmCasadiBackend",
           "SETTING_NAMES",
           "BACKEND_INFO", "backend_settings"]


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
    # HPIPM's own names (CasADi's ``hpipm`` options dict): stationarity, equality, inequality
    # and complementarity tolerances
    "hpipm-casadi": {"eps_abs": ("res_g_max", "res_b_max", "res_d_max", "res_m_max"),
                     "max_iter": ("iter_max",)},
    # HPIPM's C API (d_ocp_qp_ipm_arg_set_*)
    "hpipm": {"eps_abs": ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"), "max_iter": ("iter_max",)},
    "gurobi": {"eps_abs": ("OptimalityTol", "FeasibilityTol"), "max_iter": ("BarIterLimit",),
               "time_limit_s": ("TimeLimit",)},
}

# Values a backend cannot take: a floor on tolerances (an interior-point method stops making
# progress below ~1e-10 in double precision; 0 relative tolerance is refused by some).
_FLOORS = {"eps_abs": 1e-12, "eps_rel": 0.0}
# ECOS refuses a zero relative tolerance and reports "inaccurate" below ~1e-8 on these QPs
_BACKEND_FLOORS = {"ecos": {"eps_abs": 1e-7, "eps_rel": 1e-7},
                   # through CasADi (every variable bounded at +-1e8), HPIPM stalls at its
                   # iteration limit below ~1e-9 on these QPs (1e-8: 2e-9 on the steps)
                   "hpipm-casadi": {"eps_abs": 1e-8}, "hpipm": {"eps_abs": 1e-10}}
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
    """Outcome of one QP solve.

    Attributes:
        x: The primal solution (None on failure).
        status: ``solved`` or why not (``qp_failed``, ``qp_error``, ``qp_time_limit``,
            ``qp_non_finite``).
        solve_s: Wall time of the backend call [s].
        message: The backend's own words on a failure.
        iterations: The backend's iteration count (None where it does not say).
        y, z, z_box: Multipliers of ``A x = b``, ``G x <= h`` and ``lb <= x <= ub`` in
            qpsolvers' convention (``P x + q + A^T y + G^T z + z_box = 0``, ``z >= 0``,
            ``z_box`` negative at a lower bound); None where the backend gives none.
    """

    x: np.ndarray | None
    status: str
    solve_s: float
    message: str = ""
    iterations: int | None = None
    y: np.ndarray | None = None
    z: np.ndarray | None = None
    z_box: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.status == "solved"


def primal_residual(qp: QPData, x: np.ndarray) -> float:
    """``max(|A x - b|_inf, [G x - h]^+, [lb - x]^+, [x - ub]^+)`` of a solution x (qpsolvers'
    ``Solution.primal_residual``, in the problem's units)."""
    parts = [0.0]
    if qp.A is not None:
        parts.append(float(np.abs(qp.A @ x - qp.b).max(initial=0.0)))
    if qp.G is not None:
        parts.append(float((qp.G @ x - qp.h).max(initial=0.0)))
    if qp.lb is not None:
        parts.append(float((qp.lb - x).max(initial=0.0)))
        parts.append(float((x - qp.ub).max(initial=0.0)))
    return max(parts)


def duality_gap(qp: QPData, result: QPResult, upper_triangular_cost: bool = False) -> float:
    """``|x^T P x + q^T x + b^T y + h^T z + lb^T z_box^- + ub^T z_box^+|`` at the returned
    primal-dual pair (qpsolvers' ``Solution.duality_gap``; zero at the optimum), ``nan``
    where the backend returns no multipliers. ``upper_triangular_cost``: P holds only its
    upper triangle (``x^T P x = 2 x^T P_u x - sum diag(P_u) x^2``)."""
    x = result.x
    if x is None:
        return float("nan")
    if (qp.A is not None and result.y is None) or (qp.G is not None and result.z is None) \
            or (qp.lb is not None and result.z_box is None):
        return float("nan")
    Px = qp.P @ x
    xPx = float(x @ Px)
    if upper_triangular_cost:
        diagonal = qp.P.diagonal() if spa.issparse(qp.P) else np.diag(qp.P)
        xPx = 2.0 * xPx - float(diagonal @ (x * x))
    gap = xPx + float(qp.q @ x)
    if qp.A is not None:
        gap += float(qp.b @ result.y)
    if qp.G is not None:
        gap += float(qp.h @ result.z)
    if qp.lb is not None:
        z = result.z_box
        finite = np.isfinite(qp.lb)
        gap += float(qp.lb[finite] @ np.minimum(z, 0.0)[finite])
        finite = np.isfinite(qp.ub)
        gap += float(qp.ub[finite] @ np.maximum(z, 0.0)[finite])
    return abs(gap)


class QPBackend:
    """A QP solver behind one call: the public interface of QP backends, built-in or plugged in.

    A backend declares the transcription it wants and solves the QP it is given:

    - ``name``: its registry name;
    - ``form``: ``sparse`` (multiple shooting, variables ``[dx_0 du_0 dx_1 ... dx_N]``, the
      dynamics as equalities), ``condensed`` (dense, inputs only) or ``stagewise`` (the
      :class:`~wbmpc.control.LQProblem` itself, for OCP-structured solvers; results in the
      sparse form's variables); see :mod:`~wbmpc.solvers.qp.transcription`;
    - ``upper_triangular_cost``: the sparse form's P holds its upper triangle only;
    - ``bounds_as_box``: hard bounds as ``lb <= x <= ub`` (infinite entries for the free
      variables) instead of ``G x <= h`` rows;
    - :meth:`solve` takes the (validated) :class:`~wbmpc.solvers.qp.transcription.QPData`
      (form ``stagewise``: the validated LQ), refreshed in place each MPC update (same
      sparsity pattern every time), and returns a :class:`QPResult`. It never raises for a
      failed solve: the result's status says so.

    Constructed as ``cls(settings)`` with the run's :class:`QPSettings`. A third-party backend
    is registered through the entry-point group ``wbmpc.qp_backends`` (see docs/plugins.md).
    """

    name = "qp"
    form = "sparse"
    upper_triangular_cost = False
    #: Hard bounds as lb/ub with infinite entries (True) or as finite G rows (False).
    bounds_as_box = False
    description = ""

    def __init__(self, settings: QPSettings = QPSettings()):
        self.settings = settings

    def solve(self, qp: QPData) -> QPResult:  # pragma: no cover - interface
        raise NotImplementedError

    def _finish(self, x, found: bool, tic: float, message: str = "", **extra) -> QPResult:
        elapsed = time.perf_counter() - tic
        limit = self.settings.time_limit_s
        if limit is not None and elapsed > limit:
            return QPResult(None, "qp_time_limit", elapsed, f"{elapsed:.3g} s > {limit:g} s")
        if not found or x is None:
            return QPResult(None, "qp_failed", elapsed, message or "backend found no solution",
                            iterations=extra.get("iterations"))
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            return QPResult(None, "qp_non_finite", elapsed, "backend returned non-finite values")
        return QPResult(x, "solved", elapsed, **extra)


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
        return self._finish(solution.x, bool(solution.found), tic, y=solution.y, z=solution.z,
                            z_box=solution.z_box)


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
            return self._finish(np.array(solver.results.x), found, tic, str(status),
                                iterations=int(solver.results.info.iter),
                                y=self._y, z=None if self._z is None else np.maximum(self._z, 0.0))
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
    #: piqp's KKT solver by its ``piqp.KKTSolver`` name (None: piqp's default, sparse LDLT).
    kkt_solver: str | None = None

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
                if self.kkt_solver is not None:
                    solver.settings.kkt_solver = getattr(piqp.KKTSolver, self.kkt_solver)
                solver.setup(qp.P, qp.q, qp.A, qp.b, qp.G, None, qp.h, qp.lb, qp.ub)
                self._solver = solver
            else:
                self._solver.update(P=qp.P, c=qp.q, A=qp.A, b=qp.b, G=qp.G, h_u=qp.h,
                                    x_l=qp.lb, x_u=qp.ub)
            status = self._solver.solve()
            found = status == piqp.PIQP_SOLVED
            result = self._solver.result
            return self._finish(np.array(result.x), found, tic, str(status),
                                iterations=int(result.info.iter), y=np.array(result.y),
                                z=None if qp.G is None else np.array(result.z_u),
                                z_box=None if qp.lb is None else np.array(result.z_bu) - np.array(result.z_bl))
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._solver = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")


class PiqpMultistageBackend(PiqpNativeBackend):
    """:class:`PiqpNativeBackend` with piqp's ``sparse_multistage`` KKT solver: it finds the
    stage structure of the multiple-shooting QP (block-banded KKT) and factorises it stage by
    stage, as a Riccati recursion does, instead of with a general sparse LDLT."""

    name = "piqp-multistage"
    kkt_solver = "sparse_multistage"


class HpipmBackend(QPBackend):
    """HPIPM (the interior-point engine of acados) through its own C API, on the stage-wise LQ.

    No transcription: the backend takes the :class:`~wbmpc.control.LQProblem` (form
    ``stagewise``) and HPIPM reads its stage arrays where they are (pointer tables aimed at
    them once: :class:`~wbmpc.solvers.qp.hpipm_c.HpipmOcpQp`, set up on the first solve);
    the solution is written by HPIPM straight into the sparse-order result vector. The initial
    state is eliminated rather than bounded: stage 0 has no state (``nx_0 = 0``), with
    ``b_0 = A_0 dx_0 + c_0`` and ``r_0 = r_0 + S_0 dx_0``. Input bounds on stages 0..N-1 and
    joint bounds on the last joints of stages 1..N are HPIPM box bounds (an infinite one
    becomes +-:attr:`infinity`). Mode :attr:`mode`; after a solved QP the next one is
    hot-started from its multipliers (:attr:`hot_start`).

    Multipliers are returned in the sparse form's convention (see
    :class:`~wbmpc.solvers.qp.transcription.StagewiseTranscription`): ``y_{k+1} = -pi_k`` for the
    dynamics rows, ``y_0 = A_0^T y_1 - (Q_0 dx_0 + S_0^T du_0 + q_0)`` for the eliminated
    initial state, ``z_box = lam_ub - lam_lb``.
    """

    name = "hpipm"
    form = "stagewise"
    bounds_as_box = True
    #: HPIPM's mode: ``speed_abs``, ``speed``, ``balance`` or ``robust``.
    mode = "speed"
    #: Iteration limit when the settings give none (HPIPM's own default in mode speed is 15).
    default_iter_max = 30
    #: What an infinite hard bound becomes [input / tangent units].
    infinity = 1e8
    #: Start each solve from the last solved one's multipliers (HPIPM's hot start, see
    #: :meth:`~wbmpc.solvers.qp.hpipm_c.HpipmOcpQp.hot_start`); a hot start that fails is
    #: followed by a cold one (both counted in the iterations and the time). Option
    #: ``hot_start: false`` turns it off.
    hot_start = True
    description = "SQP + HPIPM (acados' QP solver) through its C API on the stage-wise LQ, hot-started"

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._hpipm = None
        self._solved = False
        # the settings read once: wbmpc's own options, then HPIPM's solver arguments
        # (d_ocp_qp_ipm_arg_set_<name>: the tolerances, and any other the config names)
        options = backend_settings("hpipm", settings)
        self.hot_start = bool(options.pop("hot_start", self.hot_start))
        self.mode = options.pop("mode", self.mode)
        self._iter_max = int(options.pop("iter_max", self.default_iter_max))
        self._arguments = options

    def configure(self, N: int, nx: int, nu: int) -> None:
        """Called by the SQP solver before the first solve: loads libhpipm and checks the
        options now, so that a missing or unusable library
        (:class:`~wbmpc.solvers.qp.hpipm_c.HpipmUnavailable`, naming the library) or an unknown
        option (ValueError, naming it) is an error before the first MPC update."""
        from .hpipm_c import HPIPM_MODES, hpipm_library

        lib = hpipm_library()
        if self.mode not in HPIPM_MODES:
            raise ValueError(f"hpipm: unknown mode {self.mode!r} in mpc.qp.options; valid modes: "
                             f"{', '.join(HPIPM_MODES)}")
        unknown = [name for name in self._arguments
                   if not hasattr(lib, f"d_ocp_qp_ipm_arg_set_{name}")]
        if unknown:
            raise ValueError(f"hpipm: no solver argument {', '.join(map(repr, unknown))} in "
                             "mpc.qp.options (HPIPM's d_ocp_qp_ipm_arg_set_<name>: iter_max, "
                             "tol_stat, tol_eq, tol_ineq, tol_comp, mu0, pred_corr, ric_alg, ...; "
                             "and mode, hot_start)")

    def _setup(self, lq) -> None:
        from .hpipm_c import HpipmOcpQp

        N, nx, nu = lq.B.shape[0], lq.B.shape[1], lq.B.shape[2]
        ns = nx + nu
        self._N, self._nx, self._nu = N, nx, nu
        self._inputs = lq.du_lower is not None
        self._joints = nb = 0 if lq.dq_lower is None else lq.dq_lower.shape[1]
        self._z = np.zeros(N * ns + nx)
        base, item = self._z.ctypes.data, self._z.itemsize
        x_out = [base] + [base + k * ns * item for k in range(1, N + 1)]
        u_out = [base + (k * ns + nx) * item for k in range(N)] + [base]
        idxbu = [np.arange(nu) if self._inputs else np.zeros(0, int)] * N + [np.zeros(0, int)]
        idxbx = [np.zeros(0, int)] + [np.arange(nx - nb, nx)] * N
        self._hpipm = HpipmOcpQp([0] + [nx] * N, [nu] * N + [0], idxbx, idxbu, mode=self.mode,
                                 iter_max=self._iter_max, x_out=x_out, u_out=u_out)
        for name, value in self._arguments.items():  # tolerances, then any other HPIPM argument
            self._hpipm.set_arg(name, value)
        # where the bound multipliers go in the sparse form's z_box: stage k's input bounds
        # come first in HPIPM's lam (k < N), then its joint bounds (k >= 1)
        lam_width = self._hpipm.lam_lb.shape[1]
        take, put = [], []
        for k in range(N + 1):
            offset = 0
            if self._inputs and k < N:
                take += list(k * lam_width + np.arange(nu))
                put += list(k * ns + nx + np.arange(nu))
                offset = nu
            if nb and k >= 1:
                take += list(k * lam_width + offset + np.arange(nb))
                put += list(k * ns + nx - nb + np.arange(nb))
        self._lam_take, self._lam_put = np.array(take, dtype=np.int64), np.array(put, dtype=np.int64)

    def _aim(self, arrays) -> None:
        """Let HPIPM read the LQ's stage arrays where they are (the OCP refreshes them in place
        each update: no copy per solve); stage 0's b and r are this backend's own."""
        lq_arrays = arrays if all(a.dtype == np.float64 and a.flags.c_contiguous for a in arrays) else None
        arrays = tuple(a if a.dtype == np.float64 and a.flags.c_contiguous
                       else np.ascontiguousarray(a, dtype=np.float64) for a in arrays)
        A, B, c, Q, q, S, R, r = arrays
        h = self._hpipm
        for name, array in (("A", A), ("B", B), ("Q", Q), ("q", q), ("S", S), ("R", R)):
            h.aim(name, array)
        h.aim("b", c[1:], first_stage=1)
        h.aim("r", r[1:], first_stage=1)
        self._aimed = arrays  # held: the pointers stay valid while aimed
        self._aimed_ids = [id(a) for a in (lq_arrays if lq_arrays is not None else arrays)]

    def solve(self, lq) -> QPResult:
        tic = time.perf_counter()
        try:
            if self._hpipm is None:
                self._setup(lq)
                self._aimed_ids = None
            h, N, nx = self._hpipm, self._N, self._nx
            arrays = (lq.A, lq.B, lq.c, lq.Q, lq.q, lq.S, lq.R, lq.r)
            if list(map(id, arrays)) != self._aimed_ids:
                self._aim(arrays)
            # stage 0 without its state: b_0 = A_0 dx_0 + c_0, r_0 = r_0 + S_0 dx_0
            np.matmul(lq.A[0], lq.dx0, out=h.b[0])
            h.b[0] += lq.c[0]
            np.matmul(lq.S[0], lq.dx0, out=h.r[0])
            h.r[0] += lq.r[0]
            big = self.infinity
            if self._inputs:
                np.maximum(lq.du_lower, -big, out=h.lbu[:N])
                np.minimum(lq.du_upper, big, out=h.ubu[:N])
            nb = self._joints
            if nb:
                np.maximum(lq.dq_lower[1:], -big, out=h.lbx[1:, :nb])
                np.minimum(lq.dq_upper[1:], big, out=h.ubx[1:, :nb])
            hot = self.hot_start and self._solved and h.hot_start()
            status = h.solve()
            iterations = h.iterations
            if hot and status != 0:  # the hot start failed: once more from scratch
                status = h.solve()
                iterations += h.iterations
            self._solved = status == 0
            z = self._z
            z[:nx] = lq.dx0
            x = z.copy()
            y = np.empty((N + 1) * nx)
            np.negative(h.pi.ravel(), out=y[nx:])
            du0 = x[nx:nx + self._nu]
            y[:nx] = y[nx:2 * nx] @ lq.A[0] - lq.Q[0] @ lq.dx0 - du0 @ lq.S[0] - lq.q[0]
            z_box = None
            if self._inputs or nb:
                z_box = np.zeros(x.shape[0])
                lam = h.lam_ub.ravel()[self._lam_take]
                lam -= h.lam_lb.ravel()[self._lam_take]
                z_box[self._lam_put] = lam
            message = "" if status == 0 else f"HPIPM status {HPIPM_STATUS.get(status, status)}"
            return self._finish(x, status == 0, tic, message, iterations=iterations, y=y, z_box=z_box)
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._hpipm, self._solved = None, False  # set up again, started cold
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")


class HpipmCasadiBackend(QPBackend):
    """HPIPM (the interior-point engine of acados), through CasADi's ``conic`` interface.

    HPIPM wants the OCP structure: variables ``[x_0 u_0 x_1 u_1 ... x_N]`` (the sparse form's
    order), the constraints as gap rows ``A_k x_k + B_k u_k - x_{k+1}`` (the sparse form's
    dynamics rows negated, right-hand side ``-c_k``) and simple bounds; the initial state
    ``dx_0 = x0 (-) X_0`` is the bound ``lbx = ubx`` on x_0 and the hard limits are bounds on
    u_k and on the joints of x_k. Dimensions N, nx (N+1), nu (N, 0 at the end), ng (0) are
    given, not detected. Mode ``speed``. The CasADi function is built on the first solve
    (CasADi compiles nothing: a setup of some 40 ms); afterwards only values change.
    Warm start: the zero step (the shifted plan).
    """

    name = "hpipm-casadi"
    form = "sparse"
    bounds_as_box = True
    #: HPIPM's mode: ``speed_abs``, ``speed``, ``balance`` or ``robust``.
    mode = "speed"
    #: What an infinite bound becomes: CasADi's interface gives HPIPM a bound on every
    #: variable, the infinite ones replaced by this [tangent / input units].
    infinity = 1e8
    description = "SQP + HPIPM (acados' QP solver) via CasADi's conic interface, OCP structure given"

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._solver = None

    def configure(self, N: int, nx: int, nu: int) -> None:
        """The OCP dimensions (set by the SQP solver before the first solve)."""
        self._dims = (N, nx, nu)

    def _setup(self, qp: QPData):
        import casadi

        N, nx, nu = self._dims
        A = qp.A.tocsc()
        # the data map from the sparse form's A (CSC data order) to the gap rows' CSC data
        marker = spa.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr), shape=A.shape)
        gaps = marker[nx:, :].tocsc()
        gaps.sort_indices()
        self._gap_order = gaps.data.astype(np.int64) - 1
        P = qp.P.tocsc()
        P.sort_indices()
        self._P_pattern = (P.indptr.copy(), P.indices.copy())

        def sparsity(M):
            return casadi.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())

        self._P_sparsity, self._gap_sparsity = sparsity(P), sparsity(gaps)
        options = {"N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [0] * (N + 1),
                   "error_on_fail": False, "inf": self.infinity,
                   "hpipm": {"mode": self.mode, "warm_start": 0,
                             **backend_settings("hpipm-casadi", self.settings)}}
        self._solver = casadi.conic("wbmpc_hpipm", "hpipm",
                                    {"h": self._P_sparsity, "a": self._gap_sparsity}, options)
        # evaluated on our own arrays (casadi's FunctionBuffer): no conversion per call, which
        # costs some 0.25 us per nonzero through DM
        m = gaps.shape[0]
        self._inputs = {"h": np.zeros(P.nnz), "g": np.zeros(qp.n), "a": np.zeros(gaps.nnz),
                        "lba": np.zeros(m), "uba": np.zeros(m), "lbx": np.zeros(qp.n),
                        "ubx": np.zeros(qp.n), "x0": np.zeros(qp.n), "lam_x0": np.zeros(qp.n),
                        "lam_a0": np.zeros(m)}
        self._outputs = {"x": np.zeros(qp.n), "cost": np.zeros(1), "lam_a": np.zeros(m),
                         "lam_x": np.zeros(qp.n)}
        self._buffer, self._evaluate = self._solver.buffer()
        for name, array in self._inputs.items():
            self._buffer.set_arg(casadi.conic_in().index(name), memoryview(array))
        self._result_slots = [(casadi.conic_out().index(name), memoryview(array))
                              for name, array in self._outputs.items()]

    def solve(self, qp: QPData) -> QPResult:
        tic = time.perf_counter()
        try:
            if self._solver is None:
                self._setup(qp)
            nx = self._dims[1]
            inputs, outputs = self._inputs, self._outputs
            inputs["h"][:] = qp.P.data
            inputs["g"][:] = qp.q
            np.negative(qp.A.data[self._gap_order], out=inputs["a"])
            np.negative(qp.b[nx:], out=inputs["lba"])
            inputs["uba"][:] = inputs["lba"]
            lbx, ubx = inputs["lbx"], inputs["ubx"]
            if qp.lb is not None:
                lbx[:], ubx[:] = qp.lb, qp.ub
            else:
                lbx[:], ubx[:] = -np.inf, np.inf
            lbx[:nx] = ubx[:nx] = qp.b[:nx]
            # outputs bound anew before each evaluation: after the first one the conic writes
            # to the buffer's own vectors otherwise (seen with CasADi 3.8)
            for slot, view in self._result_slots:
                self._buffer.set_res(slot, view)
            self._evaluate()
            stats = self._buffer.stats()
            found = self._buffer.ret() == 0 and bool(stats.get("success", False))
            lam_x = outputs["lam_x"]
            # CasADi: grad f + lam_x + A_gap^T lam_a = 0; our rows are -A_gap, x_0's bound is
            # the equality dx_0 = b[:nx]
            y = np.concatenate([lam_x[:nx], -outputs["lam_a"]])
            z_box = lam_x.copy()
            z_box[:nx] = 0.0
            return self._finish(outputs["x"].copy(), found, tic, str(stats.get("return_status", "")),
                                iterations=int(stats.get("iter_count", 0)), y=y,
                                z_box=z_box if qp.lb is not None else None)
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._solver = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")
