"""Exact solution of the equality-constrained LQ subproblem by a Riccati recursion.

Backward pass (value function ``V_k(dx) = 1/2 dx^T P_k dx + p_k^T dx``), ``P_N = Q_N``,
``p_N = q_N``, and for k = N-1 .. 0 with ``s = p_{k+1} + P_{k+1} c_k``:

    Qxx = Q_k + A^T P A,   Quu = R_k + B^T P B,   Qux = S_k + B^T P A,
    qx  = q_k + A^T s,     qu  = r_k + B^T s,
    K_k = -Quu^-1 Qux,     k_k = -Quu^-1 qu,
    P_k = Qxx + Qux^T K_k, p_k = qx + Qux^T k_k.

Forward pass: ``dx_0`` given, ``du_k = k_k + K_k dx_k``, ``dx_{k+1} = A dx_k + B du_k + c_k``.
The gains K_k are the feedback of the MPC's affine policy.

Two implementations fill the same workspace: the reference (numpy, one LAPACK ``dposv`` per
stage) and a compiled one (numba: the same recursion in loops, Cholesky by hand), which agree
to rounding; :mod:`wbmpc.jit` chooses. ``Quu`` that is not positive definite is regularised the same way
in both (``+ mu I``, mu from ``regularization`` growing tenfold up to ``max_regularization``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv

from ..control.lq_problem import LQProblem
from ..errors import NoSolutionError
from ..jit import choose, helper, implementation, kernel

__all__ = ["LQSolution", "RiccatiSolver"]


@dataclass
class LQSolution:
    """Solution of an LQ subproblem: steps dX (N+1, nx), dU (N, nu), gains K, feedforward k."""

    dX: np.ndarray
    dU: np.ndarray
    K: np.ndarray
    k: np.ndarray




@helper
def _copy2(dst, src):
    """``dst[:, :] = src`` by loops (a whole-array assignment makes numba compile its
    shape-mismatch error message, seconds of compile time per kernel)."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@helper
def _cholesky_solve(M, mu, L, rhs, out):
    """``out = (M + mu I)^-1 rhs`` by a Cholesky factorisation ``L L^T``; False if ``M + mu I``
    is not positive definite. Substitutions run on whole rows of the right-hand side."""
    n, m = M.shape[0], rhs.shape[1]
    inv_diag = np.empty(n)
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j] + (mu if i == j else 0.0)
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:
                    return False
                L[i, i] = math.sqrt(acc)
                inv_diag[i] = 1.0 / L[i, i]
            else:
                L[i, j] = acc * inv_diag[j]
    for i in range(n):  # L y = b
        for c in range(m):
            out[i, c] = rhs[i, c]
        for k in range(i):
            a = L[i, k]
            for c in range(m):
                out[i, c] -= a * out[k, c]
        d = inv_diag[i]
        for c in range(m):
            out[i, c] *= d
    for i in range(n - 1, -1, -1):  # L^T x = y
        for k in range(i + 1, n):
            a = L[k, i]
            for c in range(m):
                out[i, c] -= a * out[k, c]
        d = inv_diag[i]
        for c in range(m):
            out[i, c] *= d
    return True


@helper
def stage_hessians(Pn, Ak, Bk, Rk, Sk, Qk, PA, PB, Quu, Qux, Qxx):
    """One stage's ``PA = P' A``, ``PB = P' B``, ``Quu = R + B^T P' B``,
    ``Qux = S + (P' B)^T A``, ``Qxx = Q + A^T P' A`` into the work arrays, for a value Hessian
    ``Pn`` of the next stage (the Riccati pass and the active-set gains)."""
    nx, nu = Ak.shape[0], Bk.shape[1]
    for i in range(nx):
        for j in range(nx):
            PA[i, j] = 0.0
        for j in range(nu):
            PB[i, j] = 0.0
        for l in range(nx):
            a = Pn[i, l]
            for j in range(nx):
                PA[i, j] += a * Ak[l, j]
            for j in range(nu):
                PB[i, j] += a * Bk[l, j]
    _copy2(Quu, Rk)
    _copy2(Qux, Sk)
    _copy2(Qxx, Qk)
    for l in range(nx):
        for i in range(nu):
            b = Bk[l, i]
            for j in range(nu):
                Quu[i, j] += b * PB[l, j]
            b = PB[l, i]
            for j in range(nx):
                Qux[i, j] += b * Ak[l, j]
        for i in range(nx):
            a = Ak[l, i]
            for j in range(nx):
                Qxx[i, j] += a * PA[l, j]


