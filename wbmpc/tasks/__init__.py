"""What the robot should do: time-parametrised end-effector references (the cost terms read them)."""

from .reference import (CircleSegment, LineSegment, Reference, Segment, Trajectory,
                        WaypointSegment, minimum_jerk_profile, smooth_speed_profile)

__all__ = ["Reference", "Segment", "LineSegment", "CircleSegment", "WaypointSegment", "Trajectory",
           "smooth_speed_profile", "minimum_jerk_profile"]
