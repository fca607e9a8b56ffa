"""What the robot is: its description, pinocchio model, kinematics and the paper's eq. (1)."""

from .kinematic_model import KinematicModel, TwistFrame
from .node_kinematics import NodeKinematics
from .robot import Robot, load_robot, resolve_robot_spec_path
from .robot_spec import ArmAttachment, BaseSpec, InputLimitSpec, PackageFile, RobotSpec

__all__ = [
    "Robot", "load_robot", "resolve_robot_spec_path",
    "RobotSpec", "ArmAttachment", "BaseSpec", "InputLimitSpec", "PackageFile",
    "KinematicModel", "TwistFrame", "NodeKinematics",
]
