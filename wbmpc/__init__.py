"""wbmpc: whole-body kinematic model predictive control of mobile manipulators.

An implementation of Pankert & Hutter, "Whole-Body Kinematic Model Predictive Control for
Continuous Mobile Manipulation Tasks", as a library and a batch evaluation CLI.
"""

from importlib.metadata import PackageNotFoundError, version

from .config import ExperimentConfig, load_config
from .dynamics import KinematicModel
from .errors import (ConfigError, NoSolutionError, RobotModelError, SolverNotFoundError,
                     SolverUnavailableError, WbmpcError)
from .mpc import ModelPredictiveController
from .ocp import LQProblem, OptimalControlProblem
from .plan import Plan
from .policy import AffinePolicy
from .robot import Robot, load_robot

try:
    __version__ = version("wbmpc")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

__all__ = [
    "__version__",
    "AffinePolicy",
    "ConfigError",
    "ExperimentConfig",
    "KinematicModel",
    "LQProblem",
    "ModelPredictiveController",
    "NoSolutionError",
    "OptimalControlProblem",
    "Plan",
    "Robot",
    "RobotModelError",
    "SolverNotFoundError",
    "SolverUnavailableError",
    "WbmpcError",
    "load_config",
    "load_robot",
]
