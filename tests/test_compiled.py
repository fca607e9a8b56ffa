"""The compiled kernels against the reference implementation (numpy and pinocchio).

Random problems for every bundled robot; the compiled path must agree to 1e-10 (relative to the
size of each quantity) in everything the MPC computes: the Lie-group operations, the node
kinematics, the LQ subproblem (A, B, c, Q, q, R, r, S, dx0, cost), the Riccati gains and steps,
the warm-start shift, the affine policy, the plant step, the SLQ rollout and a closed loop.
"""

import numpy as np
import pinocchio as pin
import pytest

from wbmpc.control import OptimalControlProblem
from wbmpc.costs import CostSum, EndEffectorTracking, StateCost
from wbmpc.errors import NoSolutionError
from wbmpc.evaluation import ExperimentConfig
from wbmpc.evaluation.builders import build_costs, build_reference
from wbmpc.evaluation.trial import run_trial
from wbmpc.model import KinematicModel, NodeKinematics, load_robot
from wbmpc.model import lie_kernels as lk
from wbmpc.resources import bundled_robot_names
from wbmpc.solvers import RiccatiSolver, SLQSolver, SolverSettings, make_solver
from wbmpc.tasks import CircleSegment, GoalSegment, LineSegment, Trajectory

from helpers import random_configuration

TOL = 1e-10
ROBOTS = bundled_robot_names()


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max(initial=0.0)) / max(1.0, float(np.abs(b).max(initial=0.0)))


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def _config(robot):
    return ExperimentConfig.model_validate({
        "name": "compiled", "robot": robot.spec.name, "weights": {"input": [1.0] * robot.nu},
        "trajectories": [
            {"name": "line", "line": {"start": [0, 0.3, 0], "end": [0, -0.3, 0.1], "speed": 0.1}},
            {"name": "circle", "circle": {"center": [0, 0, 0], "radius": 0.2}}]})


def test_lie_group_operations_match_pinocchio(robot):
    rng = np.random.default_rng(0)
    model, nv = robot.model, robot.nv
    for i in range(300):
        q0 = random_configuration(robot, rng)
        v = rng.normal(size=nv) * rng.choice([1e-9, 1e-4, 1e-2, 0.5])
        out = np.empty(robot.nq)
        lk.config_integrate(q0, v, out)
        assert _rel(out, pin.integrate(model, q0, v)) < TOL
        q1 = pin.integrate(model, q0, v) if i % 2 else random_configuration(robot, rng)
        d = np.empty(nv)
        lk.config_difference(q0, q1, d)
        assert _rel(d, pin.difference(model, q0, q1)) < TOL
        jq, jv, jd = (np.empty((nv, nv)) for _ in range(3))
        lk.config_dintegrate(v, jq, jv)
        assert _rel(jq, pin.dIntegrate(model, q0, v, pin.ArgumentPosition.ARG0)) < TOL
        assert _rel(jv, pin.dIntegrate(model, q0, v, pin.ArgumentPosition.ARG1)) < TOL
        lk.config_ddifference_q1(q0, q1, jd)
        assert _rel(jd, pin.dDifference(model, q0, q1, pin.ArgumentPosition.ARG1)) < 1e-9
        u = rng.uniform()
        lk.config_interpolate(q0, q1, u, out, np.empty(nv))
        assert _rel(out, pin.interpolate(model, q0, q1, u)) < TOL


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 0.3, 2.0, np.pi - 1e-4, np.pi - 1e-9])
def test_log3_and_jlog3_match_pinocchio_down_to_zero_and_up_to_pi(angle):
    rng = np.random.default_rng(1)
    for _ in range(20):
        axis = rng.normal(size=3)
        R = pin.exp3(axis / np.linalg.norm(axis) * angle)
        w = np.empty(3)
        theta = lk.log3(R, w)
        np.testing.assert_allclose(w, pin.log3(R), atol=1e-12)
        J = np.empty((3, 3))
        lk.jlog3(theta, w, J)
        np.testing.assert_allclose(J, pin.Jlog3(R), atol=1e-9, rtol=1e-9)


