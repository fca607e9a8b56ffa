"""Cost terms of the whole-body MPC (paper eq. 4)."""

from .barrier import RelaxedBarrier
from .base_collision import BaseCollision
from .cost import InputCost, StateCost
from .end_effector_tracking import EndEffectorTracking
from .input_regularization import InputRegularization
from .joint_limits import InputLimits, JointPositionLimits

__all__ = [
    "RelaxedBarrier",
    "StateCost",
    "InputCost",
    "EndEffectorTracking",
    "JointPositionLimits",
    "InputLimits",
    "BaseCollision",
    "InputRegularization",
]
