"""Hard collision constraints: the linearised rows against finite differences of the
clearances they linearise, the QP's multipliers and slacks against its KKT conditions, the
forms against each other, the blocked spans, and the configs that ask for them."""

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

from wbmpc.control.constraints import (INACTIVE, BaseCollisionConstraint, CollisionConstraint,
                                       ConstraintSet)
from wbmpc.costs import BaseCollision, RelaxedBarrier, paper_costs
from wbmpc.errors import SolverUnavailableError
from wbmpc.evaluation.blocked import blocked_spans
from wbmpc.model.node_kinematics import NodeKinematics
from wbmpc.model.obstacles import Obstacle, Scene
from wbmpc.solvers import make_ocp, make_solver
from wbmpc.solvers.qp.transcription import CondensedTranscription, SparseTranscription
from wbmpc.tasks import trajectories

#: Separated pairs' distances are smooth: central differences agree to this [m per unit].
FD_TOLERANCE = 2e-5


def _scene_ocp(robot, midpoints=True):
    """The paper's OCP with a board just above the end effector and the base constraint."""
    q0 = robot.initial_configuration()
    tip = robot.end_effector_placement(q0).translation
    board = Obstacle("board", "box", (0.5, 0.6, 0.05), pin.SE3(np.eye(3), tip + [-0.2, -0.3, 0.12]))
    reference = trajectories.line(robot, [0.0, -0.5, 0.0], q0=q0, speed=0.05)
    items = [CollisionConstraint.for_scene(robot, Scene((board,)), margin=0.05, activation=0.4),
             CollisionConstraint.for_robot(robot, margin=0.02, activation=0.3),
             BaseCollisionConstraint(BaseCollision(0.0, robot.spec.base.footprint,
                                                   robot.spec.base.reach, RelaxedBarrier(1e-4)))]
    return make_ocp(robot, paper_costs(robot, reference), constraints=ConstraintSet(items, midpoints))


def _guess(ocp, rng, spread=0.3):
    robot = ocp.robot
    x0 = pin.integrate(robot.model, robot.initial_configuration(), rng.normal(0, 0.05, robot.nv))
    U = rng.normal(0, spread, (ocp.horizon_steps, ocp.nu))
    return x0, ocp.rollout(x0, U), U


def _clearance(robot, item, q, label):
    """The clearance [m] of the pair ``label`` at configuration q (None: not within reach)."""
    kin = NodeKinematics(robot, 1).compute(q[None], jacobians=True)
    node, h, _, labels = item.clearances(q[None], kin, gradients=False)
    found = [v for v, name in zip(h, labels) if name == label]
    return found[0] if found else None


def test_constraint_rows_match_finite_differences_of_the_clearances(mabi):
    """Every used row of the linearised constraints -- obstacle, self and base clearances at
    the nodes, and at the stages' midpoints through the half-step Jacobians -- against central
    differences of the clearance it linearises, along random tangent and input directions."""
    ocp = _scene_ocp(mabi)
    rng = np.random.default_rng(4)
    x0, X, U = _guess(ocp, rng)
    lq = ocp.linearize(X, U, x0)
    node_rows = ocp.constraints.node_rows
    used = np.argwhere(lq.c_low > -INACTIVE)
    kinds = {ocp.constraints.items[ocp.constraints.owner[m]].name for _, m in used}
    assert {"environment_collision", "base_collision"} <= kinds
    assert (used[:, 1] >= node_rows).any() and (used[:, 1] < node_rows).any()
    eps, errors, checked = 1e-6, [], 0
    half = 0.5 * ocp.dt
    for k, m in used[rng.permutation(len(used))[:60]]:
        item = ocp.constraints.items[ocp.constraints.owner[m]]
        label = lq.constraint_labels[k][m].removesuffix(" (midway)")
        v = rng.normal(0, 1, ocp.nx)
        w = rng.normal(0, 1, ocp.nu)

        def h(e):
            q = pin.integrate(mabi.model, X[k], e * v)
            if m >= node_rows:  # the midpoint of stage k
                q = ocp.model.step(q, U[k] + e * w, half)
            return _clearance(mabi, item, q, label)

        plus, minus = h(eps), h(-eps)
        if plus is None or minus is None:
            continue
        slope = lq.C[k, m] @ v + (lq.Cu[k, m] @ w if m >= node_rows else 0.0)
        assert -lq.c_low[k, m] == pytest.approx(h(0.0), abs=1e-12)
        errors.append(abs((plus - minus) / (2 * eps) - slope))
        checked += 1
    assert checked >= 20
    assert max(errors) < FD_TOLERANCE * max(1.0, np.abs(lq.C).max())


def _sparse_qp(ocp, lq):
    t = SparseTranscription(ocp.horizon_steps, ocp.nx, ocp.nu, False, lq.dq_lower.shape[1],
                            n_constraint_rows=lq.C.shape[1])
    return t, t.update(lq)


