"""End-effector tasks for a robot, as a script writes them: a line, a circle, timed waypoints, a
path from a file, a goal.

Each function returns a :class:`~wbmpc.tasks.reference.Trajectory` that starts at the robot's
end-effector pose at ``q0`` (default: its initial configuration) and reads, in time:

1. an approach (minimum jerk, ``approach_time`` [s]) from that pose to the start of the path;
2. a hold at the start (``settle_time`` [s]);
3. the path itself, the *recorded* segment a report scores;
4. a hold at its end (``tail_time`` [s]).

A goal is its own approach: the reference jumps (or ramps) to it at t = 0 and holds it for its
``time_limit``, then the tail.

Positions are offsets [m] from the initial end-effector position along the initial base
heading (x forward, y left, z up) with ``frame="relative"`` (the paper's experiment: the path
is commanded relative to the initial end-effector pose), world coordinates with
``frame="world"``. Orientations, quaternions (x, y, z, w), are on top of the initial
end-effector orientation (relative) or world orientations; ``None`` keeps the initial one.
The batch tool's trajectories (``trajectories:`` of a config) are built by these functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from ..model.lie import heading_rotation
from ..model.robot import Robot
from .path_file import read_poses
from .reference import (CircleSegment, GoalSegment, LineSegment, Segment, SplineSegment,
                        Trajectory, WaypointSegment)

__all__ = ["TaskFrame", "task_frame", "stroke", "line", "circle", "waypoints", "path", "goal",
           "APPROACH_TIME", "SETTLE_TIME", "TAIL_TIME", "LINE_SPEED", "RAMP_TIME"]

Frame = Literal["relative", "world"]
#: Minimum-jerk approach from the initial pose to the start of the path [s].
APPROACH_TIME = 4.0
#: Hold at the start of the path before it is recorded [s].
SETTLE_TIME = 0.5
#: Hold at the end [s].
TAIL_TIME = 1.0
#: Cruise speed of lines and circles [m/s].
LINE_SPEED = 0.1
#: Speed ramp-up and ramp-down time of lines and circles [s].
RAMP_TIME = 1.5


class TaskFrame(NamedTuple):
    """Where a task's numbers are measured.

    Attributes:
        origin: (3,) [m]: the initial end-effector position (relative) or the world origin.
        axes: (3, 3): the initial base heading's axes as columns (relative) or the identity.
        start_position, start_rotation: The end-effector pose at q0 [m], world frame.
        relative: Whether orientations are on top of the initial one.
    """

    origin: np.ndarray
    axes: np.ndarray
    start_position: np.ndarray
    start_rotation: np.ndarray
    relative: bool

    def point(self, v) -> np.ndarray:
        """World position [m] of the task coordinates ``v``."""
        if not self.relative:
            return np.array(v, dtype=float)
        return self.origin + self.axes @ np.asarray(v, dtype=float)

    def direction(self, v) -> np.ndarray:
        """World direction of the task axis ``v``."""
        if not self.relative:
            return np.array(v, dtype=float)
        return self.axes @ np.asarray(v, dtype=float)

    def orientation(self, quaternion) -> np.ndarray:
        """World rotation of an (x, y, z, w) quaternion (None: the initial orientation).

        Raises:
            ValueError: a zero quaternion.
        """
        if quaternion is None:
            return self.start_rotation
        qv = np.asarray(quaternion, dtype=float)
        norm = np.linalg.norm(qv)
        if qv.shape != (4,) or not norm > 0:
            raise ValueError(f"a quaternion is 4 values (x, y, z, w), not zero; got {qv.tolist()}")
        qv = qv / norm
        R = pin.Quaternion(qv[3], qv[0], qv[1], qv[2]).toRotationMatrix()
        return self.start_rotation @ R if self.relative else R


def task_frame(robot: Robot, q0: np.ndarray | None = None, frame: Frame = "relative") -> TaskFrame:
    """The :class:`TaskFrame` of a task for ``robot`` starting at ``q0`` (default: its initial
    configuration)."""
    if frame not in ("relative", "world"):
        raise ValueError(f"frame must be 'relative' or 'world', not {frame!r}")
    q0 = robot.initial_configuration() if q0 is None else np.asarray(q0, dtype=float)
    ee0 = robot.end_effector_placement(q0)
    p0, R0 = ee0.translation.copy(), ee0.rotation.copy()
    if frame == "relative":
        return TaskFrame(p0, heading_rotation(q0), p0, R0, True)
    return TaskFrame(np.zeros(3), np.eye(3), p0, R0, False)


def stroke(main: Segment, start: TaskFrame, approach_time: float = APPROACH_TIME,
           settle_time: float = SETTLE_TIME, tail_time: float = TAIL_TIME,
           name: str = "") -> Trajectory:
    """The trajectory around a recorded segment ``main``: the approach from the initial pose
    of ``start`` (turning on the way if the path starts in another orientation), the hold at
    its start, ``main``, and the hold at its end (module docstring). Durations [s], >= 0."""
    for what, value in (("approach_time", approach_time), ("settle_time", settle_time),
                        ("tail_time", tail_time)):
        if not value >= 0:
            raise ValueError(f"{what} must be >= 0 [s], got {value}")
    p0, R0 = start.start_position, start.start_rotation
    segments: list[Segment] = []
    if not isinstance(main, GoalSegment):
        first = main.positions(np.zeros(1))[0]
        first_rotation = main.rotations(np.zeros(1))[0]
        if approach_time > 0:
            if np.allclose(first_rotation, R0, atol=1e-12):
                segments.append(LineSegment(p0, first, R0, profile="min_jerk",
                                            duration=approach_time, label="approach"))
            else:  # the path starts in another orientation: turn while approaching it
                segments.append(GoalSegment(p0, R0, first, first_rotation, approach_time,
                                            transition="ramp", ramp_time=approach_time,
                                            label="approach"))
        if settle_time > 0:
            segments.append(LineSegment(first, first, first_rotation, profile="min_jerk",
                                        duration=settle_time, label="settle"))
    segments.append(main)
    if tail_time > 0:
        end_p = main.positions(np.array([main.duration]))[0]
        end_R = main.rotations(np.array([main.duration]))[0]
        segments.append(LineSegment(end_p, end_p, end_R, profile="min_jerk", duration=tail_time,
                                    label="tail"))
    return Trajectory(segments, name=name)


def line(robot: Robot, end: Sequence[float], start: Sequence[float] = (0.0, 0.0, 0.0), *,
         speed: float = LINE_SPEED, ramp_time: float = RAMP_TIME, run_up: bool = True,
         q0: np.ndarray | None = None, frame: Frame = "relative",
         approach_time: float = APPROACH_TIME, settle_time: float = SETTLE_TIME,
         tail_time: float = TAIL_TIME, name: str = "line") -> Trajectory:
    """A straight stroke from ``start`` to ``end`` [m] at the initial orientation, cruising at
    ``speed`` [m/s] with raised-cosine speed ramps of ``ramp_time`` [s]; with ``run_up`` the
    ramps lie outside [start, end] (a painter starts the stroke before opening the airbrush)
    and the recorded part is the constant-speed one.

    Example: a 1.5 m horizontal stroke to the right of the initial nozzle position, 0.3 m up::

        wbmpc.tasks.line(robot, end=[0, -0.75, 0.3], start=[0, 0.75, 0.3], speed=0.05)
    """
    frame_ = task_frame(robot, q0, frame)
    if np.array_equal(np.asarray(start, float), np.asarray(end, float)):
        raise ValueError("line start and end coincide (zero-length trajectory)")
    main = LineSegment(frame_.point(start), frame_.point(end), frame_.start_rotation, speed=speed,
                       ramp_time=ramp_time, recorded=True, label="line", run_up=run_up)
    return stroke(main, frame_, approach_time, settle_time, tail_time, name)


def circle(robot: Robot, center: Sequence[float], radius: float, *,
           axis_1: Sequence[float] = (0.0, 1.0, 0.0), axis_2: Sequence[float] = (0.0, 0.0, 1.0),
           speed: float = LINE_SPEED, ramp_time: float = RAMP_TIME, turns: float = 1.0,
           q0: np.ndarray | None = None, frame: Frame = "relative",
           approach_time: float = APPROACH_TIME, settle_time: float = SETTLE_TIME,
           tail_time: float = TAIL_TIME, name: str = "circle") -> Trajectory:
    """A circle of ``radius`` [m] about ``center`` in the plane of ``axis_1``, ``axis_2``,
    starting at ``center + radius axis_1`` and turning ``turns`` times towards ``axis_2`` at
    ``speed`` [m/s]; the initial orientation."""
    frame_ = task_frame(robot, q0, frame)
    main = CircleSegment(frame_.point(center), radius, frame_.direction(axis_1),
                         frame_.direction(axis_2), frame_.start_rotation, speed=speed,
                         ramp_time=ramp_time, turns=turns, recorded=True, label="circle")
    return stroke(main, frame_, approach_time, settle_time, tail_time, name)


def waypoints(robot: Robot, times: Sequence[float], positions: Sequence[Sequence[float]],
              quaternions: Sequence[Sequence[float] | None] | None = None, *,
              interpolation: Literal["smooth", "linear"] = "smooth", q0: np.ndarray | None = None,
              frame: Frame = "relative", approach_time: float = APPROACH_TIME,
              settle_time: float = SETTLE_TIME, tail_time: float = TAIL_TIME,
              name: str = "waypoints", label: str = "waypoint path") -> Trajectory:
    """Timed poses (``times`` [s] from 0, strictly increasing; ``positions`` [m];
    ``quaternions`` (x, y, z, w) or None each, for the initial orientation), joined by a
    quintic spline resting at both ends (``smooth``) or straight segments with slerp
    (``linear``)."""
    if interpolation not in ("smooth", "linear"):
        raise ValueError(f"interpolation must be 'smooth' or 'linear', not {interpolation!r}")
    frame_ = task_frame(robot, q0, frame)
    quaternions = [None] * len(times) if quaternions is None else list(quaternions)
    if not len(times) == len(positions) == len(quaternions):
        raise ValueError(f"{len(times)} times, {len(positions)} positions and {len(quaternions)} "
                         "quaternions: give one of each per waypoint")
    rotations = [frame_.orientation(q) for q in quaternions]
    quats = np.array([pin.Quaternion(R).coeffs() for R in rotations])
    kind = SplineSegment if interpolation == "smooth" else WaypointSegment
    main = kind(np.asarray(times, float), [frame_.point(p) for p in positions], quats,
                recorded=True, label=label)
    return stroke(main, frame_, approach_time, settle_time, tail_time, name)


def path(robot: Robot, file, *, interpolation: Literal["smooth", "linear"] = "smooth",
         q0: np.ndarray | None = None, frame: Frame = "relative",
         approach_time: float = APPROACH_TIME, settle_time: float = SETTLE_TIME,
         tail_time: float = TAIL_TIME, name: str = "path") -> Trajectory:
    """Timed poses from a CSV or ``.npz`` file (:func:`~wbmpc.tasks.path_file.read_poses`: a CAD
    export, a recorded demonstration), as :func:`waypoints`.

    Raises:
        PathFileError: the file cannot be read (the message names FILE:ROW:COLUMN).
    """
    data = read_poses(file)
    return waypoints(robot, data.times, data.positions, list(data.quaternions),
                     interpolation=interpolation, q0=q0, frame=frame, approach_time=approach_time,
                     settle_time=settle_time, tail_time=tail_time, name=name, label="path")


def goal(robot: Robot, position: Sequence[float], quaternion: Sequence[float] | None = None, *,
         time_limit: float, transition: Literal["jump", "ramp"] = "jump", ramp_time: float = 0.0,
         turn_axis: Sequence[float] | None = None, q0: np.ndarray | None = None,
         frame: Frame = "relative", tail_time: float = TAIL_TIME, name: str = "goal") -> Trajectory:
    """A pose to reach by ``time_limit`` [s] and hold: the reference jumps to it at t = 0
    (``jump``) or moves there rest to rest in ``ramp_time`` [s] (``ramp``), turning about
    ``turn_axis`` (world frame, the positive sense) or the shortest way."""
    frame_ = task_frame(robot, q0, frame)
    main = GoalSegment(frame_.start_position, frame_.start_rotation, frame_.point(position),
                       frame_.orientation(quaternion), duration=time_limit,
                       transition=transition, ramp_time=ramp_time, turn_axis=turn_axis,
                       recorded=True, label="goal")
    return stroke(main, frame_, tail_time=tail_time, name=name)
