"""The linear-quadratic subproblem of the SQP in the tangent spaces of the nodes.

    min  sum_k 1/2 dx_k^T Q_k dx_k + q_k^T dx_k + 1/2 du_k^T R_k du_k + r_k^T du_k + du_k^T S_k dx_k
         + 1/2 dx_N^T Q_N dx_N + q_N^T dx_N
    s.t. dx_0 = x0 (-) X_0,    dx_{k+1} = A_k dx_k + B_k du_k + c_k,
         du_lower_k <= du_k <= du_upper_k,   dq_lower_k <= dx_k[-n:] <= dq_upper_k   (hard limits)
         C_k dx_k + Cu_k du_k + s_k >= c_low_k,  s_k >= 0   (k = 0..N, Cu_N = 0: hard state
             constraints, with slacks charged l1^T s_k + 1/2 s_k^T diag(l2) s_k)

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

    State constraints (:mod:`wbmpc.control.constraints`), when present: ``C`` (N+1, M, nx),
    ``Cu`` (N+1, M, nu) (stage N's zero), ``c_low`` (N+1, M) (an unused row: ``0 >= -1e3``),
    the slack penalties ``slack_l1``, ``slack_l2``
    (M,) and ``constraint_labels`` ((N+1) lists of M names of what each row keeps apart, ''
    for an unused row).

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
    C: np.ndarray | None = None
    Cu: np.ndarray | None = None
    c_low: np.ndarray | None = None
    slack_l1: np.ndarray | None = None
    slack_l2: np.ndarray | None = None
    constraint_labels: list | None = None

    _ARRAYS = ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0",
               "du_lower", "du_upper", "dq_lower", "dq_upper", "C", "Cu", "c_low", "slack_l1", "slack_l2")

    @property
    def horizon(self) -> int:
        return self.A.shape[0]

    @property
    def has_inequalities(self) -> bool:
        return self.du_lower is not None or self.dq_lower is not None or self.C is not None

    @property
    def n_constraint_rows(self) -> int:
        """M, the state-constraint rows per node (0: none)."""
        return 0 if self.C is None else self.C.shape[1]

    def copy(self) -> "LQProblem":
        arrays = {f: None if getattr(self, f) is None else np.array(getattr(self, f))
                  for f in self._ARRAYS}
        labels = None if self.constraint_labels is None else [list(r) for r in self.constraint_labels]
        return LQProblem(**arrays, cost=self.cost, defect_norm=self.defect_norm,
                         base_dims=self.base_dims, constraint_labels=labels)
