"""Exact solution of the equality-constrained LQ subproblem by a Riccati recursion.

Backward pass (value function ``V_k(dx) = 1/2 dx^T P_k dx + p_k^T dx``), ``P_N = Q_N``,
``p_N = q_N``, and for k = N-1 .. 0 with ``s = p_{k+1} + P_{k+1} c_k``:

    Qxx = Q_k + A^T P A,   Quu = R_k + B^T P B,   Qux = S_k + B^T P A,
    qx  = q_k + A^T s,     qu  = r_k + B^T s,
    K_k = -Quu^-1 Qux,     k_k = -Quu^-1 qu,
    P_k = Qxx + Qux^T K_k, p_k = qx + Qux^T k_k.

Forward pass: ``dx_0`` given, ``du_k = k_k + K_k dx_k``, ``dx_{k+1} = A dx_k + B du_k + c_k``.
The gains K_k are the feedback of the MPC's affine policy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv

from ..errors import NoSolutionError
from ..control.lq_problem import LQProblem

__all__ = ["LQSolution", "RiccatiSolver"]


@dataclass
class LQSolution:
    """Solution of an LQ subproblem: steps dX (N+1, nx), dU (N, nu), gains K, feedforward k."""

    dX: np.ndarray
    dU: np.ndarray
    K: np.ndarray
    k: np.ndarray


class RiccatiSolver:
    """Riccati recursion with preallocated workspace for a fixed (N, nx, nu).

    Attributes:
        regularization: Added to the diagonal of Quu if its Cholesky factorisation fails
            (Levenberg-Marquardt style), tried up to ``max_regularization``.
    """

    def __init__(self, N: int, nx: int, nu: int, regularization: float = 1e-9,
                 max_regularization: float = 1e3):
        self.N, self.nx, self.nu = N, nx, nu
        self.regularization = regularization
        self.max_regularization = max_regularization
        self.P = np.zeros((N + 1, nx, nx))
        self.p = np.zeros((N + 1, nx))
        self.K = np.zeros((N, nu, nx))
        self.kff = np.zeros((N, nu))
        self.dX = np.zeros((N + 1, nx))
        self.dU = np.zeros((N, nu))
        self._rhs = np.zeros((nu, nx + 1))

    def backward(self, lq: LQProblem) -> None:
        """Value function and gains; raises :class:`NoSolutionError` if Quu stays indefinite."""
        P, p, K, kff = self.P, self.p, self.K, self.kff
        P[-1] = lq.Q[-1]
        p[-1] = lq.q[-1]
        eye = np.eye(self.nu)
        for k in range(self.N - 1, -1, -1):
            A, B = lq.A[k], lq.B[k]
            PA = P[k + 1] @ A
            PB = P[k + 1] @ B
            s = p[k + 1] + P[k + 1] @ lq.c[k]
            Quu = lq.R[k] + B.T @ PB
            Qux = lq.S[k] + PB.T @ A
            Qxx = lq.Q[k] + A.T @ PA
            rhs = self._rhs
            rhs[:, :-1] = Qux
            rhs[:, -1] = lq.r[k] + B.T @ s
            sol = self._solve_spd(Quu, rhs, eye)
            K[k] = -sol[:, :-1]
            kff[k] = -sol[:, -1]
            Pk = Qxx + Qux.T @ K[k]
            P[k] = 0.5 * (Pk + Pk.T)
            p[k] = lq.q[k] + A.T @ s + Qux.T @ kff[k]

    def _solve_spd(self, M: np.ndarray, rhs: np.ndarray, eye: np.ndarray) -> np.ndarray:
        """``M^-1 rhs`` by one LAPACK Cholesky solve (dposv), regularising M if not SPD."""
        _, sol, info = dposv(M, rhs)
        mu = self.regularization
        while info != 0:
            if info < 0 or mu > self.max_regularization:
                raise NoSolutionError("Riccati: Quu is not positive definite", "indefinite")
            _, sol, info = dposv(M + mu * eye, rhs)
            mu *= 10.0
        return sol

    def forward(self, lq: LQProblem) -> None:
        dX, dU = self.dX, self.dU
        dX[0] = lq.dx0
        for k in range(self.N):
            dU[k] = self.kff[k] + self.K[k] @ dX[k]
            dX[k + 1] = lq.A[k] @ dX[k] + lq.B[k] @ dU[k] + lq.c[k]

    def solve(self, lq: LQProblem) -> LQSolution:
        """Backward and forward pass; returns views of the workspace (copy to keep)."""
        self.backward(lq)
        self.forward(lq)
        return LQSolution(self.dX, self.dU, self.K, self.kff)
