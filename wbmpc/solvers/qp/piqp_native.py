"""piqp's sparse interior-point solver through its own API (its general sparse LDLT and its
multistage KKT solver): set up once, updated in place."""

from __future__ import annotations

import time

import numpy as np

from .backend import QPBackend, QPResult, QPSettings
from .settings import backend_settings
from .transcription import QPData

__all__ = ["PiqpNativeBackend", "PiqpMultistageBackend"]

class PiqpNativeBackend(QPBackend):
    """piqp's sparse interior-point solver, set up once and updated in place each solve.

    ``update`` keeps the symbolic factorisation of the KKT system (same pattern); the cost is
    passed as its upper triangle, which is what piqp reads. Hard bounds go to its native box
    ``x_l <= x <= x_u`` (infinite entries for free variables).
    """

    name = "piqp-native"
    form = "sparse"
    upper_triangular_cost = True
    bounds_as_box = True
    #: piqp's KKT solver by its ``piqp.KKTSolver`` name (None: piqp's default, sparse LDLT).
    kkt_solver: str | None = None

    def __init__(self, settings: QPSettings = QPSettings()):
        super().__init__(settings)
        self._solver = None

    def solve(self, qp: QPData) -> QPResult:
        import piqp

        tic = time.perf_counter()
        try:
            if self._solver is None:
                solver = piqp.SparseSolver()
                for key, value in backend_settings("piqp", self.settings).items():
                    setattr(solver.settings, key, value)
                solver.settings.verbose = False
                if self.kkt_solver is not None:
                    solver.settings.kkt_solver = getattr(piqp.KKTSolver, self.kkt_solver)
                solver.setup(qp.P, qp.q, qp.A, qp.b, qp.G, None, qp.h, qp.lb, qp.ub)
                self._solver = solver
            else:
                self._solver.update(P=qp.P, c=qp.q, A=qp.A, b=qp.b, G=qp.G, h_u=qp.h,
                                    x_l=qp.lb, x_u=qp.ub)
            status = self._solver.solve()
            found = status == piqp.PIQP_SOLVED
            result = self._solver.result
            return self.finish(np.array(result.x), found, tic, str(status),
                                iterations=int(result.info.iter), y=np.array(result.y),
                                z=None if qp.G is None else np.array(result.z_u),
                                z_box=None if qp.lb is None else np.array(result.z_bu) - np.array(result.z_bl))
        except Exception as err:  # noqa: BLE001 - adapter boundary
            self._solver = None
            return QPResult(None, "qp_error", time.perf_counter() - tic, f"{type(err).__name__}: {err}")


class PiqpMultistageBackend(PiqpNativeBackend):
    """:class:`PiqpNativeBackend` with piqp's ``sparse_multistage`` KKT solver: it finds the
    stage structure of the multiple-shooting QP (block-banded KKT) and factorises it stage by
    stage, as a Riccati recursion does, instead of with a general sparse LDLT."""

    name = "piqp-multistage"
    kkt_solver = "sparse_multistage"
