"""What the robot should do: time-parametrised end-effector references (the cost terms read them)."""

from .path_file import PathData, PathFileError, read_poses
from .reference import (CircleSegment, GoalSegment, LineSegment, Reference, Segment, SplineSegment,
                        Trajectory, WaypointSegment, minimum_jerk_profile, smooth_speed_profile)

__all__ = ["Reference", "Segment", "LineSegment", "CircleSegment", "WaypointSegment",
           "SplineSegment", "GoalSegment", "Trajectory", "smooth_speed_profile",
           "minimum_jerk_profile", "PathData", "PathFileError", "read_poses"]
