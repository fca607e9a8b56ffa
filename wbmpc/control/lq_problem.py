"""The linear-quadratic subproblem of the SQP in the tangent spaces of the nodes.

    min  sum_k 1/2 dx_k^T Q_k dx_k + q_k^T dx_k + 1/2 du_k^T R_k du_k + r_k^T du_k + du_k^T S_k dx_k
         + 1/2 dx_N^T Q_N dx_N + q_N^T dx_N
    s.t. dx_0 = x0 (-) X_0,    dx_{k+1} = A_k dx_k + B_k du_k + c_k,
         du_lower_k <= du_k <= du_upper_k,   dq_lower_k <= dx_k[-n:] <= dq_upper_k   (hard limits)

:meth:`~wbmpc.control.ocp.OptimalControlProblem.linearize` builds it; :mod:`wbmpc.solvers` solves it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LQProblem"]


@dataclass
class LQProblem:
    """Linear-quadratic subproblem (arrays owned by the OCP; copy to keep).

    Shapes: A (N, nx, nx), B (N, nx, nu), c (N, nx), Q (N+1, nx, nx), q (N+1, nx),
    R (N, nu, nu), r (N, nu), S (N, nu, nx), dx0 (nx,). ``cost`` is the nonlinear cost at the
    linearisation point and ``defect_norm`` the max-norm of the defects c.

    ``base_dims = (mb, nb)``, when set, declares the structure of the whole-body model: the
    first ``mb`` tangent and ``nb`` input components belong to the base, and
    ``A_k = [[A_b, 0], [0, I]]``, ``B_k = [[B_b, 0], [0, diag]]`` (the arm integrates its joint
    rates independently of the base); solvers may exploit it.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    Q: np.ndarray
    q: np.ndarray
    R: np.ndarray
    r: np.ndarray
    S: np.ndarray
    dx0: np.ndarray
    cost: float = 0.0
    defect_norm: float = 0.0
    du_lower: np.ndarray | None = None
    du_upper: np.ndarray | None = None
    dq_lower: np.ndarray | None = None
    dq_upper: np.ndarray | None = None
    base_dims: tuple[int, int] | None = None

    _ARRAYS = ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0",
               "du_lower", "du_upper", "dq_lower", "dq_upper")

    @property
    def horizon(self) -> int:
        return self.A.shape[0]

    @property
    def has_inequalities(self) -> bool:
        return self.du_lower is not None or self.dq_lower is not None

    def copy(self) -> "LQProblem":
        arrays = {f: None if getattr(self, f) is None else np.array(getattr(self, f))
                  for f in self._ARRAYS}
        return LQProblem(**arrays, cost=self.cost, defect_norm=self.defect_norm,
                         base_dims=self.base_dims)
