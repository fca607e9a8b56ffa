"""HPIPM through CasADi's ``conic`` interface, the OCP structure given."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as spa

from .backend import QPBackend, QPResult, QPSettings
from .settings import backend_settings
from .transcription import QPData

__all__ = ["HpipmCasadiBackend"]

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
    #: CasADi's conic interface is given the OCP structure without the constraint slacks.
    state_constraints = False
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
            return self.finish(outputs["x"].copy(), found, tic, str(stats.get("return_status", "")),
                                iterations=int(stats.get("iter_count", 0)), y=y,
                                z_box=z_box if qp.lb is not None else None)
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._solver = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")
