"""The compiled kernels against the reference implementation (numpy and pinocchio).

Random problems for every bundled robot; objects built under
``wbmpc.use_implementation("compiled")`` must agree with those built under ``"reference"`` to
1e-10 (relative to the size of each quantity) in everything the MPC computes: the Lie-group
operations, the node kinematics, the LQ subproblem (A, B, c, Q, q, R, r, S, dx0, cost), the
Riccati gains and steps, the warm-start shift, the affine policy, the plant step, the SLQ
rollout and a closed loop.
"""

import numpy as np
import pinocchio as pin
import pytest

from wbmpc.control import OptimalControlProblem
from wbmpc.costs import CostSum, EndEffectorTracking
from wbmpc.errors import NoSolutionError
from wbmpc.evaluation import ExperimentConfig
from wbmpc.evaluation.builders import build_costs, build_reference
from wbmpc.evaluation.trial import run_trial
from wbmpc.jit import implementation, use_implementation
from wbmpc.model import KinematicModel, NodeKinematics, load_robot
from wbmpc.model import lie_kernels as lk
from wbmpc.resources import bundled_robot_names
from wbmpc.solvers import RiccatiSolver, SLQSolver, SolverSettings, make_solver
from wbmpc.tasks import CircleSegment, GoalSegment, LineSegment, Trajectory

from helpers import ArmQuadratic, CompiledArmQuadratic, random_configuration

TOL = 1e-10
ROBOTS = bundled_robot_names()


def built(which, build):
    """``build()`` with the objects it constructs on the ``which`` path."""
    with use_implementation(which):
        return build()


