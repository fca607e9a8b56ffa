"""Compiled checks and diagnostics of the stage-wise QP form (numba).

The numpy reference of each is in :mod:`~wbmpc.solvers.qp.transcription`
(:func:`~wbmpc.solvers.qp.transcription.validate_lq`,
:meth:`~wbmpc.solvers.qp.transcription.StagewiseTranscription.primal_residual`,
:meth:`~wbmpc.solvers.qp.transcription.StagewiseTranscription.duality_gap`); the tests hold
the two together. Each is one pass over the stage arrays, where the reference takes a dozen
numpy calls (some 0.1--0.2 ms each at N = 20 on the test VM).
"""

from __future__ import annotations

import numpy as np

from ...jit import kernel

__all__ = ["all_finite_kernel", "first_misordered_kernel", "stagewise_residual_kernel",
           "stagewise_gap_kernel"]


@kernel
def all_finite_kernel(values):
    """Whether every entry of the 1-D array ``values`` is finite."""
    for v in values:
        if not np.isfinite(v):
            return False
    return True


@kernel
def first_misordered_kernel(lower, upper):
    """The first flat index where ``lower > upper`` or either is NaN; -1 where none is."""
    for i in range(lower.shape[0]):
        lo, up = lower[i], upper[i]
        if np.isnan(lo) or np.isnan(up) or lo > up:
            return i
    return -1


@kernel
def stagewise_residual_kernel(A, B, c, dx0, dX, dU, du_lower, du_upper, dq_lower, dq_upper):
    """``max(|dx_0 - x0 (-) X_0|, |dx_{k+1} - A_k dx_k - B_k du_k - c_k|, bound excess)`` (>= 0).
    Empty bound arrays: no such bounds; the joint bounds (N+1, nb) on the last nb
    components, from stage 1."""
    N, nx, nu = B.shape
    worst = 0.0
    for i in range(nx):
        worst = max(worst, abs(dX[0, i] - dx0[i]))
    for k in range(N):
        for i in range(nx):
            value = dX[k + 1, i] - c[k, i]
            for j in range(nx):
                value -= A[k, i, j] * dX[k, j]
            for j in range(nu):
                value -= B[k, i, j] * dU[k, j]
            worst = max(worst, abs(value))
    if du_lower.shape[0]:
        for k in range(N):
            for j in range(nu):
                worst = max(worst, du_lower[k, j] - dU[k, j], dU[k, j] - du_upper[k, j])
    nb = dq_lower.shape[1]
    for k in range(1, N + 1):
        for j in range(nb):
            value = dX[k, nx - nb + j]
            worst = max(worst, dq_lower[k, j] - value, value - dq_upper[k, j])
    return worst


@kernel
def stagewise_gap_kernel(Q, q, R, r, S, c, dx0, dX, dU, y, z_box, du_lower, du_upper,
                         dq_lower, dq_upper):
    """``|z^T P z + q^T z + b^T y + lb^T z_box^- + ub^T z_box^+|`` of the sparse form from the
    stage data (finite bounds only; empty bound arrays: no such bounds)."""
    N, nu, nx = S.shape
    ns = nx + nu
    total = 0.0
    for k in range(N + 1):
        for i in range(nx):
            xi = dX[k, i]
            row = 0.0
            for j in range(nx):
                row += Q[k, i, j] * dX[k, j]
            total += xi * row + q[k, i] * xi
    for k in range(N):
        for i in range(nu):
            ui = dU[k, i]
            row = 0.0
            for j in range(nu):
                row += R[k, i, j] * dU[k, j]
            cross = 0.0
            for j in range(nx):
                cross += S[k, i, j] * dX[k, j]
            total += ui * row + 2.0 * ui * cross + r[k, i] * ui
    for i in range(nx):
        total += dx0[i] * y[i]
    for k in range(N):
        for i in range(nx):
            total += c[k, i] * y[(k + 1) * nx + i]
    if du_lower.shape[0]:
        for k in range(N):
            for j in range(nu):
                z = z_box[k * ns + nx + j]
                if z < 0.0 and np.isfinite(du_lower[k, j]):
                    total += du_lower[k, j] * z
                elif z > 0.0 and np.isfinite(du_upper[k, j]):
                    total += du_upper[k, j] * z
    nb = dq_lower.shape[1]
    for k in range(1, N + 1):
        for j in range(nb):
            z = z_box[k * ns + nx - nb + j]
            if z < 0.0 and np.isfinite(dq_lower[k, j]):
                total += dq_lower[k, j] * z
            elif z > 0.0 and np.isfinite(dq_upper[k, j]):
                total += dq_upper[k, j] * z
    return abs(total)
