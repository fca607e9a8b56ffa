"""Cost terms of the whole-body MPC (paper eq. 4): one class per term, and their named sum."""

from .barrier import RelaxedBarrier
from .base_collision import BaseCollision
from .cost import CostTerm, InputCost, StateCost
from .cost_sum import CostSum
from .end_effector_tracking import EndEffectorTracking
from .environment_collision import EnvironmentCollision, SelfCollision
from .input_regularization import InputRegularization
from .joint_limits import InputLimits, JointPositionLimits

__all__ = [
    "RelaxedBarrier",
    "CostTerm",
    "StateCost",
    "InputCost",
    "CostSum",
    "EndEffectorTracking",
    "JointPositionLimits",
    "InputLimits",
    "BaseCollision",
    "EnvironmentCollision",
    "SelfCollision",
    "InputRegularization",
]
