"""Every cost term, on every bundled robot: gradients against central finite differences of the
values, Gauss-Newton Hessians symmetric, positive semi-definite and exact where the term is
quadratic in a linear function of the state (or input), the compiled kernels against the
reference evaluation; and what the individual terms promise (the barrier's continuity, the
base-collision shape of the paper's Fig. 1a, tracking exact at a zero residual)."""

import numpy as np
import pinocchio as pin
import pytest

from wbmpc.costs import (BaseCollision, CostSum, EndEffectorTracking, EnvironmentCollision,
                         InputLimits, InputRegularization, JointPositionLimits, RelaxedBarrier,
                         SelfCollision)
from wbmpc.model import Obstacle, Scene
from wbmpc.model.self_distances import SelfDistances
from wbmpc.model.node_kinematics import NodeKinematics
from wbmpc.model.robot import load_robot
from wbmpc.resources import bundled_robot_names
from wbmpc.tasks.reference import LineSegment, Trajectory

from helpers import CompiledArmQuadratic, assert_close_relative, random_configuration

ROBOTS = bundled_robot_names()


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def _reference(robot, q):
    """A line from the end effector at q, in a tilted orientation (the errors are not small)."""
    ee = robot.end_effector_placement(q)
    R_tilted = ee.rotation @ pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    return Trajectory([LineSegment(ee.translation, ee.translation + [0.1, 0.5, 0.2], R_tilted,
                                   speed=0.2)])


def _near_obstacles(robot, q):
    """A sphere and a box 8-12 cm from the end effector at q (inside a 0.5 m activation)."""
    p = robot.end_effector_placement(q).translation
    return Scene((Obstacle("ball", "sphere", (0.05,), pin.SE3(np.eye(3), p + [0.0, 0.0, 0.17])),
                  Obstacle("block", "box", (0.1, 0.2, 0.1),
                           pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.1, 0.3), p + [0.0, 0.21, 0.0]))))


#: State terms: name -> (build(robot, q) -> term, tolerance of the gradient against finite
#: differences (relative to its size), whether the GN Hessian is the exact Hessian).
STATE_TERMS = {
    "end_effector": (lambda r, q: EndEffectorTracking(10.0, _reference(r, q)), 1e-6, False),
    "joint_position": (lambda r, q: JointPositionLimits(1e-3, r.arm_q_lower, r.arm_q_upper,
                                                       RelaxedBarrier(0.1)), 1e-6, True),
    # a narrow range: some joints in the relaxed (quadratic) region of the barrier
    "joint_position relaxed": (lambda r, q: JointPositionLimits(
        1.0, r.arm_q_lower * 0.2, r.arm_q_upper * 0.2 + 0.1, RelaxedBarrier(0.1)), 1e-6, True),
    "base_collision": (lambda r, q: BaseCollision(1e-3, r.spec.base.footprint, r.spec.base.reach,
                                                  RelaxedBarrier(0.1)), 1e-6, False),
    # a large footprint, a short reach: both barriers active
    "base_collision active": (lambda r, q: BaseCollision(1.0, (1.6, 1.4), 0.7, RelaxedBarrier(0.5)),
                              1e-6, False),
    # coal's distances are exact to its GJK tolerance (1e-10 m): over a 2e-6 step, 5e-5
    "environment_collision": (lambda r, q: EnvironmentCollision.for_scene(
        r, _near_obstacles(r, q), 1.0, margin=0.02, activation=0.5, delta=0.01), 1e-4, False),
    "self_collision": (lambda r, q: SelfCollision.for_robot(r, 1.0, margin=0.005, activation=0.3,
                                                            delta=0.01), 1e-4, False),
    "own compiled term": (lambda r, q: CompiledArmQuadratic(0.3), 1e-6, True),
}


def _configuration(robot, rng):
    """A random configuration whose arm is at least 1 cm from itself and its base (the
    self-collision term's witness points are then unique)."""
    checker = _checker(robot)
    while True:
        q = random_configuration(robot, rng)
        if checker.clearances(q).overall > 0.01:
            return q


_CHECKERS: dict = {}


def _checker(robot):
    if robot.spec.name not in _CHECKERS:
        _CHECKERS[robot.spec.name] = SelfDistances(robot)
    return _CHECKERS[robot.spec.name]


def _state_value(term, kin, q, t):
    kin.compute(q[None, :], jacobians=False)
    return float(term.evaluate(q[None, :], kin, np.array([t]))[0])


