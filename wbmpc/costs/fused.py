"""The built-in cost terms of a :class:`~wbmpc.costs.CostSum`, with their derivatives, in one
compiled call.

An MPC update evaluates every term at every node. Called one by one, each term's kernel costs
more in numba's argument handling (about 0.5 us per array argument) than in its arithmetic at
N = 20. :class:`FusedCosts` packs the built-in terms' parameters once into a small table, a
*program*, and :func:`fused_costs_kernel` runs it: per row, the term's own kernel (the same
function its ``evaluate_compiled`` calls), into a scratch row, then added to the per-node (or
per-stage) sum in the order of the terms, exactly as :meth:`CostSum.evaluate_state` adds them.
The results are bit for bit those of the term-by-term path (a test holds them together).

Which terms: :class:`~wbmpc.costs.EndEffectorTracking` (at most one per program: its
reference is sampled before the call), :class:`~wbmpc.costs.JointPositionLimits`,
:class:`~wbmpc.costs.BaseCollision`, :class:`~wbmpc.costs.InputRegularization` and
:class:`~wbmpc.costs.InputLimits`. The program covers the longest *prefix* of the state terms
(and of the input terms) made of these; the terms after it (obstacles, self-collision, a
user's own term) are evaluated afterwards by :meth:`FusedCosts.evaluate`, one by one, so the
order of the additions is unchanged.

A term's parameters are read when the program is built (the first compiled linearisation):
the terms are not meant to change after they were added to the sum.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from .barrier import NO_ARRAY_1, NO_ARRAY_2
from .base_collision import BaseCollision, _base_collision_kernel
from .end_effector_tracking import EndEffectorTracking, _tracking_kernel
from .input_regularization import InputRegularization, _quadratic_kernel
from .joint_limits import InputLimits, JointPositionLimits, _box_barrier_kernel

__all__ = ["FusedCosts", "fused_costs_kernel"]

# opcodes of a program row (column 0 of ``program``)
TRACKING, JOINT_BOX, BASE_COLLISION, QUADRATIC, INPUT_BOX = 0, 1, 2, 3, 4
_FLOATS = 9  # widest float row (base collision)


@kernel
def fused_costs_kernel(X, U, ee_position, ee_rotation, J_local, J_position, base_position,
                       base_rotation, p_ref, R_ref, program, floats, vectors, derivatives, q, Q,
                       r, R, node_values, stage_values, scratch):
    """Run ``program``: ``(T, 4)`` int rows ``(opcode, n, first, offset)`` with their scalars in
    ``floats (T, 9)`` and vectors in ``vectors (T, 2, W)``. State rows add into
    ``node_values (K,)`` and, with ``derivatives``, into ``q (K, nx)``, ``Q (K, nx, nx)``; input
    rows into ``stage_values (N,)``, ``r (N, nu)``, ``R (N, nu, nu)``. All of them are zeroed
    first (without ``derivatives`` q, Q, r, R are not used: empty arrays do). ``scratch (K,)``:
    one term's values. Row layouts (n: vector length; first, offset: the columns of X resp. of
    the tangent):

    - TRACKING: floats (weight, position_scale, orientation_scale); p_ref (K, 3), R_ref (K, 3, 3)
    - JOINT_BOX: floats (weight, delta, log delta); vectors (lower, upper); n, first, offset
    - BASE_COLLISION: floats (weight, a, b, reach, sigma, eps, kappa, delta, log delta); n = n_arm
    - QUADRATIC: vectors[0] = weight * diagonal
    - INPUT_BOX: floats (weight, delta, log delta); vectors (lower, upper)
    """
    K, N = node_values.shape[0], stage_values.shape[0]
    for k in range(K):
        node_values[k] = 0.0
    for k in range(N):
        stage_values[k] = 0.0
    if derivatives:
        for a in (q, r):
            for k in range(a.shape[0]):
                for i in range(a.shape[1]):
                    a[k, i] = 0.0
        for H in (Q, R):
            for k in range(H.shape[0]):
                for i in range(H.shape[1]):
                    for j in range(H.shape[2]):
                        H[k, i, j] = 0.0
    for t in range(program.shape[0]):
        op, n, first, offset = program[t, 0], program[t, 1], program[t, 2], program[t, 3]
        f = floats[t]
        if op == TRACKING:
            _tracking_kernel(K, ee_position, ee_rotation, J_local, J_position, p_ref, R_ref,
                             f[0], f[1], f[2], derivatives, q, Q, scratch)
        elif op == JOINT_BOX:
            _box_barrier_kernel(X, first, K, vectors[t, 0, :n], vectors[t, 1, :n], f[1], f[2],
                                f[0], derivatives, q, Q, offset, scratch)
        elif op == BASE_COLLISION:
            _base_collision_kernel(K, n, ee_position, base_position, base_rotation, J_position,
                                   f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[0],
                                   derivatives, q, Q, scratch)
        elif op == QUADRATIC:
            _quadratic_kernel(U, vectors[t, 0, :n], derivatives, r, R, scratch)
        else:  # INPUT_BOX
            # first and offset are the row's (0), not literals: one specialisation of the kernel
            _box_barrier_kernel(U, first, N, vectors[t, 0, :n], vectors[t, 1, :n], f[1], f[2],
                                f[0], derivatives, r, R, offset, scratch)
        if op <= BASE_COLLISION:
            for k in range(K):
                node_values[k] += scratch[k]
        else:
            for k in range(N):
                stage_values[k] += scratch[k]


def _row(term, nq: int, nv: int):
    """``(opcode, n, first, offset, floats, vectors)`` of a built-in term, None for any other."""
    if type(term) is EndEffectorTracking:
        return TRACKING, 0, 0, 0, (term.weight, term.position_scale, term.orientation_scale), ()
    if type(term) is JointPositionLimits:
        b = term.barrier
        return (JOINT_BOX, term.n, nq - term.n, nv - term.n, (term.weight, b.delta, b._log_delta),
                (term.lower, term.upper))
    if type(term) is BaseCollision:
        (a, b_), (eps, kappa), B = term.half_extents, term.smoothing, term.barrier
        return (BASE_COLLISION, nq - 7, 0, 0,
                (term.weight, a, b_, term.reach, term.sigma, eps, kappa, B.delta, B._log_delta), ())
    if type(term) is InputRegularization:
        return QUADRATIC, len(term.diagonal), 0, 0, (), (term.weight * term.diagonal,)
    if type(term) is InputLimits:
        b = term.barrier
        return (INPUT_BOX, len(term.lower), 0, 0, (term.weight, b.delta, b._log_delta),
                (term.lower, term.upper))
    return None


class FusedCosts:
    """The compiled evaluation of a cost sum's terms with their derivatives (see the module
    docstring): the program of the built-in prefix, and the terms after it.

    Attributes:
        state_terms, input_terms: The terms the program covers, in order.
        other_state_terms, other_input_terms: The terms after them (evaluated one by one).
        program, floats, vectors: The program's table (see :func:`fused_costs_kernel`).
        scratch: (n_nodes,) work array of the kernel.
    """

    def __init__(self, state_terms, input_terms, nq: int, nv: int, n_nodes: int):
        rows = []
        self.state_terms, self.other_state_terms = [], list(state_terms)
        tracking = None
        for term in state_terms:
            row = _row(term, nq, nv)
            if row is None or (row[0] == TRACKING and tracking is not None):
                break
            if row[0] == TRACKING:
                tracking = term
            rows.append(row)
            self.state_terms.append(self.other_state_terms.pop(0))
        self.input_terms, self.other_input_terms = [], list(input_terms)
        for term in input_terms:
            row = _row(term, nq, nv)
            if row is None:
                break
            rows.append(row)
            self.input_terms.append(self.other_input_terms.pop(0))
        self.tracking = tracking
        width = max([len(v) for row in rows for v in row[5]] + [1])
        T = len(rows)
        self.program = np.zeros((T, 4), dtype=np.int64)
        self.floats = np.zeros((T, _FLOATS))
        self.vectors = np.zeros((T, 2, width))
        for t, (op, n, first, offset, floats, vectors) in enumerate(rows):
            self.program[t] = op, n, first, offset
            self.floats[t, :len(floats)] = floats
            for i, v in enumerate(vectors):
                self.vectors[t, i, :len(v)] = v
        self.scratch = np.empty(max(n_nodes, 1))
        self._reference = (np.zeros((n_nodes, 3)), np.zeros((n_nodes, 3, 3)))  # p_ref, R_ref

    def evaluate(self, X, U, kin, times, q, Q, r, R, node_values, stage_values) -> None:
        """Zero ``q, Q, r, R`` and fill them, and the per-node and per-stage values, with every
        term's contribution (the program's, then the other terms' one by one)."""
        self._run(X, U, kin, times, True, q, Q, r, R, node_values, stage_values)
        self.add_others(X, U, kin, times, q, Q, r, R, node_values, stage_values)

    def add_others(self, X, U, kin, times, q, Q, r, R, node_values, stage_values) -> None:
        """Add the terms after the program (values and derivatives), one by one in order."""
        for term in self.other_state_terms:
            node_values += term.evaluate_compiled(X, kin, times, q, Q)
        for term in self.other_input_terms:
            stage_values += term.evaluate_compiled(U, r, R)

    def values(self, X, U, kin, times, node_values, stage_values) -> None:
        """The per-node and per-stage values alone (``kin`` without Jacobians will do)."""
        self._run(X, U, kin, times, False, NO_ARRAY_1, NO_ARRAY_2, NO_ARRAY_1, NO_ARRAY_2,
                  node_values, stage_values)
        for term in self.other_state_terms:
            node_values += term.evaluate_compiled(X, kin, times)
        for term in self.other_input_terms:
            stage_values += term.evaluate_compiled(U)

    def reference_samples(self, times):
        """The tracking term's reference (positions (K, 3), rotations (K, 3, 3)) at ``times``
        (K = n_nodes), zeros without one; the arrays are the program's, refreshed per call."""
        if self.tracking is not None:
            if len(times) != len(self.scratch):
                return self.tracking.reference.sample_compiled(times)
            self.tracking.reference.sample_into(times, *self._reference)
        return self._reference

    def _run(self, X, U, kin, times, derivatives, q, Q, r, R, node_values, stage_values):
        p_ref, R_ref = self.reference_samples(times)
        fused_costs_kernel(X, U, kin.ee_position, kin.ee_rotation, kin.ee_jacobian_local,
                           kin.ee_position_jacobian, kin.base_position, kin.base_rotation,
                           p_ref, R_ref, self.program, self.floats, self.vectors, derivatives,
                           q, Q, r, R, node_values, stage_values, self.scratch)