def test_node_kinematics_match_pinocchio(robot):
    rng = np.random.default_rng(2)
    Q = np.array([random_configuration(robot, rng) for _ in range(30)])
    reference = NodeKinematics(robot, 30).compute(Q)
    compiled = NodeKinematics(robot, 30, compiled=True).compute(Q)
    for name in ("ee_position", "ee_rotation", "base_position", "base_rotation",
                 "ee_jacobian_local", "ee_position_jacobian"):
        assert _rel(getattr(compiled, name), getattr(reference, name)) < TOL, name
    with pytest.raises(ValueError, match="configurations for 30 nodes"):
        NodeKinematics(robot, 30, compiled=True).compute(Q[:20])


def test_compiled_reference_sampling_matches_the_python_sampler():
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    segments = [LineSegment([0, 0, 0], [0.2, 0.1, 0], R, profile="min_jerk", duration=1.5),
                LineSegment([0.2, 0.1, 0], [0.2, 0.1, 0], R, profile="min_jerk", duration=0.5),
                LineSegment([0.2, 0.1, 0], [0.2, -0.5, 0.3], R, speed=0.1, ramp_time=1.0, run_up=True),
                CircleSegment([0.1, 0.0, 0.2], 0.2, [0, 1, 0], [0, 0, 1], R, speed=0.2, ramp_time=0.5)]
    trajectory = Trajectory(segments, t_start=0.3)
    times = np.linspace(-1.0, trajectory.t_end + 1.0, 2001)
    p_ref, R_ref = trajectory.sample(times)
    p, Rs = trajectory.sample_compiled(times)
    np.testing.assert_allclose(p, p_ref, atol=1e-13)
    np.testing.assert_allclose(Rs, R_ref, atol=0)


def test_compiled_goal_sampling_matches_the_python_sampler():
    """Goals (a jump, ramps the short and the long way round, a 4e-4 rad turn, where both
    scipy and pinocchio's exponential take their small-angle series) sampled by the kernel as
    by scipy's rotations."""
    R0 = pin.exp3(np.array([0.1, -0.2, 0.3]))
    Rg = R0 @ pin.exp3(np.array([0.0, 0.4, -1.2]))
    tiny = R0 @ pin.exp3(np.array([2e-4, -3e-4, 1e-4]))
    segments = [GoalSegment([0, 0, 0], R0, [0.3, -0.2, 0.1], Rg, 4.0, "ramp", 2.5, label="short"),
                GoalSegment([0.3, -0.2, 0.1], Rg, [0.3, -0.2, 0.4], R0, 3.0, "ramp", 3.0,
                            turn_axis=[0, 0, -1]),
                GoalSegment([0.3, -0.2, 0.4], R0, [0.1, 0.1, 0.4], tiny, 2.0, "ramp", 1.5),
                GoalSegment([0.1, 0.1, 0.4], tiny, [0.0, 0.1, 0.4], Rg, 1.0),  # a jump
                LineSegment([0.0, 0.1, 0.4], [0.0, 0.1, 0.4], Rg, profile="min_jerk", duration=0.5)]
    trajectory = Trajectory(segments, t_start=0.2)
    assert trajectory._table is not None
    times = np.linspace(-1.0, trajectory.t_end + 1.0, 3001)
    p_ref, R_ref = trajectory.sample(times)
    p, Rs = trajectory.sample_compiled(times)
    np.testing.assert_allclose(p, p_ref, atol=1e-14)
    np.testing.assert_allclose(Rs, R_ref, atol=1e-14)
    positions, rotations = np.empty((len(times), 3)), np.empty((len(times), 3, 3))
    trajectory.sample_into(times, positions, rotations)
    np.testing.assert_array_equal(positions, p)
    np.testing.assert_array_equal(rotations, Rs)


