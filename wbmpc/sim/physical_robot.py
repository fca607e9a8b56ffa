"""What the physics plants (PyBullet, MuJoCo) share: what they read from a robot's URDF beyond
the MPC's model (its castors, the efforts of its joints, how it stands on its wheels) and the
stepping of the Plant protocol (:class:`SteppedPhysicsPlant`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from ..errors import WbmpcError
from ..model.robot import Robot
from .estimator import PROFILES, StateEstimator
from .plant import PlantSample, period_us

__all__ = ["castor_joints", "joint_efforts", "standing_configuration", "wheel_ground_height",
           "SteppedPhysicsPlant"]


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


def wheel_ground_height(robot: Robot, q: np.ndarray) -> float:
    """World height [m] of the driven wheels' lowest point at configuration q (where the floor
    is for a robot standing on them)."""
    wheel = wheel_child_link(robot, robot.spec.base.wheel_joints[0])
    return float(robot.frame_placement(q, wheel).translation[2] - robot.spec.base.wheel_radius)


def standing_configuration(robot: Robot, q: np.ndarray) -> np.ndarray:
    """q with the base height [m] that puts the wheels on the ground (z = 0); castors at 0."""
    q_start = np.array(q, dtype=float)
    q_start[2] -= wheel_ground_height(robot, q_start)
    return q_start

class SteppedPhysicsPlant:
    """What the physics plants share: standing the robot up and settling it, stepping whole
    physics steps while the estimator observes every one, and sampling at the steps.

    A subclass calls :meth:`_init_stepping` first and provides ``place(q)``, ``command(u)``,
    ``step()`` and ``true_state()``.
    """

    def _init_stepping(self, robot: Robot, physics_hz: float, estimator, settle_time: float,
                       engine: str) -> None:
        """The clock [µs], the estimator (default: exact) and the checks every engine needs."""
        if robot.spec.base.wheel_joints is None:
            raise WbmpcError(f"robot {robot.spec.name!r} names no wheel_joints; the {engine} "
                             "plant drives the base through its wheels")
        self.robot = robot
        self.step_us = period_us(physics_hz, "simulation.physics_hz")
        self.physics_dt = 1.0 / physics_hz
        self.time_us = 0
        self.settle_time = float(settle_time)
        self.estimator = estimator or StateEstimator(PROFILES["ideal"], 0, self.physics_dt, robot.n_arm)
        self._last_measurement: np.ndarray | None = None

    def reset(self, q: np.ndarray) -> np.ndarray:
        """Stand the robot on its wheels at q's planar pose and arm configuration, hold it still
        for ``settle_time`` [s] (the suspension settles), and start the clock: returns the true
        state at time 0."""
        self.place(standing_configuration(self.robot, q))
        self.command(np.zeros(self.robot.nu))
        for _ in range(int(round(self.settle_time / self.physics_dt))):
            self.step()
        self.time_us = 0
        x0 = self.true_state()
        self.estimator.observe(x0)
        return x0

    def advance_to(self, t_us: int) -> None:
        while self.time_us < t_us:
            self.step()
            self.time_us += self.step_us
            self.estimator.observe(self.true_state())

    def measured_state(self) -> np.ndarray:
        self._last_measurement = self.estimator.estimate()
        return self._last_measurement

    def sample(self, t: float) -> PlantSample:
        """The state and last measurement at the current physics step (a physics engine has no
        motion between its steps), stamped with the current time."""
        return PlantSample(self.time_us * 1e-6, self.true_state(), self._last_measurement)