@kernel
def riccati_backward_kernel(A, B, c, Q, q, R, r, S, P, p, K, kff, regularization,
                            max_regularization):
    """The backward pass in place (dense A_k, B_k); returns False if some Quu stays indefinite.

    Products are written row-wise (``out[i, :] += a * M[l, :]``) so that the inner loops run
    over contiguous memory.
    """
    N, nx, nu = B.shape[0], B.shape[1], B.shape[2]
    PA = np.empty((nx, nx))
    PB = np.empty((nx, nu))
    s = np.empty(nx)
    Quu = np.empty((nu, nu))
    Qux = np.empty((nu, nx))
    Qxx = np.empty((nx, nx))
    rhs = np.empty((nu, nx + 1))
    sol = np.empty((nu, nx + 1))
    L = np.empty((nu, nu))
    _copy2(P[N], Q[N])
    for i in range(nx):
        p[N, i] = q[N, i]
    for k in range(N - 1, -1, -1):
        Pn, Ak, Bk = P[k + 1], A[k], B[k]
        for i in range(nx):
            acc_s = p[k + 1, i]
            for l in range(nx):
                acc_s += Pn[i, l] * c[k, l]
            s[i] = acc_s
        stage_hessians(Pn, Ak, Bk, R[k], S[k], Q[k], PA, PB, Quu, Qux, Qxx)
        for i in range(nu):
            rhs[i, nx] = r[k, i]
        for i in range(nx):
            p[k, i] = q[k, i]
        for l in range(nx):
            for i in range(nu):
                rhs[i, nx] += Bk[l, i] * s[l]
            for i in range(nx):
                p[k, i] += Ak[l, i] * s[l]
        if not _gains(Quu, Qux, rhs, sol, L, K[k], kff[k], regularization, max_regularization):
            return False
        _value_function(Qxx, Qux, K[k], kff[k], P[k], p[k])
    return True


@kernel
def riccati_backward_block_kernel(A, B, c, Q, q, R, r, S, P, p, K, kff, regularization,
                                  max_regularization, mb, nb):
    """The backward pass for the whole-body model's block structure (see
    :attr:`~wbmpc.control.LQProblem.base_dims`): with ``mb`` base tangent and ``nb`` base
    input dimensions, ``A_k = [[A_b, 0], [0, I]]`` and ``B_k = [[B_b, 0], [0, diag(d)]]``.
    The same recursion as :func:`riccati_backward_kernel`, its products restricted to the
    blocks that are not structurally zero or identity."""
    N, nx, nu = B.shape[0], B.shape[1], B.shape[2]
    PA = np.empty((nx, nx))
    PB = np.empty((nx, nu))
    s = np.empty(nx)
    Quu = np.empty((nu, nu))
    Qux = np.empty((nu, nx))
    Qxx = np.empty((nx, nx))
    rhs = np.empty((nu, nx + 1))
    sol = np.empty((nu, nx + 1))
    L = np.empty((nu, nu))
    _copy2(P[N], Q[N])
    for i in range(nx):
        p[N, i] = q[N, i]
    for k in range(N - 1, -1, -1):
        Pn, Ak, Bk = P[k + 1], A[k], B[k]
        # PA = [P[:, :mb] A_b | P[:, mb:]],  PB = [P[:, :mb] B_b | P[:, mb:] diag(d)]
        for i in range(nx):
            acc_s = p[k + 1, i]
            for l in range(nx):
                acc_s += Pn[i, l] * c[k, l]
            s[i] = acc_s
            for j in range(mb):
                PA[i, j] = 0.0
            for j in range(nb):
                PB[i, j] = 0.0
            for l in range(mb):
                a = Pn[i, l]
                for j in range(mb):
                    PA[i, j] += a * Ak[l, j]
                for j in range(nb):
                    PB[i, j] += a * Bk[l, j]
            for ja in range(nx - mb):
                PA[i, mb + ja] = Pn[i, mb + ja]
                PB[i, nb + ja] = Pn[i, mb + ja] * Bk[mb + ja, nb + ja]
        _copy2(Quu, R[k])
        _copy2(Qux, S[k])
        for i in range(nu):
            rhs[i, nx] = r[k, i]
        # Quu += B^T PB; r + B^T s; Qux += PB^T A
        for l in range(mb):
            for i in range(nb):
                b = Bk[l, i]
                for j in range(nu):
                    Quu[i, j] += b * PB[l, j]
                rhs[i, nx] += b * s[l]
        for ia in range(nx - mb):
            l, i = mb + ia, nb + ia
            d = Bk[l, i]
            for j in range(nu):
                Quu[i, j] += d * PB[l, j]
            rhs[i, nx] += d * s[l]
        for i in range(nu):
            for l in range(mb):
                b = PB[l, i]
                for j in range(mb):
                    Qux[i, j] += b * Ak[l, j]
            for ja in range(nx - mb):
                Qux[i, mb + ja] += PB[mb + ja, i]
        # Qxx = Q + A^T PA, p = q + A^T s
        _copy2(Qxx, Q[k])
        for i in range(nx):
            p[k, i] = q[k, i]
        for l in range(mb):
            for i in range(mb):
                a = Ak[l, i]
                for j in range(nx):
                    Qxx[i, j] += a * PA[l, j]
                p[k, i] += a * s[l]
        for ia in range(nx - mb):
            i = mb + ia
            for j in range(nx):
                Qxx[i, j] += PA[i, j]
            p[k, i] += s[i]
        if not _gains(Quu, Qux, rhs, sol, L, K[k], kff[k], regularization, max_regularization):
            return False
        _value_function(Qxx, Qux, K[k], kff[k], P[k], p[k])
    return True