@pytest.mark.parametrize("twist_frame", ["world", "base"])
def test_the_lq_subproblem_gains_and_steps_match_the_reference(robot, twist_frame):
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    rng = np.random.default_rng(3)
    for trajectory in cfg.trajectories:
        reference = build_reference(trajectory, robot, x0)
        ocps = [OptimalControlProblem(KinematicModel(robot, twist_frame, compiled=c),
                                      build_costs(cfg, robot, reference), 20, 0.1, 50.0,
                                      reference_evaluation=mixed)
                for c, mixed in ((False, False), (True, False), (True, True))]
        for _ in range(4):
            X = np.array([random_configuration(robot, rng) for _ in range(21)])
            U = rng.normal(size=(20, robot.nu)) * 0.3
            x_start = random_configuration(robot, rng)
            t0 = rng.uniform(0, reference.t_end)
            lqs = []
            for ocp in ocps:
                ocp.set_time(t0)
                lqs.append(ocp.linearize(X, U, x_start).copy())
            ref, fast, mixed = lqs  # mixed: compiled solvers, the OCP evaluated by reference
            for name in ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0"):
                assert _rel(getattr(fast, name), getattr(ref, name)) < TOL, name
                assert _rel(getattr(mixed, name), getattr(ref, name)) < TOL, name
            assert _rel(fast.cost, ref.cost) < TOL and _rel(fast.defect_norm, ref.defect_norm) < TOL
            assert _rel(mixed.cost, ref.cost) < TOL
            assert _rel(ocps[1].cost(X, U), ocps[0].cost(X, U)) < TOL
            assert _rel(ocps[2].cost(X, U), ocps[0].cost(X, U)) < TOL
            assert _rel(ocps[1].defects(X, U), ocps[0].defects(X, U)) < TOL
            assert _rel(ocps[1].rollout(x_start, U), ocps[0].rollout(x_start, U)) < TOL
            solutions = [RiccatiSolver(20, robot.nv, robot.nu, compiled=c).solve(lq)
                         for c, lq in ((False, ref), (True, fast))]
            for name in ("dX", "dU", "K", "k"):
                assert _rel(getattr(solutions[1], name), getattr(solutions[0], name)) < TOL, name


def test_the_dense_riccati_kernel_solves_any_lq(robot):
    """An LQ without the whole-body block structure (random A, B, S) takes the dense kernel."""
    rng = np.random.default_rng(4)
    cfg = _config(robot)
    reference = build_reference(cfg.trajectories[0], robot, robot.initial_configuration())
    ocp = OptimalControlProblem(KinematicModel(robot), build_costs(cfg, robot, reference), 10, 0.1)
    X = np.array([random_configuration(robot, rng) for _ in range(11)])
    lq = ocp.linearize(X, rng.normal(size=(10, robot.nu)) * 0.1, X[0]).copy()
    lq.A += rng.normal(size=lq.A.shape) * 0.1
    lq.B += rng.normal(size=lq.B.shape) * 0.1
    lq.S += rng.normal(size=lq.S.shape) * 1e-3
    lq.base_dims = None
    ref = RiccatiSolver(10, robot.nv, robot.nu).solve(lq)
    fast = RiccatiSolver(10, robot.nv, robot.nu, compiled=True).solve(lq)
    for name in ("dX", "dU", "K", "k"):
        assert _rel(getattr(fast, name), getattr(ref, name)) < TOL, name


def test_an_indefinite_lq_is_regularised_the_same_way(robot):
    rng = np.random.default_rng(5)
    N, nx, nu = 5, robot.nv, robot.nu
    from wbmpc.control import LQProblem

    lq = LQProblem(A=np.tile(np.eye(nx), (N, 1, 1)), B=rng.normal(size=(N, nx, nu)), c=np.zeros((N, nx)),
                   Q=np.tile(np.eye(nx), (N + 1, 1, 1)), q=rng.normal(size=(N + 1, nx)),
                   R=np.tile(-1e-7 * np.eye(nu), (N, 1, 1)), r=np.zeros((N, nu)), S=np.zeros((N, nu, nx)),
                   dx0=rng.normal(size=nx))
    lq.B[:, :, 0] = 0.0  # the first input does nothing: Quu = R is indefinite in that direction
    ref = RiccatiSolver(N, nx, nu).solve(lq)
    fast = RiccatiSolver(N, nx, nu, compiled=True).solve(lq)
    assert _rel(fast.K, ref.K) < 1e-8 and _rel(fast.dU, ref.dU) < 1e-8
    lq.B[:] = 0.0
    lq.R[:] = -1e4 * np.eye(nu)  # beyond the regularisation limit (1e3)
    for compiled in (False, True):
        with pytest.raises(NoSolutionError, match="not positive definite"):
            RiccatiSolver(N, nx, nu, compiled=compiled).solve(lq)


