"""The LQ subproblem of the SQP written as a quadratic program, in two forms.

Both forms are built once for a fixed (N, nx, nu, bounds) and refreshed in place from each new
:class:`~wbmpc.control.LQProblem`: the sparsity pattern never changes, so sparse backends can reuse
their symbolic analysis and no matrix is rebuilt in the MPC loop.

**Sparse multiple shooting** (:class:`SparseTranscription`), variables
``z = (dx_0, du_0, dx_1, du_1, ..., du_{N-1}, dx_N)``:

    min 1/2 z^T P z + q^T z   s.t.   A z = b,   G z <= h

with ``P = blkdiag([[Q_k, S_k^T], [S_k, R_k]], Q_N)``, the equalities ``dx_0 = x0 (-) X_0`` and
``dx_{k+1} - A_k dx_k - B_k du_k = c_k``, and the hard bounds as selection rows of G, or as
``lb <= z <= ub`` with infinite entries for backends that take infinite bounds natively.

**Condensed** (:class:`CondensedTranscription`), variables ``dU = (du_0, ..., du_{N-1})``:
the states are eliminated through ``dX = Gamma dU + e`` (``e_0 = dx_0``, ``e_{k+1} = A_k e_k + c_k``,
``Gamma_{k+1} = A_k Gamma_k + B_k E_k``), giving a dense QP

    min 1/2 dU^T H dU + g^T dU   s.t.   lb <= dU <= ub,   G dU <= h
    H = Gamma^T Qb Gamma + Rb + Sb Gamma + (Sb Gamma)^T,   g = Gamma^T (Qb e + q) + r + Sb e,

with ``Qb, Rb, Sb`` the block-diagonal stage matrices. Joint bounds become dense rows of
``Gamma``; input bounds stay simple bounds.

**Stage-wise** (:class:`StagewiseTranscription`): no transcription at all -- the backend takes
the :class:`~wbmpc.control.LQProblem` itself (stage matrices ``A_k, B_k, c_k, Q_k, S_k, R_k,
q_k, r_k`` and the bounds), as OCP-structured solvers such as HPIPM do. Its solution and
multipliers are reported in the sparse form's variables and conventions, so diagnostics
(:meth:`StagewiseTranscription.primal_residual`, :meth:`StagewiseTranscription.duality_gap`)
mean the same for every form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as spa

from ...control.lq_problem import LQProblem
from ...errors import NoSolutionError
from ...jit import choose, implementation
from .stagewise_kernels import (all_finite_kernel, first_misordered_kernel, stagewise_gap_kernel,
                                stagewise_residual_kernel)

__all__ = ["QPData", "SparseTranscription", "CondensedTranscription", "StagewiseTranscription",
           "validate_qp", "validate_lq"]


@dataclass
class QPData:
    """``min 1/2 x^T P x + q^T x  s.t.  G x <= h, A x = b, lb <= x <= ub`` (None: absent)."""

    P: np.ndarray | spa.csc_matrix
    q: np.ndarray
    G: np.ndarray | spa.csc_matrix | None = None
    h: np.ndarray | None = None
    A: np.ndarray | spa.csc_matrix | None = None
    b: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.q.shape[0]


def _shape(M) -> tuple[int, int]:
    return tuple(M.shape)  # type: ignore[return-value]


def _values(M) -> np.ndarray:
    return M.data if spa.issparse(M) else M


def validate_qp(qp: QPData) -> None:
    """Check shapes, finiteness and bound order before any backend sees the problem.

    Some backends do not check for themselves (proxqp reports success on lb > ub, piqp can
    crash the process on a size mismatch), so this runs before every solve.

    Raises:
        NoSolutionError: status ``qp_invalid``, naming the offending part.
    """
    n = qp.n

    def bad(msg):
        raise NoSolutionError(f"invalid QP: {msg}", "qp_invalid")

    if _shape(qp.P) != (n, n):
        bad(f"P has shape {_shape(qp.P)}, expected ({n}, {n})")
    for name, M, v in (("G", qp.G, qp.h), ("A", qp.A, qp.b)):
        if (M is None) != (v is None):
            bad(f"{name} and its right-hand side must be given together")
        if M is not None:
            if _shape(M)[1] != n or _shape(M)[0] != v.shape[0]:
                bad(f"{name} has shape {_shape(M)}, right-hand side {v.shape}, n = {n}")
            if not np.all(np.isfinite(_values(M))) or not np.all(np.isfinite(v)):
                bad(f"{name} or its right-hand side is not finite")
    if not np.all(np.isfinite(_values(qp.P))) or not np.all(np.isfinite(qp.q)):
        bad("cost is not finite")
    if (qp.lb is None) != (qp.ub is None):
        bad("lb and ub must be given together")
    if qp.lb is not None:
        if qp.lb.shape != (n,) or qp.ub.shape != (n,):
            bad(f"bounds have shapes {qp.lb.shape}, {qp.ub.shape}, expected ({n},)")
        if np.any(np.isnan(qp.lb)) or np.any(np.isnan(qp.ub)):
            bad("bounds contain NaN")
        if np.any(qp.lb > qp.ub):
            i = int(np.argmax(qp.lb > qp.ub))
            bad(f"lower bound > upper bound at variable {i} ({qp.lb[i]:.6g} > {qp.ub[i]:.6g})")


def _pattern_csc(rows: np.ndarray, cols: np.ndarray, shape) -> tuple[spa.csc_matrix, np.ndarray]:
    """CSC matrix with the given (unique) entries and the map from entry order to ``.data``."""
    marker = np.arange(1, len(rows) + 1, dtype=float)
    M = spa.csc_matrix((marker, (rows, cols)), shape=shape)
    M.sort_indices()
    order = M.data.astype(np.int64) - 1  # data[i] holds entry order[i]
    M.data[:] = 0.0
    return M, order


def _block_entries(row0: int, col0: int, nr: int, nc: int) -> tuple[np.ndarray, np.ndarray]:
    r, c = np.indices((nr, nc))
    return (r.ravel() + row0), (c.ravel() + col0)


class SparseTranscription:
    """Multiple-shooting QP with a fixed CSC pattern (see the module docstring).

    Attributes:
        qp: The QP, refreshed in place by :meth:`update`.
        n_bounded_joints: Number of hard-bounded joints (the last tangent components).
    """

    form = "sparse"

    def __init__(self, N: int, nx: int, nu: int, hard_inputs: bool = False,
                 n_bounded_joints: int = 0, upper_triangular_cost: bool = False,
                 bounds_as_box: bool = False, n_constraint_rows: int = 0):
        self.N, self.nx, self.nu = N, nx, nu
        ns = nx + nu
        self.n = n = N * ns + nx
        #: M, the state-constraint rows per stage; their (N+1) M slacks follow the steps in z.
        self.n_constraint_rows = M = n_constraint_rows
        self.n_slacks = n_slacks = (N + 1) * M
        n_all = n + n_slacks
        self.x_offsets = np.arange(N + 1) * ns
        self.u_offsets = np.arange(N) * ns + nx
        self.upper_triangular_cost = upper_triangular_cost

        # cost: dense stage blocks [[Q, S^T], [S, R]] and the terminal Q_N
        rows, cols = [], []
        for k in range(N):
            r, c = _block_entries(k * ns, k * ns, ns, ns)
            rows.append(r), cols.append(c)
        r, c = _block_entries(N * ns, N * ns, nx, nx)
        rows.append(r), cols.append(c)
        rows.append(n + np.arange(n_slacks)), cols.append(n + np.arange(n_slacks))  # diag(l2)
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self._cost_keep = np.ones(len(rows), bool) if not upper_triangular_cost else rows <= cols
        P, self._P_order = _pattern_csc(rows[self._cost_keep], cols[self._cost_keep], (n_all, n_all))
        self._H = np.zeros((N, ns, ns))
        self._cost_values = np.zeros(len(rows))  # H blocks then Q_N, in pattern-entry order

        # dynamics: dx_0 = dx0; dx_{k+1} - A_k dx_k - B_k du_k = c_k
        rows, cols = [np.arange(nx)], [np.arange(nx)]
        for k in range(N):
            r, c = _block_entries((k + 1) * nx, k * ns, nx, ns)  # [A_k B_k]
            rows.append(r), cols.append(c)
            rows.append(np.arange(nx) + (k + 1) * nx), cols.append(np.arange(nx) + (k + 1) * ns)
        A, self._A_order = _pattern_csc(np.concatenate(rows), np.concatenate(cols), ((N + 1) * nx, n_all))
        self._AB = np.zeros((N, nx, ns))
        self._A_values = np.zeros(A.nnz)

        # hard bounds: +-selection rows (G z <= h), inputs of stages 0..N-1, joints of 1..N
        selected = []
        if hard_inputs:
            selected.append((self.u_offsets[:, None] + np.arange(nu)).ravel())
        self.n_bounded_joints = nb = n_bounded_joints
        if nb:
            selected.append((self.x_offsets[1:, None] + np.arange(nx - nb, nx)).ravel())
        self.hard_inputs = hard_inputs
        self.bounds_as_box = bounds_as_box
        G = h = lb = ub = None
        self._selected = None
        m = 0
        g_rows, g_cols, g_values = [], [], []  # G's entries (constant ones given, C's marked nan)
        if selected:
            sel = np.concatenate(selected)
            m = len(sel)
            self._selected = sel
            self._n_selected = m
            if bounds_as_box:  # lb <= z <= ub with infinite entries for the free variables
                lb, ub = np.full(n_all, -np.inf), np.full(n_all, np.inf)
                m = 0
            else:  # +-selection rows: G z <= h with finite right-hand sides only
                g_rows += [np.arange(2 * m)]
                g_cols += [np.r_[sel, sel]]
                g_values += [np.r_[np.ones(m), -np.ones(m)]]
        self._g_selection = m  # the selection rows' count (2 m rows)
        if M:
            # -C_k dx_k - Cu_k du_k - s_k <= -c_low_k (k = 0..N; (dx_k, du_k) are adjacent in
            # z), then s >= 0 as rows or as box bounds
            first = 2 * m
            for k in range(N + 1):
                width = nx + nu if k < N else nx
                r, c = _block_entries(first + k * M, self.x_offsets[k], M, width)
                g_rows += [r, first + k * M + np.arange(M)]
                g_cols += [c, n + k * M + np.arange(M)]
                g_values += [np.full(M * width, np.nan), -np.ones(M)]
            self._CCu = np.zeros((N, M, nx + nu))
            if bounds_as_box:
                if lb is None:
                    lb, ub = np.full(n_all, -np.inf), np.full(n_all, np.inf)
                lb[n:] = 0.0
            else:
                g_rows += [first + n_slacks + np.arange(n_slacks)]
                g_cols += [n + np.arange(n_slacks)]
                g_values += [-np.ones(n_slacks)]
        if g_rows:
            g_values = np.concatenate(g_values)
            G, self._G_order = _pattern_csc(np.concatenate(g_rows), np.concatenate(g_cols),
                                            (int(np.concatenate(g_rows).max()) + 1, n_all))
            self._G_values = g_values
            self._G_constraint = np.isnan(g_values)  # the C entries, in entry order
            G.data[:] = np.nan_to_num(g_values)[self._G_order]
            h = np.zeros(G.shape[0])
        self.qp = QPData(P=P, q=np.zeros(n_all), A=A, b=np.zeros((N + 1) * nx), G=G, h=h,
                         lb=lb, ub=ub)

    def update(self, lq: LQProblem) -> QPData:
        """Refresh the QP's values from ``lq`` (same pattern, no allocation of matrices)."""
        N, nx, nu = self.N, self.nx, self.nu
        H = self._H
        H[:, :nx, :nx] = lq.Q[:N]
        H[:, nx:, :nx] = lq.S
        H[:, :nx, nx:] = lq.S.transpose(0, 2, 1)
        H[:, nx:, nx:] = lq.R
        values = self._cost_values
        values[:H.size] = H.ravel()
        values[H.size:H.size + nx * nx] = lq.Q[N].ravel()
        M = self.n_constraint_rows
        if M:
            values[H.size + nx * nx:] = np.tile(lq.slack_l2, N + 1)
        qp = self.qp
        if self.upper_triangular_cost:
            qp.P.data[:] = values[self._cost_keep][self._P_order]
        else:
            qp.P.data[:] = values[self._P_order]

        q = qp.q
        for k in range(N):  # N small slices, cheaper than fancy indexing here
            o = k * (nx + nu)
            q[o:o + nx] = lq.q[k]
            q[o + nx:o + nx + nu] = lq.r[k]
        q[N * (nx + nu):self.n] = lq.q[N]
        if M:
            q[self.n:] = np.tile(lq.slack_l1, N + 1)

        AB = self._AB
        np.negative(lq.A, out=AB[:, :, :nx])
        np.negative(lq.B, out=AB[:, :, nx:])
        vals = self._A_values
        vals[:nx] = 1.0
        body = vals[nx:].reshape(N, nx * (nx + nu) + nx)
        body[:, :nx * (nx + nu)] = AB.reshape(N, -1)
        body[:, nx * (nx + nu):] = 1.0
        qp.A.data[:] = vals[self._A_order]
        qp.b[:nx] = lq.dx0
        qp.b[nx:] = lq.c.ravel()

        if self._selected is not None:
            m = self._n_selected
            upper, lower = [], []
            if self.hard_inputs:
                upper.append(lq.du_upper.ravel()), lower.append(lq.du_lower.ravel())
            if self.n_bounded_joints:
                upper.append(lq.dq_upper[1:].ravel()), lower.append(lq.dq_lower[1:].ravel())
            if self.bounds_as_box:
                qp.ub[self._selected] = np.concatenate(upper)
                qp.lb[self._selected] = np.concatenate(lower)
            else:
                qp.h[:m] = np.concatenate(upper)
                qp.h[m:2 * m] = -np.concatenate(lower)
        if M:
            first = 2 * self._g_selection
            CCu = self._CCu
            np.negative(lq.C[:N], out=CCu[:, :, :nx])
            np.negative(lq.Cu[:N], out=CCu[:, :, nx:])
            blocks = self._G_values[self._G_constraint]
            blocks[:CCu.size] = CCu.ravel()
            blocks[CCu.size:] = -lq.C[N].ravel()
            self._G_values[self._G_constraint] = blocks
            qp.G.data[:] = self._G_values[self._G_order]
            qp.h[first:first + (N + 1) * M] = -lq.c_low.ravel()
        return qp

    def slacks(self, z: np.ndarray) -> np.ndarray:
        """(N+1, M) the state constraints' slacks of a solution z."""
        return z[self.n:].reshape(self.N + 1, self.n_constraint_rows)

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Steps dX (N+1, nx) and dU (N, nu) of a solution z."""
        ns = self.nx + self.nu
        body = z[:self.N * ns].reshape(self.N, ns)
        dX = np.vstack((body[:, :self.nx], z[self.N * ns:self.n][None, :]))
        return dX, body[:, self.nx:].copy()


class CondensedTranscription:
    """Dense QP in the inputs only (see the module docstring); with state constraints the
    variables are ``(dU, s)``, the slacks' rows ``-C_k (Gamma_k dU + e_k) - s_k <= -c_low_k``
    and ``s >= 0``."""

    form = "condensed"

    def __init__(self, N: int, nx: int, nu: int, hard_inputs: bool = False,
                 n_bounded_joints: int = 0, n_constraint_rows: int = 0):
        self.N, self.nx, self.nu = N, nx, nu
        self.n = n = N * nu
        self.hard_inputs = hard_inputs
        self.n_bounded_joints = nb = n_bounded_joints
        self.n_constraint_rows = M = n_constraint_rows
        self.n_slacks = n_slacks = (N + 1) * M
        n_all = n + n_slacks
        self.Gamma = np.zeros((N + 1, nx, n))
        self.e = np.zeros((N + 1, nx))
        self._QG = np.zeros((N + 1, nx, n))
        self._SG = np.zeros((N, nu, n))
        self._w = np.zeros((N + 1, nx))
        self._H = np.zeros((n, n))
        self._g = np.zeros(n)
        n_rows = 2 * N * nb + (2 * n_slacks if M else 0)
        G = h = None
        if n_rows:
            G = np.zeros((n_rows, n_all))
            h = np.zeros(n_rows)
            if M:  # the slacks' columns: -I in their rows and in s >= 0
                first = 2 * N * nb
                G[first + np.arange(n_slacks), n + np.arange(n_slacks)] = -1.0
                G[first + n_slacks + np.arange(n_slacks), n + np.arange(n_slacks)] = -1.0
        lb = ub = None
        if hard_inputs:
            lb, ub = np.zeros(n_all), np.zeros(n_all)
            ub[n:] = 1e20  # the slacks: bounded below by their rows
            lb[n:] = -1e20
        self.qp = QPData(P=np.zeros((n_all, n_all)), q=np.zeros(n_all), G=G, h=h, lb=lb, ub=ub)

    def update(self, lq: LQProblem) -> QPData:
        N, nx, nu = self.N, self.nx, self.nu
        n, M = self.n, self.n_constraint_rows
        Gamma, e = self.Gamma, self.e
        e[0] = lq.dx0
        for k in range(N):
            cols = k * nu
            if cols:
                np.matmul(lq.A[k], Gamma[k, :, :cols], out=Gamma[k + 1, :, :cols])
            Gamma[k + 1, :, cols:cols + nu] = lq.B[k]
            e[k + 1] = lq.A[k] @ e[k] + lq.c[k]
        qp = self.qp
        G2 = Gamma.reshape((N + 1) * nx, -1)
        np.matmul(lq.Q, Gamma, out=self._QG)
        H = self._H
        np.matmul(G2.T, self._QG.reshape((N + 1) * nx, -1), out=H)
        np.matmul(lq.S, Gamma[:N], out=self._SG)
        SG = self._SG.reshape(N * nu, -1)
        H += SG
        H += SG.T
        for k in range(N):
            H[k * nu:(k + 1) * nu, k * nu:(k + 1) * nu] += lq.R[k]
        np.einsum("kij,kj->ki", lq.Q, e, out=self._w)
        self._w += lq.q
        g = self._g
        np.matmul(G2.T, self._w.ravel(), out=g)
        g += (lq.r + np.einsum("kij,kj->ki", lq.S, e[:N])).ravel()
        if M:
            qp.P[:n, :n] = H
            slack = n + np.arange((N + 1) * M)
            qp.P[slack, slack] = np.tile(lq.slack_l2, N + 1)
            qp.q[:n] = g
            qp.q[n:] = np.tile(lq.slack_l1, N + 1)
        else:
            qp.P[:] = H
            qp.q[:] = g
        if self.hard_inputs:
            qp.lb[:n] = lq.du_lower.ravel()
            qp.ub[:n] = lq.du_upper.ravel()
        nb = self.n_bounded_joints
        if nb:
            m = N * nb
            rows = Gamma[1:, nx - nb:, :].reshape(m, -1)
            qp.G[:m, :n] = rows
            qp.G[m:2 * m, :n] = -rows
            e_b = e[1:, nx - nb:].ravel()
            qp.h[:m] = lq.dq_upper[1:].ravel() - e_b
            qp.h[m:2 * m] = e_b - lq.dq_lower[1:].ravel()
        if M:
            first = 2 * N * nb
            rows = first + (N + 1) * M
            block = qp.G[first:rows, :n].reshape(N + 1, M, n)
            np.matmul(lq.C, Gamma, out=block)  # C_k dx_k = C_k (Gamma_k dU + e_k)
            for k in range(N):
                block[k, :, k * nu:(k + 1) * nu] += lq.Cu[k]
            np.negative(block, out=block)
            qp.G[first:rows, :n] = block.reshape((N + 1) * M, n)
            qp.h[first:rows] = (np.einsum("kmi,ki->km", lq.C, e) - lq.c_low).ravel()
        return qp

    def slacks(self, z: np.ndarray) -> np.ndarray:
        """(N+1, M) the state constraints' slacks of a solution z."""
        return z[self.n:].reshape(self.N + 1, self.n_constraint_rows)

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dU_flat = z[:self.n]
        dX = np.einsum("kij,j->ki", self.Gamma, dU_flat) + self.e
        return dX, dU_flat.reshape(self.N, self.nu).copy()