@helper
def _gains(Quu, Qux, rhs, sol, L, Kk, kffk, regularization, max_regularization):
    """``K = -Quu^-1 Qux``, ``k = -Quu^-1 (r + B^T s)`` (rhs's last column), Quu regularised
    (+ mu I, mu growing tenfold) while not positive definite; False if it stays so."""
    nu, nx = Qux.shape[0], Qux.shape[1]
    for i in range(nu):
        for j in range(nx):
            rhs[i, j] = Qux[i, j]
    if not _cholesky_solve(Quu, 0.0, L, rhs, sol):
        mu = regularization
        while not _cholesky_solve(Quu, mu, L, rhs, sol):
            mu *= 10.0
            if mu > max_regularization:
                return False
    for i in range(nu):
        for j in range(nx):
            Kk[i, j] = -sol[i, j]
        kffk[i] = -sol[i, nx]
    return True


@helper
def _value_function(Qxx, Qux, Kk, kffk, Pk, pk):
    """``P_k = sym(Qxx + Qux^T K)`` and ``p_k += Qux^T k`` in place (``pk`` holds
    ``q_k + A^T s`` on entry). Full-range inner loops: numba checks an index for wraparound
    unless it can prove it non-negative, which makes ``range(i, n)`` loops ~3x slower."""
    nu, nx = Qux.shape[0], Qux.shape[1]
    for l in range(nu):
        kf = kffk[l]
        for i in range(nx):
            a = Qux[l, i]
            for j in range(nx):
                Qxx[i, j] += a * Kk[l, j]
            pk[i] += a * kf
    for i in range(nx):
        for j in range(nx):
            Pk[i, j] = 0.5 * (Qxx[i, j] + Qxx[j, i])


@kernel
def riccati_forward_kernel(A, B, c, dx0, K, kff, dX, dU):
    N, nx, nu = B.shape[0], B.shape[1], B.shape[2]
    for i in range(nx):
        dX[0, i] = dx0[i]
    for k in range(N):
        for i in range(nu):
            acc = kff[k, i]
            for j in range(nx):
                acc += K[k, i, j] * dX[k, j]
            dU[k, i] = acc
        for i in range(nx):
            acc = c[k, i]
            for j in range(nx):
                acc += A[k, i, j] * dX[k, j]
            for j in range(nu):
                acc += B[k, i, j] * dU[k, j]
            dX[k + 1, i] = acc


@kernel
def riccati_solve_block_kernel(A, B, c, Q, q, R, r, S, dx0, P, p, K, kff, dX, dU,
                               regularization, max_regularization, mb, nb):
    """:func:`riccati_backward_block_kernel` and :func:`riccati_forward_kernel` in one call;
    False, and no forward pass, if some Quu stays indefinite."""
    ok = riccati_backward_block_kernel(A, B, c, Q, q, R, r, S, P, p, K, kff, regularization,
                                       max_regularization, mb, nb)
    if ok:
        riccati_forward_kernel(A, B, c, dx0, K, kff, dX, dU)
    return ok


