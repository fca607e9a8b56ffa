"""Small helpers shared by the tests."""

import numpy as np
import pinocchio as pin


def random_configuration(robot, rng, base_tilt=0.2):
    """Random base pose (position, slightly tilted orientation) and arm angles within limits."""
    q = np.empty(robot.nq)
    q[:3] = rng.uniform(-1, 1, 3)
    rpy = np.array([rng.uniform(-base_tilt, base_tilt), rng.uniform(-base_tilt, base_tilt), rng.uniform(-np.pi, np.pi)])
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs()
    q[7:] = rng.uniform(robot.arm_q_lower + 0.1, robot.arm_q_upper - 0.1)
    return q


def assert_close_relative(actual, expected, rtol=1e-6, what=""):
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(1.0, float(np.abs(expected).max(initial=0.0)))
    err = float(np.abs(actual - expected).max(initial=0.0)) / scale
    assert err <= rtol, f"{what}: relative error {err:.3g} > {rtol:g}"