@pytest.mark.parametrize("name", STATE_TERMS)
def test_every_state_term_on_every_robot_matches_finite_differences(robot, name):
    build, tolerance, exact_hessian = STATE_TERMS[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    kin = NodeKinematics(robot, 1)
    eps = 1e-6
    active = 0
    for _ in range(2):
        q = _configuration(robot, rng)
        term = build(robot, q)
        t = float(rng.uniform(0.0, 3.0))
        grad = np.zeros((1, robot.nv))
        hess = np.zeros((1, robot.nv, robot.nv))
        kin.compute(q[None, :], jacobians=True)
        value = term.evaluate(q[None, :], kin, np.array([t]), grad, hess)[0]
        assert value == pytest.approx(_state_value(term, kin, q, t), rel=1e-12)
        active += bool(np.abs(grad).max() > 0)
        steps = [pin.integrate(robot.model, q, eps * e) for e in np.eye(robot.nv)]
        back = [pin.integrate(robot.model, q, -eps * e) for e in np.eye(robot.nv)]
        fd = np.array([(_state_value(term, kin, a, t) - _state_value(term, kin, b, t)) / (2 * eps)
                       for a, b in zip(steps, back)])
        assert_close_relative(grad[0], fd, tolerance, f"{name} gradient")
        H = hess[0]
        assert np.abs(H - H.T).max() <= 1e-12 * max(1.0, np.abs(H).max()), f"{name}: not symmetric"
        assert np.linalg.eigvalsh(H).min() >= -1e-9 * max(1.0, np.abs(H).max()), f"{name}: not PSD"
        if exact_hessian:
            def gradient(qq):
                g, h = np.zeros((1, robot.nv)), np.zeros((1, robot.nv, robot.nv))
                kin.compute(qq[None, :], jacobians=True)
                term.evaluate(qq[None, :], kin, np.array([t]), g, h)
                return g[0]

            H_fd = np.column_stack([(gradient(a) - gradient(b)) / (2 * eps)
                                    for a, b in zip(steps, back)])
            assert_close_relative(H, H_fd, 1e-5, f"{name} Hessian")
    assert active, f"{name}: the gradient is zero at every sample (the test checks nothing)"


#: Input terms: name -> build(robot, rng) -> term (each exactly quadratic or a barrier of the
#: input itself: the Gauss-Newton Hessian is the Hessian).
INPUT_TERMS = {
    "input": lambda r, rng: InputRegularization(1.0, rng.uniform(0.5, 2.0, r.nu)),
    "joint_velocity": lambda r, rng: InputLimits(1e-3, r.input_lower, r.input_upper,
                                                 RelaxedBarrier(0.1)),
    "joint_velocity relaxed": lambda r, rng: InputLimits(1.0, -0.2 * np.ones(r.nu),
                                                         0.3 * np.ones(r.nu), RelaxedBarrier(0.1)),
}


def _input_gradient(term, U):
    grad = np.zeros_like(U)
    term.evaluate(U, grad, np.zeros((U.shape[0], U.shape[1], U.shape[1])))
    return grad[0]


@pytest.mark.parametrize("name", INPUT_TERMS)
def test_every_input_term_on_every_robot_matches_finite_differences(robot, name):
    rng = np.random.default_rng(sum(map(ord, name)))
    term = INPUT_TERMS[name](robot, rng)
    eps = 1e-6
    for _ in range(3):
        U = rng.normal(scale=0.4, size=(1, robot.nu))
        grad = np.zeros((1, robot.nu))
        hess = np.zeros((1, robot.nu, robot.nu))
        value = term.evaluate(U, grad, hess)[0]
        assert value == pytest.approx(term.evaluate(U)[0], rel=1e-12)
        fd = np.array([(term.evaluate(U + eps * e)[0] - term.evaluate(U - eps * e)[0]) / (2 * eps)
                       for e in np.eye(robot.nu)])
        assert_close_relative(grad[0], fd, 1e-6, name)
        H_fd = np.column_stack([(_input_gradient(term, U + eps * e) - _input_gradient(term, U - eps * e))
                                / (2 * eps) for e in np.eye(robot.nu)])
        assert_close_relative(hess[0], H_fd, 1e-5, name + " Hessian")


@pytest.mark.parametrize("name", [n for n in STATE_TERMS if "collision" not in n or "base" in n])
def test_every_compiled_kernel_equals_its_terms_reference_evaluation(robot, name):
    """A term's kernel, composed by a cost sum, against the term's own numpy evaluate on 21
    nodes (values, gradients, Hessians to 1e-10 of their size)."""
    build = STATE_TERMS[name][0]
    rng = np.random.default_rng(3)
    Q = np.array([random_configuration(robot, rng) for _ in range(21)])
    term = build(robot, Q[0])
    times = np.linspace(0.0, 2.0, 21)
    kin = NodeKinematics(robot, 21).compute(Q, jacobians=True)
    costs = CostSum({name: term})
    composed = costs.compose(21, 20)
    assert composed.state_terms == [term]
    q, Q_ = np.zeros((21, robot.nv)), np.zeros((21, robot.nv, robot.nv))
    values = np.zeros(21)
    composed.evaluate(Q, np.zeros((20, robot.nu)), kin, times, q, Q_, np.zeros((20, robot.nu)),
                      np.zeros((20, robot.nu, robot.nu)), values, np.zeros(20))
    ref_q, ref_Q = np.zeros_like(q), np.zeros_like(Q_)
    ref = term.evaluate(Q, kin, times, ref_q, ref_Q)
    for compiled, reference, what in ((values, ref, "values"), (q, ref_q, "gradient"),
                                      (Q_, ref_Q, "Hessian")):
        assert_close_relative(compiled, reference, 1e-10, f"{name} {what}")


def test_gauss_newton_hessian_of_tracking_is_exact_at_a_zero_residual(mabi):
    """At zero error the GN Hessian equals the true Hessian (checked by differencing the gradient)."""
    q = random_configuration(mabi, np.random.default_rng(7))
    ee = mabi.end_effector_placement(q)
    term = EndEffectorTracking(10.0, Trajectory([LineSegment(ee.translation, ee.translation, ee.rotation,
                                                             profile="min_jerk", duration=1.0)]))
    kin = NodeKinematics(mabi, 1)

    def grad_at(qq):
        g = np.zeros((1, mabi.nv))
        h = np.zeros((1, mabi.nv, mabi.nv))
        kin.compute(qq[None, :], True)
        term.evaluate(qq[None, :], kin, np.zeros(1), g, h)
        return g[0], h[0]

    _, H = grad_at(q)
    eps = 1e-6
    H_fd = np.column_stack([
        (grad_at(pin.integrate(mabi.model, q, eps * e))[0] - grad_at(pin.integrate(mabi.model, q, -eps * e))[0]) / (2 * eps)
        for e in np.eye(mabi.nv)
    ])
    assert_close_relative(H, 0.5 * (H_fd + H_fd.T), 1e-5, "tracking Hessian")


@pytest.mark.parametrize("delta", [0.1, 1e-3, 2.0])
def test_relaxed_barrier_is_c2_at_delta(delta):
    B = RelaxedBarrier(delta)
    below, above = np.array([delta * (1 - 1e-9)]), np.array([delta * (1 + 1e-9)])
    at = np.array([delta])
    np.testing.assert_allclose(B.value(below), B.value(above), rtol=1e-7)
    np.testing.assert_allclose(B.value(at), -np.log(delta))
    np.testing.assert_allclose(B.first_derivative(below), B.first_derivative(above), rtol=1e-7)
    np.testing.assert_allclose(B.second_derivative(below), B.second_derivative(above), rtol=1e-7)
    # derivatives are the derivatives of the value, on both sides and for infeasible h
    h = np.array([-delta, 0.3 * delta, 0.9 * delta, 1.5 * delta, 10 * delta])
    eps = 1e-7 * delta
    np.testing.assert_allclose((B.value(h + eps) - B.value(h - eps)) / (2 * eps), B.first_derivative(h), rtol=1e-6)
    np.testing.assert_allclose((B.first_derivative(h + eps) - B.first_derivative(h - eps)) / (2 * eps),
                               B.second_derivative(h), rtol=1e-5)
    assert np.all(np.isfinite(B.value(np.array([-5.0, 0.0]))))


def test_base_collision_cost_is_lowest_in_a_ring_outside_the_footprint():
    """Paper Fig. 1a: high over the footprint and beyond the reach, low in between."""
    term = BaseCollision(1.0, (0.8, 0.7), 1.1, RelaxedBarrier(0.1))
    inside, ring, beyond = term.planar_cost(np.array([0.1, 0.75, 1.3]), np.zeros(3))
    assert ring < inside and ring < beyond
    # symmetric in x and y
    np.testing.assert_allclose(term.planar_cost(np.array([0.7]), np.array([0.2])),
                               term.planar_cost(np.array([-0.7]), np.array([-0.2])))