class RiccatiSolver:
    """Riccati recursion with preallocated workspace for a fixed (N, nx, nu).

    Attributes:
        regularization: Added to the diagonal of Quu if its Cholesky factorisation fails
            (Levenberg-Marquardt style), tried up to ``max_regularization``.
        implementation: ``"compiled"`` (numba kernels) or ``"reference"`` (numpy and LAPACK),
            chosen at construction (:func:`wbmpc.jit.implementation`).
        P, p, K, kff, dX, dU: The workspace: value function, gains, steps.
    """

    def __init__(self, N: int, nx: int, nu: int, regularization: float = 1e-9,
                 max_regularization: float = 1e3):
        self.N, self.nx, self.nu = N, nx, nu
        self.implementation = implementation()
        self.regularization = regularization
        self.max_regularization = max_regularization
        self.P = np.zeros((N + 1, nx, nx))
        self.p = np.zeros((N + 1, nx))
        self.K = np.zeros((N, nu, nx))
        self.kff = np.zeros((N, nu))
        self.dX = np.zeros((N + 1, nx))
        self.dU = np.zeros((N, nu))
        self._rhs = np.zeros((nu, nx + 1))
        self._solution = LQSolution(self.dX, self.dU, self.K, self.kff)
        self._backward, self._forward, self._solve = choose(
            (self._backward_compiled, self._forward_compiled, self._solve_compiled),
            (self._backward_reference, self._forward_reference, self._solve_reference))

    @property
    def compiled(self) -> bool:
        return self.implementation == "compiled"

    def backward(self, lq: LQProblem) -> None:
        """Value function and gains; raises :class:`NoSolutionError` if Quu stays indefinite."""
        self._backward(lq)

    def forward(self, lq: LQProblem) -> None:
        """The steps dX, dU from dx0 under the gains."""
        self._forward(lq)

    def solve(self, lq: LQProblem) -> LQSolution:
        """Backward and forward pass; returns views of the workspace (copy to keep)."""
        return self._solve(lq)

    # ------------------------------------------------------------------ compiled
    def _backward_compiled(self, lq: LQProblem) -> None:
        args = (lq.A, lq.B, lq.c, lq.Q, lq.q, lq.R, lq.r, lq.S, self.P, self.p, self.K, self.kff,
                self.regularization, self.max_regularization)
        if lq.base_dims is None:
            ok = riccati_backward_kernel(*args)
        else:
            ok = riccati_backward_block_kernel(*args, *lq.base_dims)
        if not ok:
            raise NoSolutionError("Riccati: Quu is not positive definite", "indefinite")

    def _forward_compiled(self, lq: LQProblem) -> None:
        riccati_forward_kernel(lq.A, lq.B, lq.c, lq.dx0, self.K, self.kff, self.dX, self.dU)

    def _solve_compiled(self, lq: LQProblem) -> LQSolution:
        if lq.base_dims is None:
            self._backward_compiled(lq)
            self._forward_compiled(lq)
            return self._solution
        # both passes in one kernel call
        if not riccati_solve_block_kernel(lq.A, lq.B, lq.c, lq.Q, lq.q, lq.R, lq.r, lq.S, lq.dx0,
                                          self.P, self.p, self.K, self.kff, self.dX, self.dU,
                                          self.regularization, self.max_regularization,
                                          *lq.base_dims):
            raise NoSolutionError("Riccati: Quu is not positive definite", "indefinite")
        return self._solution

    # ------------------------------------------------------------------ reference
    def _backward_reference(self, lq: LQProblem) -> None:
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

    def _forward_reference(self, lq: LQProblem) -> None:
        dX, dU = self.dX, self.dU
        dX[0] = lq.dx0
        for k in range(self.N):
            dU[k] = self.kff[k] + self.K[k] @ dX[k]
            dX[k + 1] = lq.A[k] @ dX[k] + lq.B[k] @ dU[k] + lq.c[k]

    def _solve_reference(self, lq: LQProblem) -> LQSolution:
        self._backward_reference(lq)
        self._forward_reference(lq)
        return self._solution
