"""proxsuite's sparse ProxQP through its own API: set up once, updated in place, warm-started."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as spa

from .backend import QPBackend, QPResult, QPSettings
from .settings import backend_settings
from .transcription import QPData

__all__ = ["ProxqpNativeBackend"]

class ProxqpNativeBackend(QPBackend):
    """proxsuite's sparse ProxQP, set up once and then updated in place each solve.

    Keeps the factorisation's symbolic structure and the preconditioner between solves and
    warm-starts from the previous result's multipliers (primal: the zero step, see
    :class:`QpsolversBackend`). Box limits go to ``C x <= u`` rows as built by the transcription.
    """

    name = "proxqp-native"
    form = "sparse"

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._qp = None
        self._y = self._z = None

    def _setup(self, qp: QPData):
        from proxsuite import proxqp

        n_eq = 0 if qp.A is None else qp.A.shape[0]
        n_in = 0 if qp.G is None else qp.G.shape[0]
        solver = proxqp.sparse.QP(qp.n, n_eq, n_in)
        for key, value in backend_settings("proxqp", self.settings).items():
            setattr(solver.settings, key, value)
        solver.settings.initial_guess = proxqp.InitialGuess.WARM_START
        solver.settings.verbose = False
        C = qp.G if qp.G is not None else spa.csc_matrix((0, qp.n))
        lower = np.full(n_in, -1e20)
        solver.init(qp.P, qp.q, qp.A, qp.b, C, lower, qp.h if qp.h is not None else np.zeros(0))
        self._lower = lower
        self._qp = solver
        self._C = C

    def solve(self, qp: QPData) -> QPResult:
        from proxsuite import proxqp

        tic = time.perf_counter()
        try:
            if self._qp is None:
                self._setup(qp)
            else:
                self._qp.update(qp.P, qp.q, qp.A, qp.b, self._C, self._lower,
                                qp.h if qp.h is not None else np.zeros(0), False)
            solver = self._qp
            x0 = np.zeros(qp.n)
            solver.solve(x0, self._y, self._z)
            status = solver.results.info.status
            found = status == proxqp.QPSolverOutput.PROXQP_SOLVED
            if found:
                self._y = np.array(solver.results.y)
                self._z = np.array(solver.results.z)
            else:
                self._y = self._z = None
            return self.finish(np.array(solver.results.x), found, tic, str(status),
                                iterations=int(solver.results.info.iter),
                                y=self._y, z=None if self._z is None else np.maximum(self._z, 0.0))
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._qp = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")