def test_the_warm_start_policy_and_plant_match_the_reference(robot):
    from wbmpc.control import AffinePolicy, ModelPredictiveController, Plan
    from wbmpc.sim import KinematicPlant

    rng = np.random.default_rng(6)
    N = 8
    states = np.array([random_configuration(robot, rng) for _ in range(N + 1)])
    inputs = rng.normal(size=(N, robot.nu)) * 0.2
    gains = rng.normal(size=(N, robot.nu, robot.nv))
    plan = Plan(t0=1.0, dt=0.1, states=states, inputs=inputs, gains=gains)
    cfg = _config(robot)
    reference = build_reference(cfg.trajectories[0], robot, robot.initial_configuration())
    for t in (0.95, 1.0, 1.234, 1.79, 2.5):
        shifted = []
        for compiled in (False, True):
            model = KinematicModel(robot, compiled=compiled)
            mpc = ModelPredictiveController(OptimalControlProblem(model, build_costs(cfg, robot, reference), N, 0.1), None)
            mpc.plan = plan
            shifted.append(mpc.shifted_guess(t))
        assert _rel(shifted[1][0], shifted[0][0]) < TOL and _rel(shifted[1][1], shifted[0][1]) < TOL
        x = random_configuration(robot, rng)
        outputs = [AffinePolicy(KinematicModel(robot, compiled=c), plan, -np.ones(robot.nu),
                                np.ones(robot.nu))(t, x) for c in (False, True)]
        assert _rel(outputs[1], outputs[0]) < TOL
    plants = [KinematicPlant(KinematicModel(robot, compiled=c), 2000) for c in (False, True)]
    for plant in plants:
        plant.reset(states[0])
        plant.command(inputs[0])
        plant.advance_to(40_000)
    assert _rel(plants[1].true_state(), plants[0].true_state()) < TOL
    assert _rel(plants[1].sample(0.0391).true_state, plants[0].sample(0.0391).true_state) < TOL


def test_slq_iterations_match_the_reference(robot):
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    reference = build_reference(cfg.trajectories[1], robot, x0)
    plans = []
    for compiled in (False, True):
        ocp = OptimalControlProblem(KinematicModel(robot, compiled=compiled),
                                    build_costs(cfg, robot, reference), 10, 0.1, 50.0)
        ocp.set_time(2.0)
        solver = SLQSolver(ocp, SolverSettings(max_iterations=5))
        U = np.full((10, robot.nu), 0.05)
        plans.append(solver.solve(x0, np.repeat(x0[None], 11, 0), U))
    ref, fast = plans
    assert ref.iterations == fast.iterations
    assert _rel(fast.inputs, ref.inputs) < 1e-9 and _rel(fast.gains, ref.gains) < 1e-9


def test_a_closed_loop_reproduces_the_reference_to_a_nanometre(monkeypatch):
    cfg = ExperimentConfig.model_validate({
        "name": "closed", "mpc": {"terminal_weight": 50.0}, "recording": {"poses": 30},
        "trajectories": [{"name": "stroke", "approach_time": 1.0, "settle_time": 0.3, "tail_time": 0.2,
                          "line": {"start": [0, 0.05, 0], "end": [0, -0.05, 0.02], "speed": 0.05,
                                   "ramp_time": 0.5}}]})
    trials = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("WBMPC_COMPILED", flag)
        trials[flag] = run_trial(cfg, cfg.trajectories[0], "riccati")
    ref, fast = trials["0"], trials["1"]
    assert ref.status == fast.status == "ok"
    assert np.abs(fast.ee_positions - ref.ee_positions).max() < 1e-9
    assert np.abs(fast.position_errors - ref.position_errors).max() < 1e-9


def test_the_registry_builds_compiled_solvers_from_a_compiled_model(robot):
    cfg = _config(robot)
    reference = build_reference(cfg.trajectories[0], robot, robot.initial_configuration())
    ocp = OptimalControlProblem(KinematicModel(robot, compiled=True), build_costs(cfg, robot, reference), 5, 0.1)
    for name in ("riccati", "slq", "piqp-native"):
        solver = make_solver(name, ocp)
        assert solver.riccati.compiled


class _ArmQuadratic(StateCost):
    """A user's own state term (not one the fused program knows): w |q_arm|^2."""

    name = "arm_quadratic"

    def evaluate(self, Q, kin, times, grad=None, hess=None):
        n = Q.shape[1] - 7
        arm = Q[:len(times), 7:]
        if grad is not None:
            grad[:, -n:] += 2.0 * self.weight * arm
            hess[:, -n:, -n:] += 2.0 * self.weight * np.eye(n)
        return self.weight * np.einsum("ki,ki->k", arm, arm)


