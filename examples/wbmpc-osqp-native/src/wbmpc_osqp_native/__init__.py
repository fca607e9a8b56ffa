"""OSQP through its own API as a wbmpc QP backend (an example plugin).

wbmpc's QP backend interface (:class:`wbmpc.QPBackend`): the backend says
which transcription it wants (``form``, ``upper_triangular_cost``, ``bounds_as_box``), takes
the QP (``min 1/2 x^T P x + q^T x  s.t.  A x = b, G x <= h``), refreshed in place every MPC
update with the same sparsity pattern, and returns a ``QPResult``: the solution, a status,
the backend call's wall time, and where it has them its iterations and multipliers. It never
raises for a failed solve.

OSQP's form is ``l <= C x <= u``; here ``C = [A; G]`` with ``l = [b; -inf]``,
``u = [b; h]``. Its P is the upper triangle (``upper_triangular_cost``), which is what OSQP
reads, and both matrices keep their pattern, so each update passes only new values.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as spa

from wbmpc import QPBackend, QPResult, QPSettings

__all__ = ["OsqpNativeBackend"]


class OsqpNativeBackend(QPBackend):
    """OSQP (ADMM), set up once, updated in place and warm-started each MPC update."""

    name = "osqp-native"
    form = "sparse"
    upper_triangular_cost = True
    bounds_as_box = False
    description = "OSQP via its own API, set up once, updated and warm-started in place (example plugin)"

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._solver = None

    def _stack(self, qp):
        """``C = [A; G]`` and the map from ``(A.data, G.data)`` to ``C.data``."""
        blocks = [qp.A] + ([qp.G] if qp.G is not None else [])
        sizes = [M.nnz for M in blocks]
        marked = [spa.csc_matrix((np.arange(1, M.nnz + 1, dtype=float) + sum(sizes[:i]),
                                  M.indices, M.indptr), shape=M.shape)
                  for i, M in enumerate(blocks)]
        C = spa.vstack(marked, format="csc")
        C.sort_indices()
        self._order = C.data.astype(np.int64) - 1
        return C

    def _values(self, qp) -> np.ndarray:
        data = np.concatenate([qp.A.data] + ([qp.G.data] if qp.G is not None else []))
        return data[self._order]

    def solve(self, qp) -> QPResult:
        import osqp

        tic = time.perf_counter()
        try:
            m_in = 0 if qp.G is None else qp.G.shape[0]
            lower = np.concatenate([qp.b, np.full(m_in, -np.inf)])
            upper = np.concatenate([qp.b, qp.h if qp.G is not None else np.zeros(0)])
            if self._solver is None:
                C = self._stack(qp)
                C.data[:] = self._values(qp)
                self._solver = osqp.OSQP()
                eps = max(self.settings.eps_abs, 1e-10)
                self._solver.setup(qp.P, qp.q, C, lower, upper, eps_abs=eps, eps_rel=0.0,
                                   polishing=True, verbose=False, warm_starting=True,
                                   max_iter=self.settings.max_iter or 20000)
            else:
                self._solver.update(q=qp.q, l=lower, u=upper, Px=qp.P.data, Ax=self._values(qp))
            result = self._solver.solve(raise_error=False)
            found = result.info.status_val in (1, 2)  # solved, solved inaccurate
            m_eq = qp.A.shape[0]
            y = None if result.y is None else np.asarray(result.y)
            return self.finish(result.x, found, tic, str(result.info.status),
                                iterations=int(result.info.iter),
                                y=None if y is None else y[:m_eq],
                                z=None if y is None or qp.G is None else np.maximum(y[m_eq:], 0.0))
        except Exception as err:  # noqa: BLE001 - the adapter boundary: a failed solve is data
            self._solver = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")