def test_sparse_qp_multipliers_and_slacks_satisfy_the_kkt_conditions(mabi):
    """Solve the sparse QP of a constrained linearisation with one row that no step can
    satisfy (its gradient zeroed, its right-hand side 5 cm): the KKT conditions hold at the
    solution (stationarity, primal and dual feasibility, complementarity), each slack is the
    shortfall of its row, and a row with a positive slack has the multiplier its penalty sets,
    ``l1 + l2 s``."""
    ocp = _scene_ocp(mabi)
    rng = np.random.default_rng(5)
    x0, X, U = _guess(ocp, rng, spread=0.1)
    lq = ocp.linearize(X, U, x0)
    k, m = np.argwhere(lq.c_low[:, :ocp.constraints.node_rows] > -INACTIVE)[0]
    lq.C[k, m], lq.Cu[k, m], lq.c_low[k, m] = 0.0, 0.0, 0.05  # 0 + s >= 0.05: s = 0.05
    t, qp = _sparse_qp(ocp, lq)
    solution = qpsolvers.solve_problem(qpsolvers.Problem(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b),
                                       solver="piqp", eps_abs=1e-10, eps_rel=1e-12)
    assert solution.found
    z, y, lam = solution.x, solution.y, solution.z
    stationarity = qp.P @ z + qp.q + qp.A.T @ y + qp.G.T @ lam
    assert np.abs(stationarity).max() < 1e-6
    assert np.abs(qp.A @ z - qp.b).max() < 1e-8
    assert (qp.G @ z - qp.h).max() < 1e-8
    assert lam.min() > -1e-8
    assert np.abs(lam * (qp.G @ z - qp.h)).max() < 1e-6
    s = t.slacks(z)
    dX, dU = t.unpack(z)
    shortfall = lq.c_low[k, m] - lq.C[k, m] @ dX[k] - (lq.Cu[k, m] @ dU[k] if k < ocp.horizon_steps else 0)
    assert s[k, m] == pytest.approx(shortfall, abs=1e-7) == pytest.approx(0.05, abs=1e-7)
    # the row's multiplier: its G row is the m-th constraint row of stage k
    row = 2 * t._g_selection + k * lq.C.shape[1] + m
    assert lam[row] == pytest.approx(lq.slack_l1[m] + lq.slack_l2[m] * s[k, m], rel=1e-6)
    assert s.min() > -1e-9


def test_condensed_and_sparse_forms_agree_with_constraints(mabi):
    ocp = _scene_ocp(mabi)
    rng = np.random.default_rng(6)
    x0, X, U = _guess(ocp, rng)
    lq = ocp.linearize(X, U, x0)
    sparse, qp = _sparse_qp(ocp, lq)
    a = qpsolvers.solve_problem(qpsolvers.Problem(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b),
                                solver="piqp", eps_abs=1e-10, eps_rel=1e-12)
    condensed = CondensedTranscription(ocp.horizon_steps, ocp.nx, ocp.nu, False,
                                       lq.dq_lower.shape[1], lq.C.shape[1])
    cq = condensed.update(lq)
    b = qpsolvers.solve_problem(qpsolvers.Problem(cq.P, cq.q, cq.G, cq.h), solver="proxqp",
                                eps_abs=1e-10, eps_rel=0.0)
    assert a.found and b.found
    dX_a, dU_a = sparse.unpack(a.x)
    dX_b, dU_b = condensed.unpack(b.x)
    assert np.abs(dU_a - dU_b).max() < 1e-6
    assert np.abs(dX_a - dX_b).max() < 1e-6
    assert np.abs(sparse.slacks(a.x) - condensed.slacks(b.x)).max() < 1e-6


def test_a_constrained_mpc_update_keeps_the_linearised_clearances(mabi):
    """One MPC solve with a QP backend: every used row holds at the plan's steps (no slack is
    needed from a feasible start), and the plan says how many rows bind and which."""
    ocp = _scene_ocp(mabi)
    rng = np.random.default_rng(7)
    x0, X, U = _guess(ocp, rng, spread=0.05)
    solver = make_solver("piqp-native", ocp)
    plan = solver.solve(x0, X, U)
    assert plan.ok
    assert plan.max_slack < 1e-6
    assert solver.diagnostics.active_constraints == plan.active_constraints
    if plan.active_constraints:
        assert plan.binding_constraint


def test_built_in_solvers_refuse_hard_constraints_naming_those_that_can(mabi):
    ocp = _scene_ocp(mabi)
    for name in ("riccati", "slq"):
        with pytest.raises(SolverUnavailableError, match="proxqp"):
            make_solver(name, ocp)


