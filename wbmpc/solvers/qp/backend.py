"""The interface of a QP backend, and what every backend returns.

A backend takes a validated :class:`~wbmpc.solvers.qp.transcription.QPData` (or, form
``stagewise``, the :class:`~wbmpc.control.LQProblem` itself) and returns a :class:`QPResult`. It
never raises for a failed solve: a backend that fails, raises or returns non-finite values gives
a result whose ``status`` says so (the MPC then keeps its previous plan). This boundary is the
one place below the batch runner that catches broadly, because the native libraries behind
the backends raise whatever they like.

One adapter per file beside this one (:mod:`~wbmpc.solvers.qp.qpsolvers_backend`,
:mod:`~wbmpc.solvers.qp.proxqp_native`, :mod:`~wbmpc.solvers.qp.piqp_native`,
:mod:`~wbmpc.solvers.qp.hpipm`, :mod:`~wbmpc.solvers.qp.hpipm_casadi`); the registry
(:mod:`wbmpc.solvers.registry`) names them, and a third-party backend joins through the
entry-point group ``wbmpc.qp_backends`` (docs/plugins.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as spa

from .transcription import QPData

__all__ = ["QPSettings", "QPResult", "QPBackend", "primal_residual", "duality_gap"]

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
    - ``state_constraints``: it takes hard state constraints (collision clearances): in the
      sparse and condensed forms they are more G rows and slack variables (after the steps);
      a stage-wise backend must return the slacks after the steps itself;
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
    #: Whether the backend takes hard state constraints (their rows and slacks).
    state_constraints = True
    description = ""

    def __init__(self, settings: QPSettings = QPSettings()):
        self.settings = settings

    def solve(self, qp: QPData) -> QPResult:  # pragma: no cover - interface
        """Solve ``qp`` (see the class docstring); never raises for a failed solve."""
        raise NotImplementedError

    def finish(self, x, found: bool, tic: float, message: str = "", **extra) -> QPResult:
        """The :class:`QPResult` of a solve that started at ``time.perf_counter() == tic``:
        ``solved`` with ``x`` when ``found`` and x is finite, else why not (``qp_failed`` with
        ``message``, ``qp_non_finite``); ``qp_time_limit`` when the call outlasted
        ``settings.time_limit_s``. ``extra``: the result's optional fields (``iterations``,
        ``y``, ``z``, ``z_box``)."""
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
