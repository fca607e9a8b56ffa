"""What the robot is: its description, pinocchio model, kinematics and the paper's eq. (1), and
the scene around it.

The spec file's schema (:mod:`~wbmpc.model.robot_spec`, pydantic) is imported when a spec is
read; its classes are available here by name all the same.
"""

from .kinematic_model import KinematicModel, TwistFrame
from .node_kinematics import NodeKinematics
from .robot import Robot, load_robot, resolve_robot_spec_path
from .scene_distances import SceneDistances
from .self_distances import SelfDistances
from .obstacles import Obstacle, Scene

__all__ = [
    "Robot", "load_robot", "resolve_robot_spec_path",
    "RobotSpec", "ArmAttachment", "BaseSpec", "InputLimitSpec", "PackageFile",
    "KinematicModel", "TwistFrame", "NodeKinematics",
    "Obstacle", "Scene", "SceneDistances", "SelfDistances",
]

_SPEC_NAMES = ("RobotSpec", "ArmAttachment", "BaseSpec", "InputLimitSpec", "PackageFile")


def __getattr__(name: str):
    if name in _SPEC_NAMES:
        from . import robot_spec

        return getattr(robot_spec, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