def both(build):
    """``(reference, compiled)``: ``build()`` on each path."""
    return built("reference", build), built("compiled", build)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max(initial=0.0)) / max(1.0, float(np.abs(b).max(initial=0.0)))


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def _config(robot):
    return ExperimentConfig.model_validate({
        "name": "compiled", "robot": robot.spec.name, "weights": {"input": [1.0] * robot.nu},
        # the joint barrier's delta: the base barrier's default 1e-4 (curvature 1e8 inside it)
        # at these random guesses would test rounding, not the implementations
        "base_collision": {"delta": 0.1},
        "self_collision": None,  # the paper's terms: the composed kernels cover every one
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
    reference, compiled = (kin.compute(Q) for kin in both(lambda: NodeKinematics(robot, 30)))
    assert (reference.implementation, compiled.implementation) == ("reference", "compiled")
    for name in ("ee_position", "ee_rotation", "base_position", "base_rotation",
                 "ee_jacobian_local", "ee_position_jacobian"):
        assert _rel(getattr(compiled, name), getattr(reference, name)) < TOL, name
    with pytest.raises(ValueError, match="configurations for 30 nodes"):
        NodeKinematics(robot, 30).compute(Q[:20])


def test_compiled_reference_sampling_matches_the_python_sampler():
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    segments = [LineSegment([0, 0, 0], [0.2, 0.1, 0], R, profile="min_jerk", duration=1.5),
                LineSegment([0.2, 0.1, 0], [0.2, 0.1, 0], R, profile="min_jerk", duration=0.5),
                LineSegment([0.2, 0.1, 0], [0.2, -0.5, 0.3], R, speed=0.1, ramp_time=1.0, run_up=True),
                CircleSegment([0.1, 0.0, 0.2], 0.2, [0, 1, 0], [0, 0, 1], R, speed=0.2, ramp_time=0.5)]
    trajectory = Trajectory(segments, t_start=0.3)
    times = np.linspace(-1.0, trajectory.t_end + 1.0, 2001)
    p_ref, R_ref = trajectory.sample(times)
    p, Rs = _sampled_into(trajectory, times)
    np.testing.assert_allclose(p, p_ref, atol=1e-13)
    np.testing.assert_allclose(Rs, R_ref, atol=0)


def _sampled_into(trajectory, times):
    positions, rotations = np.empty((len(times), 3)), np.empty((len(times), 3, 3))
    trajectory.sample_into(times, positions, rotations)
    return positions, rotations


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
    p, Rs = _sampled_into(trajectory, times)
    np.testing.assert_allclose(p, p_ref, atol=1e-14)
    np.testing.assert_allclose(Rs, R_ref, atol=1e-14)
    # the reference path samples through the segments themselves, bit for bit
    p_np, R_np = _sampled_into(built("reference", lambda: Trajectory(segments, t_start=0.2)), times)
    np.testing.assert_array_equal(p_np, p_ref)
    np.testing.assert_array_equal(R_np, R_ref)


@pytest.mark.parametrize("twist_frame", ["world", "base"])
def test_the_lq_subproblem_gains_and_steps_match_the_reference(robot, twist_frame):
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    rng = np.random.default_rng(3)
    for trajectory in cfg.trajectories:
        reference = build_reference(trajectory, robot, x0)

        def ocp():
            return OptimalControlProblem(KinematicModel(robot, twist_frame),
                                         build_costs(cfg, robot, reference), 20, 0.1, 50.0)

        with use_implementation("reference", parts=["ocp_evaluation"]):
            mixed_ocp = ocp()  # the compiled solvers' path, the OCP evaluated by reference
        ocps = [*both(ocp), mixed_ocp]
        assert [o.implementation for o in ocps] == ["reference", "compiled", "reference"]
        assert mixed_ocp.model.implementation == "compiled"
        for _ in range(4):
            X = np.array([random_configuration(robot, rng) for _ in range(21)])
            U = rng.normal(size=(20, robot.nu)) * 0.3
            x_start = random_configuration(robot, rng)
            t0 = rng.uniform(0, reference.t_end)
            lqs = []
            for o in ocps:
                o.set_time(t0)
                lqs.append(o.linearize(X, U, x_start).copy())
            ref, fast, mixed = lqs
            for name in ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0"):
                assert _rel(getattr(fast, name), getattr(ref, name)) < TOL, name
                assert _rel(getattr(mixed, name), getattr(ref, name)) < TOL, name
            assert _rel(fast.cost, ref.cost) < TOL and _rel(fast.defect_norm, ref.defect_norm) < TOL
            assert _rel(mixed.cost, ref.cost) < TOL
            assert _rel(ocps[1].cost(X, U), ocps[0].cost(X, U)) < TOL
            assert _rel(ocps[2].cost(X, U), ocps[0].cost(X, U)) < TOL
            assert _rel(ocps[1].defects(X, U), ocps[0].defects(X, U)) < TOL
            assert _rel(ocps[1].rollout(x_start, U), ocps[0].rollout(x_start, U)) < TOL
            solvers = both(lambda: RiccatiSolver(20, robot.nv, robot.nu))
            solutions = [solver.solve(lq) for solver, lq in zip(solvers, (ref, fast))]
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
    ref, fast = (solver.solve(lq) for solver in both(lambda: RiccatiSolver(10, robot.nv, robot.nu)))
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
    solvers = both(lambda: RiccatiSolver(N, nx, nu))
    ref, fast = (solver.solve(lq) for solver in solvers)
    assert _rel(fast.K, ref.K) < 1e-8 and _rel(fast.dU, ref.dU) < 1e-8
    lq.B[:] = 0.0
    lq.R[:] = -1e4 * np.eye(nu)  # beyond the regularisation limit (1e3)
    for solver in solvers:
        with pytest.raises(NoSolutionError, match="not positive definite"):
            solver.solve(lq)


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

    def controller():
        ocp = OptimalControlProblem(KinematicModel(robot), build_costs(cfg, robot, reference), N, 0.1)
        mpc = ModelPredictiveController(ocp, make_solver("riccati", ocp))
        mpc.plan = plan
        return mpc

    controllers = both(controller)
    policies = both(lambda: AffinePolicy(KinematicModel(robot), plan, -np.ones(robot.nu),
                                         np.ones(robot.nu)))
    for t in (0.95, 1.0, 1.234, 1.79, 2.5):
        shifted = [mpc.shifted_guess(t) for mpc in controllers]
        assert _rel(shifted[1][0], shifted[0][0]) < TOL and _rel(shifted[1][1], shifted[0][1]) < TOL
        x = random_configuration(robot, rng)
        outputs = [policy(t, x) for policy in policies]
        assert _rel(outputs[1], outputs[0]) < TOL
    plants = both(lambda: KinematicPlant(robot))
    assert [p.model.implementation for p in plants] == ["reference", "compiled"]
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

    def plan():
        ocp = OptimalControlProblem(KinematicModel(robot), build_costs(cfg, robot, reference), 10,
                                    0.1, 50.0)
        ocp.set_time(2.0)
        solver = SLQSolver(ocp, SolverSettings(max_iterations=5))
        U = np.full((10, robot.nu), 0.05)
        return solver.solve(x0, np.repeat(x0[None], 11, 0), U)

    ref, fast = both(plan)
    assert ref.iterations == fast.iterations
    assert _rel(fast.inputs, ref.inputs) < 1e-9 and _rel(fast.gains, ref.gains) < 1e-9


def test_a_closed_loop_reproduces_the_reference_to_a_nanometre(monkeypatch):
    """The whole trial on each path; the reference one chosen by the environment variable the
    batch tool documents (WBMPC_COMPILED=0)."""
    cfg = ExperimentConfig.model_validate({
        "name": "closed", "mpc": {"terminal_weight": 50.0}, "recording": {"poses": 30},
        "trajectories": [{"name": "stroke", "approach_time": 1.0, "settle_time": 0.3, "tail_time": 0.2,
                          "line": {"start": [0, 0.05, 0], "end": [0, -0.05, 0.02], "speed": 0.05,
                                   "ramp_time": 0.5}}]})
    trials = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("WBMPC_COMPILED", flag)
        assert implementation() == ("reference" if flag == "0" else "compiled")
        trials[flag] = run_trial(cfg, cfg.trajectories[0], "riccati")
    ref, fast = trials["0"], trials["1"]
    assert ref.status == fast.status == "ok"
    assert np.abs(fast.ee_positions - ref.ee_positions).max() < 1e-9
    assert np.abs(fast.position_errors - ref.position_errors).max() < 1e-9


def test_every_solver_of_the_registry_takes_the_implementation_of_its_construction(robot):
    cfg = _config(robot)
    reference = build_reference(cfg.trajectories[0], robot, robot.initial_configuration())
    for which in ("compiled", "reference"):
        with use_implementation(which):
            ocp = OptimalControlProblem(KinematicModel(robot), build_costs(cfg, robot, reference), 5, 0.1)
            for name in ("riccati", "slq", "piqp-native"):
                assert make_solver(name, ocp).riccati.implementation == which
        assert ocp.implementation == ocp.model.implementation == which
    with pytest.raises(ValueError, match="valid: compiled, reference"):
        with use_implementation("fast"):
            pass
    with pytest.raises(ValueError, match="valid: ocp_evaluation"):
        with use_implementation("reference", parts=["linearise"]):
            pass


@pytest.mark.parametrize("layout", ["built-in", "own term first", "own term last",
                                    "own compiled term between", "two trackings"])
def test_the_composed_cost_kernels_are_the_term_by_term_kernels_bit_for_bit(robot, layout):
    """A cost sum's compiled evaluation (wbmpc.costs.composition: the terms' kernels composed
    into one generated call) gives the same q, Q, r, R and values as calling each term's kernel
    on its own and adding in the sum's order -- terms without a kernel after the composed ones,
    a user's term with a kernel composed with the built-in ones -- and agrees with the
    reference (each term's numpy evaluate) to rounding."""
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    reference = build_reference(cfg.trajectories[0], robot, x0)
    built_costs = build_costs(cfg, robot, reference)
    terms = {name: built_costs[name] for name in built_costs}
    if layout == "own term first":
        terms = {"own": ArmQuadratic(0.3), **terms}
    elif layout == "own term last":
        terms["own"] = ArmQuadratic(0.3)
    elif layout == "own compiled term between":
        names = list(terms)
        terms = {**{n: terms[n] for n in names[:2]}, "own": CompiledArmQuadratic(0.3),
                 **{n: terms[n] for n in names[2:]}}
    elif layout == "two trackings":
        terms["second_tracking"] = EndEffectorTracking(2.0, build_reference(cfg.trajectories[1], robot, x0))
    costs = CostSum(terms)
    rng = np.random.default_rng(11)
    N = 20
    X = np.array([random_configuration(robot, rng) for _ in range(N + 1)])
    U = rng.normal(size=(N, robot.nu)) * 0.3
    times = np.linspace(0.0, 2.0, N + 1) + rng.uniform(0, reference.t_end)
    kin = NodeKinematics(robot, N + 1).compute(X, jacobians=True)
    composed = costs.compose(N + 1, N)
    fq, fQ, fr, fR = (np.full(shape, np.nan) for shape in ((N + 1, robot.nv),
                                                           (N + 1, robot.nv, robot.nv),
                                                           (N, robot.nu), (N, robot.nu, robot.nu)))
    f_node, f_stage = np.full(N + 1, np.nan), np.full(N, np.nan)  # the kernels zero them
    composed.evaluate(X, U, kin, times, fq, fQ, fr, fR, f_node, f_stage)
    # term by term: each kernel on its own, in the composition's order
    q, Q = np.zeros((N + 1, robot.nv)), np.zeros((N + 1, robot.nv, robot.nv))
    r, R = np.zeros((N, robot.nu)), np.zeros((N, robot.nu, robot.nu))
    node, stage, values = np.zeros(N + 1), np.zeros(N), np.empty(N + 1)
    for term in composed.state_terms:
        data = term.kernel_data(N + 1)
        term.update_kernel_data(data, times)
        type(term).kernel(N + 1, X, kin.ee_position, kin.ee_rotation, kin.ee_jacobian_local,
                          kin.ee_position_jacobian, kin.base_position, kin.base_rotation, data,
                          True, q, Q, values)
        node += values
    for term in composed.other_state_terms:
        node += term.evaluate(X, kin, times, q, Q)
    for term in composed.input_terms:
        type(term).kernel(U, term.kernel_data(N), True, r, R, values[:N])
        stage += values[:N]
    for a, b in ((q, fq), (Q, fQ), (r, fr), (R, fR), (node, f_node), (stage, f_stage)):
        assert np.array_equal(a, b)
    # against the reference: every term's own numpy evaluate
    ref_q, ref_Q = np.zeros_like(q), np.zeros_like(Q)
    ref_node = costs.evaluate_state(X, kin, times, ref_q, ref_Q)
    for a, b in ((ref_q, fq), (ref_Q, fQ), (ref_node, f_node)):
        assert _rel(b, a) < TOL
    # the values alone (the line searches' cost), from kinematics without Jacobians
    kin = NodeKinematics(robot, N + 1).compute(X, jacobians=False)
    composed.values(X, U, kin, times, f_node, f_stage)
    assert np.array_equal(f_node, node) and np.array_equal(f_stage, stage)
    expected = {"built-in": 3, "own term first": 3, "own term last": 3,
                "own compiled term between": 4, "two trackings": 4}
    assert len(composed.state_terms) == expected[layout]
    assert len(composed.state_terms) + len(composed.other_state_terms) == len(costs.state_terms)


def test_a_weight_set_after_composition_is_used_at_the_next_evaluation(robot):
    cfg = _config(robot)
    reference = build_reference(cfg.trajectories[0], robot, robot.initial_configuration())
    costs = build_costs(cfg, robot, reference)
    rng = np.random.default_rng(2)
    X = np.array([random_configuration(robot, rng) for _ in range(6)])
    U = rng.normal(size=(5, robot.nu))
    kin = NodeKinematics(robot, 6).compute(X, jacobians=False)
    times = np.linspace(0, 0.5, 6)
    composed = costs.compose(6, 5)
    node, stage = np.empty(6), np.empty(5)
    composed.values(X, U, kin, times, node, stage)
    before = node.copy()
    costs["end_effector"].weight *= 2.0
    composed.values(X, U, kin, times, node, stage)
    assert _rel(node, costs.evaluate_state(X, kin, times)) < TOL
    assert not np.allclose(node, before)


def test_the_one_call_linearisation_is_the_call_by_call_one_bit_for_bit(robot):
    """A cost sum whose terms all have kernels is linearised by one generated kernel call; with
    a term without one (here of weight 0, which adds exact zeros) the OCP calls the kernels one
    by one. Both give the same LQ subproblem to the last bit."""
    cfg = _config(robot)
    x0 = robot.initial_configuration()
    reference = build_reference(cfg.trajectories[0], robot, x0)
    lqs = []
    for extra in (False, True):
        costs = build_costs(cfg, robot, reference)
        if extra:
            costs.add("own", ArmQuadratic(0.0))
        ocp = OptimalControlProblem(KinematicModel(robot), costs, 20, 0.1, 50.0)
        assert bool(costs.compose(21, 20).other_state_terms) == extra
        ocp.set_time(1.3)
        rng = np.random.default_rng(5)
        X = np.array([random_configuration(robot, rng) for _ in range(21)])
        U = rng.normal(size=(20, robot.nu)) * 0.3
        lqs.append(ocp.linearize(X, U, random_configuration(robot, rng)).copy())
    one, by_call = lqs
    for name in ("A", "B", "c", "Q", "q", "R", "r", "S", "dx0"):
        assert np.array_equal(getattr(one, name), getattr(by_call, name)), name
    assert one.cost == by_call.cost and one.defect_norm == by_call.defect_norm
