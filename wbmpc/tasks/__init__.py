"""What the robot should do: end-effector references (the cost terms read them).

A reference is a :class:`Reference` (``sample(times) -> (positions, rotations)``) or any Python
function of time returning a pose (:func:`as_reference`). :mod:`~wbmpc.tasks.trajectories`
builds the usual tasks for a robot: :func:`line`, :func:`circle`, :func:`waypoints`,
:func:`path` (from a file) and :func:`goal`.
"""

from .path_file import PathData, PathFileError, read_poses
from .reference import (CircleSegment, FunctionReference, GoalSegment, LineSegment, Reference,
                        Segment, SplineSegment, Trajectory, WaypointSegment, as_reference,
                        minimum_jerk_profile, pose_of, smooth_speed_profile)
from .trajectories import TaskFrame, circle, goal, line, path, stroke, task_frame, waypoints

__all__ = ["Reference", "FunctionReference", "as_reference", "pose_of", "Segment", "LineSegment",
           "CircleSegment", "WaypointSegment", "SplineSegment", "GoalSegment", "Trajectory",
           "smooth_speed_profile", "minimum_jerk_profile", "PathData", "PathFileError",
           "read_poses", "TaskFrame", "task_frame", "stroke", "line", "circle", "waypoints",
           "path", "goal"]
