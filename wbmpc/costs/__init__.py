"""Cost terms of the whole-body MPC (paper eq. 4): one class per term, their named, weighted sum,
and the paper's cost set.

A term provides its value, gradient and Gauss-Newton Hessian (:meth:`StateCost.evaluate`),
and optionally a compiled kernel of one fixed signature (:mod:`wbmpc.costs.cost`) that the sum
composes with the others into one call (:mod:`wbmpc.costs.composition`).
"""

from .barrier import RelaxedBarrier
from .base_collision import BaseCollision
from .composition import ComposedCosts
from .cost import CostTerm, InputCost, StateCost
from .cost_sum import CostSum
from .end_effector_tracking import EndEffectorTracking
from .environment_collision import EnvironmentCollision, SelfCollision
from .input_regularization import InputRegularization
from .joint_limits import InputLimits, JointPositionLimits
from .paper import COST_NAMES, PAPER_DELTA, PAPER_WEIGHTS, paper_costs

__all__ = [
    "RelaxedBarrier",
    "CostTerm",
    "StateCost",
    "InputCost",
    "CostSum",
    "ComposedCosts",
    "EndEffectorTracking",
    "JointPositionLimits",
    "InputLimits",
    "BaseCollision",
    "EnvironmentCollision",
    "SelfCollision",
    "InputRegularization",
    "paper_costs",
    "PAPER_WEIGHTS",
    "PAPER_DELTA",
    "COST_NAMES",
]
