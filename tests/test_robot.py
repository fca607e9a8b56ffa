import math
import shutil

import numpy as np
import pinocchio as pin
import pytest

from wbmpc.errors import RobotModelError
from wbmpc.resources import robots_dir
from wbmpc.model.robot import load_robot


def _arm_chain_pose(robot, q_arm, frame="WRIST_2"):
    """Oracle set-up of the reference page: arm_base at the origin raised by 0.2 m, no mount rotation."""
    q = robot.configuration(arm=np.asarray(q_arm, float))
    arm_base = robot.frame_placement(q, "arm_base")
    target = robot.frame_placement(q, frame)
    relative = arm_base.actInv(target)
    return relative.translation + np.array([0.0, 0.0, 0.2]), relative.rotation


@pytest.mark.parametrize(
    "q_arm, position, quaternion",
    [
        ((0, 0, 0, 0, 0, 0), (-0.04, 1.35, 0.389), (-0.5, 0.5, 0.5, 0.5)),
        ((2.5, -1, 1.5, 0, 1, 0), (-0.4874, -0.7193, 0.6146), (0.89344, 0.44779, -0.03164, 0.01586)),
    ],
)
def test_arm_chain_forward_kinematics_oracles(mabi, q_arm, position, quaternion):
    p, R = _arm_chain_pose(mabi, q_arm)
    np.testing.assert_allclose(p, position, atol=1e-4)
    R_oracle = pin.Quaternion(quaternion[3], *quaternion[:3]).normalized().toRotationMatrix()
    assert np.linalg.norm(pin.log3(R_oracle.T @ R)) < 1e-4


def test_full_robot_default_configuration_oracle(mabi):
    q = mabi.initial_configuration()
    ee = mabi.end_effector_placement(q)
    np.testing.assert_allclose(ee.translation, (0.55, -0.04, 1.0071), atol=1e-4)
    quat = pin.Quaternion(ee.rotation).coeffs()
    oracle = np.array([0.7071068, -0.7071068, 0.0, 0.0])
    assert min(np.abs(quat - oracle).max(), np.abs(quat + oracle).max()) < 1e-4
    np.testing.assert_allclose(mabi.frame_placement(q, "WRIST_2").translation, (0.55, -0.04, 1.189), atol=1e-4)


def test_the_spraying_pose_points_the_nozzle_forward_at_the_documented_tip():
    """``spray_forward``: the tool z axis along the base's x axis, the tip where robot.yaml says."""
    robot = load_robot("mabi_mobile", initial_arm_configuration="spray_forward")
    q = robot.initial_configuration()
    np.testing.assert_allclose(q[7:], robot.spec.named_arm_configurations["spray_forward"])
    ee = robot.end_effector_placement(q)
    np.testing.assert_allclose(ee.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(ee.translation, (0.950, -0.040, 0.697), atol=1e-3)
    assert np.all(robot.arm_q_lower < q[7:]) and np.all(q[7:] < robot.arm_q_upper)
    given = load_robot("mabi_mobile", initial_arm_configuration=list(q[7:]))
    np.testing.assert_array_equal(given.initial_configuration(), q)
    with pytest.raises(RobotModelError, match="named: spray_forward"):
        load_robot("mabi_mobile", initial_arm_configuration="rest")


def test_model_layout_and_limits(mabi):
    assert (mabi.nq, mabi.nv, mabi.nu) == (13, 12, 8)
    assert list(mabi.model.names)[2:] == list(mabi.spec.arm_joints)
    np.testing.assert_allclose(mabi.arm_q_lower[1], -math.pi, atol=1e-5)
    np.testing.assert_allclose(mabi.arm_q_upper[1], 0.0)
    np.testing.assert_allclose(mabi.input_upper[2:], [1.309, 1.309, 2.53073, 2.53073, 4.79966, 4.79966])


def test_second_robot_from_example_robot_data(ur5):
    assert (ur5.nq, ur5.nv, ur5.nu) == (13, 12, 8)
    q = ur5.initial_configuration()
    ee = ur5.end_effector_placement(q)
    assert np.all(np.isfinite(ee.translation))
    # the arm is mounted on the base: moving the base moves the tool by the same amount
    q2 = q.copy()
    q2[0] += 0.3
    np.testing.assert_allclose(ur5.end_effector_placement(q2).translation - ee.translation, [0.3, 0, 0], atol=1e-12)


def test_unknown_robot_lists_bundled_names():
    with pytest.raises(RobotModelError, match="mabi_mobile"):
        load_robot("no_such_robot")


def _copy_robot(tmp_path, edit_spec=None, edit_urdf=None):
    src = robots_dir() / "mabi_mobile"
    dst = tmp_path / "robot"
    shutil.copytree(src, dst)
    if edit_spec:
        path = dst / "robot.yaml"
        path.write_text(edit_spec(path.read_text()))
    if edit_urdf:
        path = dst / "mabi_mobile.urdf"
        path.write_text(edit_urdf(path.read_text()))
    return dst


def test_unknown_frame_is_reported_with_valid_names(tmp_path):
    folder = _copy_robot(tmp_path, edit_spec=lambda s: s.replace("end_effector_frame: ENDEFFECTOR", "end_effector_frame: NOZZLE"))
    with pytest.raises(RobotModelError, match=r"'NOZZLE'.*frames: .*ENDEFFECTOR"):
        load_robot(folder)


def test_inverted_limits_are_rejected(tmp_path):
    folder = _copy_robot(tmp_path, edit_urdf=lambda s: s.replace('lower="-2.47837" upper="2.47837"', 'lower="2.47837" upper="-2.47837"'))
    with pytest.raises(RobotModelError, match="EL_FLE"):
        load_robot(folder)


def test_unknown_arm_joint_is_reported(tmp_path):
    folder = _copy_robot(tmp_path, edit_spec=lambda s: s.replace("WR_ROT]", "WRIST_ROLL]"))
    with pytest.raises(RobotModelError, match="WRIST_ROLL"):
        load_robot(folder)


def test_malformed_urdf_is_a_robot_error(tmp_path):
    folder = _copy_robot(tmp_path, edit_urdf=lambda s: s[: len(s) // 2])
    with pytest.raises(RobotModelError, match="mabi_mobile.urdf"):
        load_robot(folder)
