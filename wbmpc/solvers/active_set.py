"""Feedback gains from the active set of a QP solution (hard limits).

With hard limits the QP's solution is not the unconstrained LQ's, and neither are its
sensitivities: an input at its bound does not move when the state does, and a joint held at
its position limit must stay there. For a fixed active set the QP is an equality-constrained
LQ, whose solution is affine in the initial state; its gains are the affine policy's feedback.

At stage k the active bounds are equalities ``E u + D x = f`` on ``(x_k, u_k)``:

- an input at its bound: ``E`` row ``e_i``, ``D`` row 0;
- joint j (tangent index s) at its bound at stage k+1: through the dynamics
  ``x_{k+1}[s] = A[s] x_k + B[s] u_k + c[s]``, ``E`` row ``B[s]``, ``D`` row ``A[s]``.

The backward pass (value Hessian ``P_{k+1}``) forms ``Quu = R + B^T P B``,
``Qux = S + B^T P A``, ``Qxx = Q + A^T P A`` as the Riccati recursion does; with ``Z`` a basis
of the null space of E (SVD, so that dependent rows, e.g. an input bound and the joint bound it
implies, are handled) and ``E^+`` its pseudo-inverse,

    u = K_0 x + Z v,  K_0 = -E^+ D,
    v = K_v x,        K_v = -(Z^T Quu Z)^-1 Z^T (Qux + Quu K_0),
    K_k = K_0 + Z K_v,
    P_k = Qxx + Qux^T K_k + K_k^T Qux + K_k^T Quu K_k.

An active state-constraint row ``c^T dx_{k+1} >= c_low`` (:mod:`wbmpc.control.constraints`)
with a zero slack is an equality on ``(x_k, u_k)`` as a joint bound is: ``E`` row ``c^T B_k``,
``D`` row ``c^T A_k`` (:func:`active_set_gains`' ``state_rows``).

Without active bounds this is the Riccati gain ``-Quu^-1 Qux``; after the last stage with an
active bound the gains and value Hessians are the unconstrained pass's, so the recursion starts
there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..control.lq_problem import LQProblem
from ..jit import choose, kernel
from .riccati import _cholesky_solve, stage_hessians

__all__ = ["active_bounds", "active_bounds_kernel", "active_set_gains", "active_set_gains_kernel",
           "bound_violation", "ActiveSetKernels", "active_set_kernels", "ACTIVE_TOLERANCE"]

#: A bound is active when the solution lies within this of it [input / tangent units]; the QP
#: backends solve to 1e-9 (first-order ones to about their tolerance).
ACTIVE_TOLERANCE = 1e-6


def active_bounds(lq: LQProblem, dX: np.ndarray, dU: np.ndarray, n_bounded_joints: int,
                  tolerance: float = ACTIVE_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """The active hard bounds of a QP solution (dX (N+1, nx), dU (N, nu)):
    ``(inputs (N, nu), joints (N, nb))`` booleans, ``joints[k]`` for the joints of stage k+1
    (stage 0 is fixed by the initial state)."""
    N, nu = dU.shape
    inputs = np.zeros((N, nu), dtype=bool)
    if lq.du_lower is not None:
        inputs = (np.abs(dU - lq.du_upper) <= tolerance) | (np.abs(dU - lq.du_lower) <= tolerance)
    joints = np.zeros((N, n_bounded_joints), dtype=bool)
    if n_bounded_joints and lq.dq_lower is not None:
        dq = dX[1:, dX.shape[1] - n_bounded_joints:]
        joints = (np.abs(dq - lq.dq_upper[1:]) <= tolerance) | (np.abs(dq - lq.dq_lower[1:]) <= tolerance)
    return inputs, joints


@kernel
def active_bounds_kernel(dX, dU, du_lower, du_upper, dq_lower, dq_upper, tolerance,
                         inputs, joints):
    """:func:`active_bounds` into ``inputs`` (N, nu) and ``joints`` (N, nb) in one pass, and the
    largest excess of the steps over their bounds (>= 0, ``QPSQPSolver``'s bound violation).
    Empty bound arrays: no such bounds."""
    N, nu = dU.shape
    nx = dX.shape[1]
    nb = joints.shape[1]
    excess = 0.0
    has_inputs = du_lower.shape[0] > 0
    for k in range(N):
        for i in range(nu):
            active = False
            if has_inputs:
                u, lo, up = dU[k, i], du_lower[k, i], du_upper[k, i]
                active = abs(u - up) <= tolerance or abs(u - lo) <= tolerance
                excess = max(excess, u - up, lo - u)
            inputs[k, i] = active
        for j in range(nb):
            q, lo, up = dX[k + 1, nx - nb + j], dq_lower[k + 1, j], dq_upper[k + 1, j]
            joints[k, j] = abs(q - up) <= tolerance or abs(q - lo) <= tolerance
            excess = max(excess, q - up, lo - q)
    return excess


def bound_violation(lq: LQProblem, dX: np.ndarray, dU: np.ndarray, n_bounded_joints: int) -> float:
    """Largest excess of the steps over their hard bounds (0 inside them)."""
    excess = 0.0
    if lq.du_lower is not None:
        excess = max(excess, float(np.max(dU - lq.du_upper)), float(np.max(lq.du_lower - dU)))
    nb = n_bounded_joints
    if nb and lq.dq_lower is not None:
        dq = dX[1:, -nb:]
        excess = max(excess, float(np.max(dq - lq.dq_upper[1:])), float(np.max(lq.dq_lower[1:] - dq)))
    return max(excess, 0.0)


_EMPTY = np.zeros((0, 0))


def _reference_active_bounds(lq, dX, dU, n_bounded_joints, inputs, joints) -> float:
    """:func:`active_bounds` into ``inputs``, ``joints``; returns :func:`bound_violation`."""
    inputs[:], joints[:] = active_bounds(lq, dX, dU, n_bounded_joints)
    return bound_violation(lq, dX, dU, n_bounded_joints)


def _compiled_active_bounds(lq, dX, dU, n_bounded_joints, inputs, joints) -> float:
    """The same by :func:`active_bounds_kernel` (one pass)."""
    return active_bounds_kernel(
        dX, dU, _EMPTY if lq.du_lower is None else lq.du_lower,
        _EMPTY if lq.du_lower is None else lq.du_upper,
        lq.dq_lower if n_bounded_joints else _EMPTY, lq.dq_upper if n_bounded_joints else _EMPTY,
        ACTIVE_TOLERANCE, inputs, joints)


_NO_ROWS = (np.zeros(0, dtype=np.int64), np.zeros((0, 0, 0)), np.zeros((0, 0, 0)))


def _state_row_arrays(lq: LQProblem, state_rows: dict[int, np.ndarray]):
    """``(counts (N,), E (N, R, nu), D (N, R, nx))``: the state rows on node k + 1 as
    equalities on stage k, ``E = c^T B_k``, ``D = c^T A_k`` (R the most rows of a stage)."""
    N, nx, nu = lq.B.shape
    width = max((len(r) for r in state_rows.values()), default=0)
    counts = np.zeros(N, dtype=np.int64)
    E, D = np.zeros((N, width, nu)), np.zeros((N, width, nx))
    for k, rows in state_rows.items():
        n = len(rows)
        counts[k] = n
        np.matmul(rows, lq.B[k], out=E[k, :n])
        np.matmul(rows, lq.A[k], out=D[k, :n])
    return counts, E, D


def _compiled_active_set_gains(lq: LQProblem, P: np.ndarray, K: np.ndarray,
                               active_inputs: np.ndarray, active_joints: np.ndarray,
                               rcond: float = 1e-10,
                               state_rows: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """:func:`active_set_gains` by :func:`active_set_gains_kernel`."""
    constrained = active_inputs.any(axis=1) | active_joints.any(axis=1)
    extra = _NO_ROWS
    if state_rows:
        constrained[list(state_rows)] = True
        extra = _state_row_arrays(lq, state_rows)
    stages = np.flatnonzero(constrained)
    gains = K.copy()
    if len(stages):
        active_set_gains_kernel(lq.A, lq.B, lq.Q, lq.R, lq.S, P[stages[-1] + 1],
                                np.ascontiguousarray(active_inputs),
                                np.ascontiguousarray(active_joints), int(stages[-1]), rcond, gains,
                                *extra)
    return gains


class ActiveSetKernels(NamedTuple):
    """The active-set operations, one signature for both implementations:
    ``bounds(lq, dX, dU, n_bounded_joints, inputs, joints) -> bound violation`` (the active
    bounds into the boolean arrays) and ``gains(lq, P, K, inputs, joints) -> gains``."""

    bounds: Callable
    gains: Callable


def active_set_kernels() -> ActiveSetKernels:
    """The :class:`ActiveSetKernels` chosen by :func:`wbmpc.jit.implementation`."""
    return choose(ActiveSetKernels(_compiled_active_bounds, _compiled_active_set_gains),
                  ActiveSetKernels(_reference_active_bounds, active_set_gains))


def active_set_gains(lq: LQProblem, P: np.ndarray, K: np.ndarray, active_inputs: np.ndarray,
                     active_joints: np.ndarray, rcond: float = 1e-10,
                     state_rows: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Gains (N, nu, nx) of the LQ with the active bounds as equalities (module docstring),
    by numpy (the reference of :func:`active_set_gains_kernel`).

    Args:
        lq: The LQ subproblem.
        P, K: Value Hessians (N+1, nx, nx) and gains (N, nu, nx) of its unconstrained Riccati
            pass (used after the last stage with an active bound).
        active_inputs, active_joints: :func:`active_bounds`.
        rcond: Relative singular-value threshold of E's rank.
        state_rows: ``{k: (m, nx) rows c^T}`` of the state constraints active at node k + 1.
    """
    N, nu, nx = K.shape
    nb = active_joints.shape[1]
    state_rows = state_rows or {}
    constrained = active_inputs.any(axis=1) | active_joints.any(axis=1)
    constrained[list(state_rows)] = True
    stages = np.flatnonzero(constrained)
    gains = K.copy()
    if not len(stages):
        return gains
    value = P[stages[-1] + 1].copy()
    for k in range(stages[-1], -1, -1):
        A, B = lq.A[k], lq.B[k]
        PA, PB = value @ A, value @ B
        Quu = lq.R[k] + B.T @ PB
        Qux = lq.S[k] + B.T @ PA
        Qxx = lq.Q[k] + A.T @ PA
        rows = [(np.eye(nu)[i], np.zeros(nx)) for i in np.flatnonzero(active_inputs[k])]
        rows += [(B[nx - nb + j], A[nx - nb + j]) for j in np.flatnonzero(active_joints[k])]
        if k in state_rows:
            rows += [(c @ B, c @ A) for c in state_rows[k]]
        if rows:
            E = np.array([e for e, _ in rows])
            D = np.array([d for _, d in rows])
            _, singular, Vt = np.linalg.svd(E)
            rank = int(np.sum(singular > rcond * singular[0]))
            Z = Vt[rank:].T
            Kk = -np.linalg.pinv(E, rcond=rcond) @ D
            if Z.shape[1]:
                Kk = Kk - Z @ np.linalg.solve(Z.T @ Quu @ Z, Z.T @ (Qux + Quu @ Kk))
        else:
            Kk = -np.linalg.solve(Quu, Qux)
        Kk = np.ascontiguousarray(Kk)
        gains[k] = Kk
        KT = np.ascontiguousarray(Kk.T)
        cross = np.ascontiguousarray(Qux.T) @ Kk
        value = Qxx + cross + cross.T + KT @ (Quu @ Kk)
        value = 0.5 * (value + value.T)
    return gains


@kernel
def active_set_gains_kernel(A, B, Q, R, S, P_next, active_inputs, active_joints, last, rcond, gains,
                            row_counts, row_E, row_D):
    """:func:`active_set_gains` from stage ``last`` down to 0 into ``gains`` (N, nu, nx), with
    ``P_next`` the value Hessian of stage last + 1.

    The stage's Quu, Qux, Qxx by the Riccati kernel's :func:`~wbmpc.solvers.riccati.stage_hessians`
    into work arrays allocated once. Where every
    active row has one nonzero -- an input bound ``e_i``, or a joint bound whose row of B_k
    drives a single input, as the whole-body models' ``B = [[B_b, 0], [0, diag]]`` do -- E is
    separable by columns: its pseudo-inverse is per column (``K_0[i] = -sum_r a_r D_r /
    sum_r a_r^2`` over the rows ``a_r e_i``), its null space the unit vectors of the other
    inputs, and the reduced system a principal submatrix of Quu (Cholesky). Otherwise one SVD
    of E gives its rank, pseudo-inverse and null space. Columns whose singular value is below
    ``rcond`` times the largest count as free in both paths. ``row_counts[k]`` more rows
    ``row_E[k, :n] u + row_D[k, :n] x = f`` (state constraints, :func:`_state_row_arrays`;
    empty arrays: none) join stage k's in the SVD path.
    """
    nx, nu = A.shape[1], B.shape[2]
    nb = active_joints.shape[1]
    value = P_next.copy()
    PA = np.empty((nx, nx))
    PB = np.empty((nx, nu))
    Quu = np.empty((nu, nu))
    Qux = np.empty((nu, nx))
    Qxx = np.empty((nx, nx))
    Kk = np.empty((nu, nx))
    W = np.empty((nu, nx))
    L = np.empty((nu, nu))
    weight = np.empty(nu)  # sum of a_r^2 per input column
    column = np.empty(nb, dtype=np.int64)
    free = np.empty(nu, dtype=np.int64)
    for k in range(last, -1, -1):
        Ak, Bk = A[k], B[k]
        stage_hessians(value, Ak, Bk, R[k], S[k], Q[k], PA, PB, Quu, Qux, Qxx)
        # the active rows: separable when each has one nonzero entry
        m = 0
        separable = True
        n_rows = row_counts[k] if row_counts.shape[0] > 0 else 0
        if n_rows > 0:
            m += n_rows
            separable = False
        for i in range(nu):
            m += active_inputs[k, i]
        for j in range(nb):
            column[j] = -1
            if active_joints[k, j]:
                m += 1
                s = nx - nb + j
                count = 0
                for i in range(nu):
                    if Bk[s, i] != 0.0:
                        count += 1
                        column[j] = i
                if count != 1:
                    separable = False
        if m == 0 or separable:
            for i in range(nu):
                weight[i] = 1.0 if active_inputs[k, i] else 0.0
                for j in range(nx):
                    Kk[i, j] = 0.0
            for j in range(nb):
                if active_joints[k, j]:
                    s = nx - nb + j
                    i = column[j]
                    a = Bk[s, i]
                    weight[i] += a * a
                    for l in range(nx):
                        Kk[i, l] -= a * Ak[s, l]
            largest = 0.0
            for i in range(nu):
                largest = max(largest, weight[i])
            n_free = 0
            for i in range(nu):
                if weight[i] > 0.0 and weight[i] > rcond * rcond * largest:
                    for l in range(nx):
                        Kk[i, l] /= weight[i]  # K_0 = -E^+ D, column by column
                else:
                    for l in range(nx):
                        Kk[i, l] = 0.0
                    free[n_free] = i
                    n_free += 1
            if n_free:
                # K[F] = -(Quu[F, F])^-1 (Qux + Quu K_0)[F]
                M = np.empty((n_free, n_free))
                rhs = np.empty((n_free, nx))
                out = np.empty((n_free, nx))
                for a_ in range(n_free):
                    i = free[a_]
                    for b_ in range(n_free):
                        M[a_, b_] = Quu[i, free[b_]]
                    for l in range(nx):
                        acc = Qux[i, l]
                        for j in range(nu):
                            acc += Quu[i, j] * Kk[j, l]
                        rhs[a_, l] = acc
                if not _cholesky_solve(M, 0.0, L, rhs, out):
                    out = np.linalg.solve(M, rhs)
                for a_ in range(n_free):
                    for l in range(nx):
                        Kk[free[a_], l] = -out[a_, l]
        else:
            E = np.zeros((m, nu))
            D = np.zeros((m, nx))
            row = 0
            for i in range(nu):
                if active_inputs[k, i]:
                    E[row, i] = 1.0
                    row += 1
            for j in range(nb):
                if active_joints[k, j]:
                    s = nx - nb + j
                    for i in range(nu):
                        E[row, i] = Bk[s, i]
                    for l in range(nx):
                        D[row, l] = Ak[s, l]
                    row += 1
            for r in range(n_rows):
                for i in range(nu):
                    E[row, i] = row_E[k, r, i]
                for l in range(nx):
                    D[row, l] = row_D[k, r, l]
                row += 1
            U, singular, Vt = np.linalg.svd(E)
            rank = 0
            for value_ in singular:
                if value_ > rcond * singular[0]:
                    rank += 1
            # E^+ = V_r diag(1/s_r) U_r^T
            Ur = np.ascontiguousarray(U[:, :rank]) / singular[:rank]
            pinv = np.ascontiguousarray(Vt[:rank].T) @ np.ascontiguousarray(Ur.T)
            K0 = -(pinv @ D)
            if rank < nu:
                Z = np.ascontiguousarray(Vt[rank:].T)
                ZT = np.ascontiguousarray(Z.T)
                reduced = ZT @ Quu @ Z
                K0 = K0 - Z @ np.linalg.solve(reduced, ZT @ (Qux + Quu @ K0))
            for i in range(nu):
                for l in range(nx):
                    Kk[i, l] = K0[i, l]
        for i in range(nu):
            for l in range(nx):
                gains[k, i, l] = Kk[i, l]
        # P_k = sym(Qxx + Qux^T K + K^T Qux + K^T Quu K), with W = Quu K
        for i in range(nu):
            for l in range(nx):
                acc = 0.0
                for j in range(nu):
                    acc += Quu[i, j] * Kk[j, l]
                W[i, l] = acc
        for l in range(nu):
            for i in range(nx):
                a, b = Qux[l, i], Kk[l, i]
                for j in range(nx):
                    Qxx[i, j] += a * Kk[l, j] + b * Qux[l, j] + b * W[l, j]
        for i in range(nx):
            for j in range(nx):
                value[i, j] = 0.5 * (Qxx[i, j] + Qxx[j, i])
