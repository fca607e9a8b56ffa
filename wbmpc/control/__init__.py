"""What the controller is: the OCP and its LQ subproblem, plans, the MPC and its affine policy.

The MPC receives its solver through :class:`~wbmpc.control.mpc.PlanSolver`; this layer never
imports :mod:`wbmpc.solvers`.
"""

from .affine_policy import AffinePolicy
from .constraints import (BaseCollisionConstraint, CollisionConstraint, ConstraintSet,
                          StateConstraint)
from .lq_problem import LQProblem
from .mpc import ModelPredictiveController, PlanSolver
from .ocp import HardBounds, OptimalControlProblem
from .plan import Plan

__all__ = ["AffinePolicy", "BaseCollisionConstraint", "CollisionConstraint", "ConstraintSet",
           "StateConstraint", "LQProblem", "ModelPredictiveController", "PlanSolver", "HardBounds",
           "OptimalControlProblem", "Plan"]