_EMPTY = np.zeros((0, 0))
_EMPTY_VECTOR = np.zeros(0)


def _compiled_validate_lq(lq: LQProblem) -> None:
    """:func:`validate_lq` with one compiled pass over each array first
    (:mod:`~wbmpc.solvers.qp.stagewise_kernels`), the numpy checks only to name a problem."""
    clean = all(all_finite_kernel(getattr(lq, name).ravel())
                for name in ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0"))
    for lower, upper in ((lq.du_lower, lq.du_upper), (lq.dq_lower, lq.dq_upper)):
        if clean and lower is not None:
            clean = first_misordered_kernel(lower.ravel(), upper.ravel()) < 0
    if not clean:
        validate_lq(lq)


def validate_lq(lq: LQProblem) -> None:
    """:func:`validate_qp` for the stage-wise form: every array of the LQ finite (bounds may be
    infinite but not NaN) and every lower bound below its upper bound.

    Raises:
        NoSolutionError: status ``qp_invalid``, naming the offending part.
    """
    for name in ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0"):
        # a NaN or infinity anywhere makes the sum non-finite (a cheap first test; the full one
        # only then, so that a finite sum overflowing does not count as bad data)
        values = getattr(lq, name)
        if not np.isfinite(values.sum()) and not np.all(np.isfinite(values)):
            raise NoSolutionError(f"invalid QP: LQ field {name} is not finite", "qp_invalid")
    for lower, upper in (("du_lower", "du_upper"), ("dq_lower", "dq_upper")):
        lo, up = getattr(lq, lower), getattr(lq, upper)
        if lo is None:
            continue
        if np.isnan(lo.sum() - up.sum()) and (np.any(np.isnan(lo)) or np.any(np.isnan(up))):
            raise NoSolutionError(f"invalid QP: {lower} or {upper} contains NaN", "qp_invalid")
        if np.any(lo > up):
            k, i = np.unravel_index(int(np.argmax(lo > up)), lo.shape)
            raise NoSolutionError(f"invalid QP: {lower} > {upper} at stage {k}, entry {i} "
                                  f"({lo[k, i]:.6g} > {up[k, i]:.6g})", "qp_invalid")


def _bound_terms(lower: np.ndarray, upper: np.ndarray, z_box: np.ndarray) -> float:
    """``lb^T z_box^- + ub^T z_box^+`` over the finite bounds."""
    lower = np.where(np.isfinite(lower), lower, 0.0)
    upper = np.where(np.isfinite(upper), upper, 0.0)
    return float(np.sum(lower * np.minimum(z_box, 0.0)) + np.sum(upper * np.maximum(z_box, 0.0)))


class StagewiseTranscription:
    """The LQ as it is, for backends that take the stage structure (see the module docstring).

    Solutions ``z`` are in the sparse form's order ``(dx_0, du_0, ..., dx_N)``, multipliers in
    its convention (qpsolvers': ``P z + q + A^T y + z_box = 0``, ``y`` of the rows
    ``dx_0 = x0 (-) X_0`` and ``dx_{k+1} - A_k dx_k - B_k du_k = c_k``, ``z_box`` of the hard
    bounds, negative at a lower one).
    """

    form = "stagewise"

    def __init__(self, N: int, nx: int, nu: int, hard_inputs: bool = False,
                 n_bounded_joints: int = 0, n_constraint_rows: int = 0):
        self.N, self.nx, self.nu = N, nx, nu
        self.n = N * (nx + nu) + nx
        self.hard_inputs = hard_inputs
        self.n_bounded_joints = n_bounded_joints
        #: M, the state-constraint rows per node; the backend's slacks follow the steps in z
        #: (N * M of them, nodes 1..N), as in the sparse form.
        self.n_constraint_rows = n_constraint_rows
        #: Checks and diagnostics through the compiled kernels or numpy (:mod:`wbmpc.jit`).
        self.implementation = implementation()
        self._validate, self._residual, self._gap = choose(
            (_compiled_validate_lq, self._compiled_residual, self._compiled_gap),
            (validate_lq, self._reference_residual, self._reference_gap))
        self.lq: LQProblem | None = None

    def update(self, lq: LQProblem) -> LQProblem:
        """Validate ``lq`` (:func:`validate_lq`) and return it: nothing is copied."""
        self._validate(lq)
        self.lq = lq
        return lq

    def _bounds(self):
        lq = self.lq
        inputs = (lq.du_lower, lq.du_upper) if self.hard_inputs else (_EMPTY, _EMPTY)
        joints = (lq.dq_lower, lq.dq_upper) if self.n_bounded_joints else (_EMPTY, _EMPTY)
        return inputs + joints

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Steps dX (N+1, nx) and dU (N, nu) of a solution z (sparse order)."""
        ns = self.nx + self.nu
        body = z[:self.N * ns].reshape(self.N, ns)
        dX = np.vstack((body[:, :self.nx], z[self.N * ns:self.n][None, :]))
        return dX, body[:, self.nx:].copy()

    def slacks(self, z: np.ndarray) -> np.ndarray:
        """(N+1, M) the state constraints' slacks of a solution z."""
        return z[self.n:].reshape(self.N + 1, self.n_constraint_rows)

    def primal_residual(self, z: np.ndarray) -> float:
        """``max |A z - b|_inf`` and the bound excess of z, the sparse form's
        :func:`~wbmpc.solvers.qp.backend.primal_residual`, from the stage data."""
        return self._residual(self.lq, *self.unpack(z))

    def _compiled_residual(self, lq, dX, dU) -> float:
        return stagewise_residual_kernel(lq.A, lq.B, lq.c, lq.dx0, dX, dU, *self._bounds())

    def _reference_residual(self, lq, dX, dU) -> float:
        defects = dX[1:] - np.einsum("kij,kj->ki", lq.A, dX[:-1]) \
            - np.einsum("kij,kj->ki", lq.B, dU) - lq.c
        parts = [float(np.abs(dX[0] - lq.dx0).max()), float(np.abs(defects).max(initial=0.0))]
        if self.hard_inputs:
            parts += [float((lq.du_lower - dU).max()), float((dU - lq.du_upper).max())]
        nb = self.n_bounded_joints
        if nb:
            dq = dX[1:, self.nx - nb:]
            parts += [float((lq.dq_lower[1:] - dq).max()), float((dq - lq.dq_upper[1:]).max())]
        return max(0.0, *parts)

    def duality_gap(self, z: np.ndarray, y: np.ndarray | None, z_box: np.ndarray | None) -> float:
        """The sparse form's :func:`~wbmpc.solvers.qp.backend.duality_gap`
        ``|z^T P z + q^T z + b^T y + lb^T z_box^- + ub^T z_box^+|`` from the stage data
        (``nan`` without multipliers)."""
        if y is None or ((self.hard_inputs or self.n_bounded_joints) and z_box is None):
            return float("nan")
        if self.n_constraint_rows:  # the general constraints' multipliers are not reported
            return float("nan")
        return self._gap(self.lq, *self.unpack(z), y, z_box)

    def _compiled_gap(self, lq, dX, dU, y, z_box) -> float:
        return stagewise_gap_kernel(lq.Q, lq.q, lq.R, lq.r, lq.S, lq.c, lq.dx0, dX, dU, y,
                                    _EMPTY_VECTOR if z_box is None else z_box, *self._bounds())

    def _reference_gap(self, lq, dX, dU, y, z_box) -> float:
        N, nx, nu = self.N, self.nx, self.nu
        x, u = dX[:N], dU
        zPz = float(np.einsum("ki,kij,kj->", x, lq.Q[:N], x) + np.einsum("ki,kij,kj->", u, lq.R, u)
                    + 2.0 * np.einsum("ki,kij,kj->", u, lq.S, x) + dX[N] @ lq.Q[N] @ dX[N])
        gap = zPz + float(np.einsum("ki,ki->", dX, lq.q) + np.einsum("ki,ki->", u, lq.r))
        gap += float(lq.dx0 @ y[:nx] + lq.c.ravel() @ y[nx:])
        if z_box is not None:
            ns = nx + nu
            body = z_box[:N * ns].reshape(N, ns)
            if self.hard_inputs:
                zu = body[:, nx:]
                gap += _bound_terms(lq.du_lower, lq.du_upper, zu)
            nb = self.n_bounded_joints
            if nb:
                zq = np.vstack((body[1:, nx - nb:nx], z_box[N * ns + nx - nb:][None, :]))
                gap += _bound_terms(lq.dq_lower[1:], lq.dq_upper[1:], zq)
        return abs(gap)
