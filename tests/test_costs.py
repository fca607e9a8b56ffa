import numpy as np
import pinocchio as pin
import pytest

from wbmpc.costs import (BaseCollision, EndEffectorTracking, InputLimits, InputRegularization,
                         JointPositionLimits, RelaxedBarrier)
from wbmpc.model.node_kinematics import NodeKinematics
from wbmpc.tasks.reference import LineSegment, Trajectory

from helpers import assert_close_relative, random_configuration


@pytest.fixture(scope="module")
def reference(mabi):
    ee = mabi.end_effector_placement(mabi.initial_configuration())
    R_tilted = ee.rotation @ pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    return Trajectory([LineSegment(ee.translation, ee.translation + [0.1, 0.5, 0.2], R_tilted, speed=0.2)])


def _state_terms(mabi, reference):
    barrier = RelaxedBarrier(0.1)
    return [
        EndEffectorTracking(10.0, reference),
        JointPositionLimits(1e-3, mabi.arm_q_lower, mabi.arm_q_upper, barrier),
        # a narrow range so that some joints sit in the quadratic (relaxed) region
        JointPositionLimits(1.0, mabi.arm_q_lower * 0.2, mabi.arm_q_upper * 0.2 + 0.1, barrier),
        BaseCollision(1e-3, (0.8, 0.7), 1.1, barrier),
        BaseCollision(1.0, (1.6, 1.4), 0.7, RelaxedBarrier(0.5)),  # active footprint and reach
    ]


def _value(term, kin, q, t):
    kin.compute(q[None, :], jacobians=False)
    return float(term.evaluate(q[None, :], kin, np.array([t]))[0])


@pytest.mark.parametrize("seed", range(4))
def test_state_cost_gradients_match_finite_differences(mabi, reference, seed):
    rng = np.random.default_rng(seed)
    kin = NodeKinematics(mabi, 1)
    for term in _state_terms(mabi, reference):
        q = random_configuration(mabi, rng)
        t = float(rng.uniform(0.0, 3.0))
        grad = np.zeros((1, mabi.nv))
        hess = np.zeros((1, mabi.nv, mabi.nv))
        kin.compute(q[None, :], jacobians=True)
        value = term.evaluate(q[None, :], kin, np.array([t]), grad, hess)[0]
        assert value == pytest.approx(_value(term, kin, q, t), rel=1e-12)
        fd = np.zeros(mabi.nv)
        eps = 1e-6
        for i in range(mabi.nv):
            d = np.zeros(mabi.nv)
            d[i] = eps
            fd[i] = (_value(term, kin, pin.integrate(mabi.model, q, d), t)
                     - _value(term, kin, pin.integrate(mabi.model, q, -d), t)) / (2 * eps)
        assert_close_relative(grad[0], fd, 1e-6, term.name)
        assert np.linalg.eigvalsh(hess[0]).min() >= -1e-9, f"{term.name}: Hessian not PSD"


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


def _input_gradient(term, U):
    grad = np.zeros_like(U)
    term.evaluate(U, grad, np.zeros((U.shape[0], U.shape[1], U.shape[1])))
    return grad[0]


@pytest.mark.parametrize("seed", range(3))
def test_input_cost_gradients_match_finite_differences(mabi, seed):
    rng = np.random.default_rng(seed)
    barrier = RelaxedBarrier(0.1)
    terms = [
        InputRegularization(1.0, rng.uniform(0.5, 2.0, mabi.nu)),
        InputLimits(1e-3, mabi.input_lower, mabi.input_upper, barrier),
        InputLimits(1.0, -0.2 * np.ones(mabi.nu), 0.3 * np.ones(mabi.nu), barrier),
    ]
    U = rng.normal(scale=0.4, size=(1, mabi.nu))
    for term in terms:
        grad = np.zeros((1, mabi.nu))
        hess = np.zeros((1, mabi.nu, mabi.nu))
        term.evaluate(U, grad, hess)
        eps = 1e-6
        fd = np.array([(term.evaluate(U + eps * e)[0] - term.evaluate(U - eps * e)[0]) / (2 * eps)
                       for e in np.eye(mabi.nu)])
        assert_close_relative(grad[0], fd, 1e-6, term.name)
        H_fd = np.column_stack([(_input_gradient(term, U + eps * e) - _input_gradient(term, U - eps * e)) / (2 * eps)
                                for e in np.eye(mabi.nu)])
        assert_close_relative(hess[0], H_fd, 1e-5, term.name + " Hessian")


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
