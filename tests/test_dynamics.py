import numpy as np
import pinocchio as pin
import pytest

from wbmpc.model.kinematic_model import KinematicModel

from helpers import assert_close_relative, random_configuration


def _fd_jacobians(model, q, u, dt, eps=1e-6):
    robot = model.robot
    x_next = model.step(q, u, dt)
    A = np.zeros((robot.nv, robot.nv))
    B = np.zeros((robot.nv, robot.nu))
    for i in range(robot.nv):
        d = np.zeros(robot.nv)
        d[i] = eps
        plus = model.step(pin.integrate(robot.model, q, d), u, dt)
        minus = model.step(pin.integrate(robot.model, q, -d), u, dt)
        A[:, i] = (pin.difference(robot.model, x_next, plus) - pin.difference(robot.model, x_next, minus)) / (2 * eps)
    for i in range(robot.nu):
        d = np.zeros(robot.nu)
        d[i] = eps
        plus, minus = model.step(q, u + d, dt), model.step(q, u - d, dt)
        B[:, i] = (pin.difference(robot.model, x_next, plus) - pin.difference(robot.model, x_next, minus)) / (2 * eps)
    return A, B


@pytest.mark.parametrize("twist_frame", ["world", "base"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobians_match_finite_differences(mabi, twist_frame, seed):
    rng = np.random.default_rng(seed)
    model = KinematicModel(mabi, twist_frame)
    q = random_configuration(mabi, rng)
    u = rng.normal(size=mabi.nu)
    x_next, A, B = model.linearize(q, u, 0.1)
    A_fd, B_fd = _fd_jacobians(model, q, u, 0.1)
    np.testing.assert_allclose(x_next, model.step(q, u, 0.1), rtol=0, atol=1e-14)
    assert_close_relative(A, A_fd, 1e-6, "A")
    assert_close_relative(B, B_fd, 1e-6, "B")


def test_quaternion_stays_normalised(mabi):
    rng = np.random.default_rng(3)
    model = KinematicModel(mabi)
    q = random_configuration(mabi, rng)
    for _ in range(500):
        q = model.step(q, rng.normal(size=mabi.nu), 0.05)
    assert abs(np.linalg.norm(q[3:7]) - 1.0) < 1e-12


def test_world_twist_turns_about_world_z_and_drives_along_heading(mabi):
    """On a pitched base the world variant yaws about world z; the base variant about its normal."""
    q = mabi.initial_configuration()
    pitch = 0.1
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, pitch, 0.0)).coeffs()
    u = np.zeros(mabi.nu)
    u[1] = 0.5  # yaw rate [rad/s]
    R0 = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
    for frame, axis in (("world", np.array([0, 0, 1.0])), ("base", R0[:, 2])):
        q1 = KinematicModel(mabi, frame).step(q, u, 1.0)
        R1 = pin.Quaternion(q1[6], *q1[3:6]).toRotationMatrix()
        omega = pin.log3(R1 @ R0.T)  # world-frame rotation vector
        np.testing.assert_allclose(omega, 0.5 * axis, atol=1e-12)
    u = np.zeros(mabi.nu)
    u[0] = 0.2  # forward speed [m/s]
    q1 = KinematicModel(mabi, "world").step(q, u, 2.0)
    np.testing.assert_allclose(q1[:3] - q[:3], 0.4 * R0[:, 0], atol=1e-12)  # r' = v R e_x


def test_step_is_exact_zero_order_hold(mabi):
    """One step of dt equals many small steps under the same input (exact integration)."""
    rng = np.random.default_rng(4)
    for frame in ("world", "base"):
        model = KinematicModel(mabi, frame)
        q = random_configuration(mabi, rng)
        u = rng.normal(size=mabi.nu)
        q_fine = q.copy()
        for _ in range(100):
            q_fine = model.step(q_fine, u, 0.01)
        assert np.abs(pin.difference(mabi.model, model.step(q, u, 1.0), q_fine)).max() < 1e-10