@pytest.mark.parametrize("layout", ["built-in", "own term first", "own term last", "two trackings"])
def test_the_fused_cost_evaluation_is_the_term_by_term_one_bit_for_bit(robot, layout):
    """The compiled linearisation evaluates the built-in terms in one kernel call
    (wbmpc.costs.fused): the same q, Q, r, R, values as adding the terms one by one, with the
    terms it does not know kept in their place in the order of the sum."""
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    reference = build_reference(cfg.trajectories[0], robot, x0)
    built = build_costs(cfg, robot, reference)
    terms = {name: built[name] for name in built}
    own = _ArmQuadratic(0.3)
    if layout == "own term first":
        terms = {"own": own, **terms}
    elif layout == "own term last":
        terms["own"] = own
    elif layout == "two trackings":
        terms["second_tracking"] = EndEffectorTracking(2.0, build_reference(cfg.trajectories[1], robot, x0))
    costs = CostSum(terms)
    rng = np.random.default_rng(11)
    N = 20
    X = np.array([random_configuration(robot, rng) for _ in range(N + 1)])
    U = rng.normal(size=(N, robot.nu)) * 0.3
    times = np.linspace(0.0, 2.0, N + 1) + rng.uniform(0, reference.t_end)
    kin = NodeKinematics(robot, N + 1, compiled=True).compute(X, jacobians=True)
    q, Q = np.zeros((N + 1, robot.nv)), np.zeros((N + 1, robot.nv, robot.nv))
    r, R = np.zeros((N, robot.nu)), np.zeros((N, robot.nu, robot.nu))
    node = costs.evaluate_state(X, kin, times, q, Q, compiled=True)
    stage = costs.evaluate_input(U, r, R, compiled=True)
    fused = costs.fused(robot.nq, robot.nv, N + 1)
    fq, fQ, fr, fR = (np.full_like(a, np.nan) for a in (q, Q, r, R))  # the kernel zeroes them
    f_node, f_stage = np.full(N + 1, np.nan), np.full(N, np.nan)
    fused.evaluate(X, U, kin, times, fq, fQ, fr, fR, f_node, f_stage)
    for a, b in ((q, fq), (Q, fQ), (r, fr), (R, fR), (node, f_node), (stage, f_stage)):
        assert np.array_equal(a, b)
    # the values alone (the line searches' cost), from kinematics without Jacobians
    kin = NodeKinematics(robot, N + 1, compiled=True).compute(X, jacobians=False)
    fused.values(X, U, kin, times, f_node, f_stage)
    assert np.array_equal(f_node, costs.evaluate_state(X, kin, times, compiled=True))
    assert np.array_equal(f_stage, costs.evaluate_input(U, compiled=True))
    expected_fused = {"built-in": 5, "own term first": 2, "own term last": 5, "two trackings": 5}
    assert len(fused.program) == expected_fused[layout]
    assert len(fused.state_terms) + len(fused.other_state_terms) == len(costs.state_terms)


def test_the_one_call_linearisation_is_the_call_by_call_one_bit_for_bit(robot):
    """A cost sum the fused program covers is linearised by one kernel call; with a term it does
    not cover (here one of weight 0, which adds exact zeros) the OCP calls the kernels one by
    one. Both give the same LQ subproblem to the last bit."""
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    reference = build_reference(cfg.trajectories[0], robot, x0)
    rng = np.random.default_rng(5)
    lqs = []
    for extra in (False, True):
        costs = build_costs(cfg, robot, reference)
        if extra:
            costs.add("own", _ArmQuadratic(0.0))
        ocp = OptimalControlProblem(KinematicModel(robot, compiled=True), costs, 20, 0.1, 50.0)
        assert bool(costs.fused(robot.nq, robot.nv, 21).other_state_terms) == extra
        ocp.set_time(1.3)
        rng = np.random.default_rng(5)
        X = np.array([random_configuration(robot, rng) for _ in range(21)])
        U = rng.normal(size=(20, robot.nu)) * 0.3
        lqs.append(ocp.linearize(X, U, random_configuration(robot, rng)).copy())
    one, by_call = lqs
    for name in ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0"):
        assert np.array_equal(getattr(one, name), getattr(by_call, name)), name
    assert one.cost == by_call.cost and one.defect_norm == by_call.defect_norm