def test_blocked_spans_name_the_pair_that_held_them():
    times = np.arange(0.0, 10.0, 0.05)
    errors = np.where((times > 3.0) & (times < 5.0), 0.05, 0.001)
    updates = np.arange(0.0, 10.0, 0.01)
    active = ((updates > 2.5) & (updates < 5.2)).astype(float)
    binding = ["FOREARM_0 / board" if a else "" for a in active]
    spans = blocked_spans(times, errors, updates, active, binding, tolerance=0.01)
    assert len(spans) == 1
    assert spans[0].start_s == pytest.approx(3.05) and spans[0].end_s == pytest.approx(4.95)
    assert spans[0].by == "FOREARM_0 / board"
    # the same errors with no constraint active: not blocked (a tracking error, not a block)
    assert blocked_spans(times, errors, updates, np.zeros_like(updates), [""] * len(updates)) == []


def test_hpipm_general_soft_constraints_agree_with_the_sparse_form(mabi):
    """HPIPM's stage-wise form (general constraints, all soft, the upper side masked off) and
    the sparse form through piqp solve the same constrained LQ: the same steps and slacks,
    also with a row no step can satisfy (its slack the shortfall, 0.05 m), cold and then
    hot-started from the first solve's multipliers."""
    from wbmpc.solvers.qp import HpipmBackend, QPSettings
    from wbmpc.solvers.qp.transcription import StagewiseTranscription

    ocp = _scene_ocp(mabi)
    rng = np.random.default_rng(8)
    x0, X, U = _guess(ocp, rng, spread=0.05)
    lq = ocp.linearize(X, U, x0).copy()
    N, M = ocp.horizon_steps, lq.C.shape[1]
    backend = HpipmBackend(QPSettings())
    backend.configure(N, ocp.nx, ocp.nu)
    stagewise = StagewiseTranscription(N, ocp.nx, ocp.nu, False, lq.dq_lower.shape[1], M)
    k, m = np.argwhere(lq.c_low[:, :ocp.constraints.node_rows] > -INACTIVE)[0]
    for forced in (False, True):
        if forced:
            lq.C[k, m], lq.Cu[k, m], lq.c_low[k, m] = 0.0, 0.0, 0.05
        sparse, qp = _sparse_qp(ocp, lq)
        reference = qpsolvers.solve_problem(qpsolvers.Problem(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b),
                                            solver="piqp", eps_abs=1e-10, eps_rel=1e-12)
        result = backend.solve(stagewise.update(lq))
        assert reference.found and result.ok, result.message
        assert np.abs(result.x[:sparse.n] - reference.x[:sparse.n]).max() < 1e-4
        slacks = stagewise.slacks(result.x)
        assert np.abs(slacks - sparse.slacks(reference.x)).max() < 1e-6
        assert slacks[k, m] == pytest.approx(0.05 if forced else 0.0, abs=1e-6)


def test_compiled_gains_with_active_state_rows_equal_the_reference(mabi):
    """The policy's gains with active constraint rows as equalities: the compiled kernel's
    SVD path against numpy's, with rows alone and with rows beside input bounds."""
    from wbmpc.solvers.active_set import _compiled_active_set_gains, active_set_gains
    from wbmpc.solvers.riccati import RiccatiSolver

    ocp = _scene_ocp(mabi)
    rng = np.random.default_rng(9)
    x0, X, U = _guess(ocp, rng)
    lq = ocp.linearize(X, U, x0)
    N, nx, nu = ocp.horizon_steps, ocp.nx, ocp.nu
    riccati = RiccatiSolver(N, nx, nu)
    riccati.backward(lq)
    joints = np.zeros((N, lq.dq_lower.shape[1]), dtype=bool)
    rows = {k: rng.normal(0, 1, (int(rng.integers(1, 4)), nx)) for k in (2, 7, 15)}
    for inputs in (np.zeros((N, nu), dtype=bool), rng.random((N, nu)) < 0.2):
        fast = _compiled_active_set_gains(lq, riccati.P, riccati.K, inputs, joints, state_rows=rows)
        reference = active_set_gains(lq, riccati.P, riccati.K, inputs, joints, state_rows=rows)
        assert np.abs(fast - reference).max() < 1e-8 * max(1.0, np.abs(reference).max())
        assert np.abs(fast - riccati.K).max() > 1e-3  # the rows change the gains
        # a row held as an equality: its first-order change along the closed loop is zero
        k, c = 7, rows[7]
        x = rng.normal(0, 1, nx)
        assert np.abs(c @ (lq.A[k] + lq.B[k] @ fast[k]) @ x).max() < 1e-8 * np.abs(c).max() * np.abs(x).max() * 1e3


def test_a_hard_config_with_a_built_in_solver_is_exit_2_naming_those_that_can(tmp_path):
    from click.testing import CliRunner

    from wbmpc.cli import main
    from wbmpc.resources import configs_dir

    result = CliRunner().invoke(main, ["evaluate", str(configs_dir() / "obstacles_hard.yaml"),
                                       "--solver", "riccati", "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "cannot enforce hard collision constraints" in result.output
    assert "hpipm" in result.output and "piqp-native" in result.output
    assert not (tmp_path / "out").exists()
