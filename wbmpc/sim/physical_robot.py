"""What the physics plants (PyBullet, MuJoCo) read from a robot's URDF beyond the MPC's model:
its castors, the efforts of its joints, and how it stands on its wheels."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from ..errors import WbmpcError
from ..model.robot import Robot

__all__ = ["castor_joints", "joint_efforts", "standing_configuration"]


def _joints(robot: Robot) -> list[ET.Element]:
    return ET.parse(robot.description_urdf).getroot().findall("joint")


def castor_joints(robot: Robot) -> list[str]:
    """The base's sprung castors: the prismatic joints of the URDF whose parent is the base
    link (a gripper's prismatic fingers hang below the arm, not the base)."""
    return [j.get("name") for j in _joints(robot)
            if j.get("type") == "prismatic" and j.find("parent").get("link") == robot.spec.base_frame
            and j.get("name") not in robot.spec.arm_joints]


def joint_efforts(robot: Robot) -> dict[str, float]:
    """``<limit effort>`` [N m or N] of every movable joint of the URDF (0 when not given)."""
    out = {}
    for joint in _joints(robot):
        if joint.get("type") in ("revolute", "continuous", "prismatic"):
            limit = joint.find("limit")
            out[joint.get("name")] = float(limit.get("effort", 0.0)) if limit is not None else 0.0
    return out


def wheel_child_link(robot: Robot, joint: str) -> str:
    """Name of the link a (locked) joint of the URDF moves (its child frame)."""
    model = robot.model
    if model.existFrame(joint, pin.FrameType.FIXED_JOINT):
        idx = model.getFrameId(joint, pin.FrameType.FIXED_JOINT)
        for child in model.frames:
            if child.parentFrame == idx and child.type == pin.FrameType.BODY:
                return child.name
    raise WbmpcError(f"robot {robot.spec.name!r}: no link found below the wheel joint {joint!r}")


def standing_configuration(robot: Robot, q: np.ndarray) -> np.ndarray:
    """q with the base height [m] that puts the wheels on the ground (z = 0); castors at 0."""
    q_start = np.array(q, dtype=float)
    wheel = wheel_child_link(robot, robot.spec.base.wheel_joints[0])
    wheel_z = robot.frame_placement(q_start, wheel).translation[2] - q_start[2]
    q_start[2] = robot.spec.base.wheel_radius - wheel_z
    return q_start
