"""HPIPM (acados' QP solver) through its own C API on the stage-wise LQ
(:mod:`~wbmpc.solvers.qp.hpipm_c`)."""

from __future__ import annotations

import time

import numpy as np

from .backend import QPBackend, QPResult, QPSettings
from .hpipm_c import HPIPM_STATUS
from .settings import backend_settings

__all__ = ["HpipmBackend"]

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

    Hard state constraints (``lq.C``, ``lq.Cu``, ``lq.c_low``) are HPIPM's general constraints
    ``D_k u_k + C_k x_k >= c_low_k`` (stage 0: ``D_0 u_0 >= c_low_0 - C_0 dx_0``), all soft,
    the slack of the lower side charged ``slack_l1 s + 1/2 slack_l2 s^2`` and the upper side
    left at +:attr:`infinity`; the slacks follow the steps in the result, as in the sparse
    form. Then the mode is :attr:`constrained_mode`, the iteration limit
    :attr:`constrained_iter_max` (options override both) and the solve starts cold.

    Multipliers are returned in the sparse form's convention (see
    :class:`~wbmpc.solvers.qp.transcription.StagewiseTranscription`): ``y_{k+1} = -pi_k`` for the
    dynamics rows, ``y_0 = A_0^T y_1 - (Q_0 dx_0 + S_0^T du_0 + q_0)`` for the eliminated
    initial state, ``z_box = lam_ub - lam_lb``.
    """

    name = "hpipm"
    form = "stagewise"
    #: Hard state constraints are HPIPM general constraints with its soft-constraint slacks.
    state_constraints = True
    #: HPIPM's mode and iteration limit with state constraints (unless the options set them):
    #: the exact-penalty slacks make the QP harder than the box-bounded one.
    constrained_mode = "robust"
    constrained_iter_max = 100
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
        self._mode_given = options.get("mode")
        self.mode = options.pop("mode", self.mode)
        self._iter_max_given = options.get("iter_max")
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
        self._rows = M = lq.n_constraint_rows
        self._z = np.zeros(N * ns + nx + (N + 1) * M)
        base, item = self._z.ctypes.data, self._z.itemsize
        x_out = [base] + [base + k * ns * item for k in range(1, N + 1)]
        u_out = [base + (k * ns + nx) * item for k in range(N)] + [base]
        ls_out = [base + (N * ns + nx + k * M) * item for k in range(N + 1)]
        idxbu = [np.arange(nu) if self._inputs else np.zeros(0, int)] * N + [np.zeros(0, int)]
        idxbx = [np.zeros(0, int)] + [np.arange(nx - nb, nx)] * N
        mode, iter_max = self.mode, self._iter_max
        if M:
            mode = self._mode_given or self.constrained_mode
            iter_max = int(self._iter_max_given or self.constrained_iter_max)
        self._hpipm = HpipmOcpQp([0] + [nx] * N, [nu] * N + [0], idxbx, idxbu, mode=mode,
                                 iter_max=iter_max, x_out=x_out, u_out=u_out, ng=M,
                                 ls_out=ls_out if M else None)
        if M:
            h = self._hpipm
            h.ug[:] = self.infinity
            h.Zl[:] = h.Zu[:] = lq.slack_l2
            h.zl[:] = h.zu[:] = lq.slack_l1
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
        if self._rows:
            self._constraint_arrays = (np.ascontiguousarray(self._lq_C), np.ascontiguousarray(self._lq_Cu))
            h.aim("C", self._constraint_arrays[0][1:], first_stage=1)
            h.aim("D", self._constraint_arrays[1])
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
            if self._rows:
                self._lq_C, self._lq_Cu = lq.C, lq.Cu
                arrays = arrays + (lq.C, lq.Cu)
            if list(map(id, arrays)) != self._aimed_ids:
                self._aim(arrays[:8])
                if self._rows:
                    self._aimed_ids = self._aimed_ids + [id(lq.C), id(lq.Cu)]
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
            if self._rows:  # lg: stage 0 without its state
                h.lg[1:] = lq.c_low[1:]
                np.matmul(lq.C[0], lq.dx0, out=h.lg[0])
                np.subtract(lq.c_low[0], h.lg[0], out=h.lg[0])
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
            return self.finish(x, status == 0, tic, message, iterations=iterations, y=y, z_box=z_box)
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._hpipm, self._solved = None, False  # set up again, started cold
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")
