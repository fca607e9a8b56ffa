"""wbmpc: whole-body kinematic model predictive control of mobile manipulators.

An implementation of Pankert & Hutter, "Whole-Body Kinematic Model Predictive Control for
Continuous Mobile Manipulation Tasks", as a library and a batch evaluation CLI.

The sub-packages are layers; each imports only those before it in this list:
:mod:`~wbmpc.model` (the robot), :mod:`~wbmpc.tasks` (references), :mod:`~wbmpc.costs`,
:mod:`~wbmpc.control` (OCP, MPC, policy), :mod:`~wbmpc.solvers`, :mod:`~wbmpc.sim` (plants and
the closed loop), :mod:`~wbmpc.evaluation` (the batch tool), then :mod:`wbmpc.cli`.
"""

from importlib.metadata import PackageNotFoundError, version

from .control import (AffinePolicy, HardBounds, LQProblem, ModelPredictiveController,
                      OptimalControlProblem, Plan, PlanSolver)
from .costs import CostSum
from .errors import (ConfigError, NoSolutionError, RobotModelError, SolverNotFoundError,
                     SolverUnavailableError, WbmpcError)
from .evaluation import ExperimentConfig, evaluate, load_config, run_trial
from .model import KinematicModel, Robot, load_robot
from .sim import KinematicPlant, Plant, run_closed_loop
from .solvers import make_solver

try:
    __version__ = version("wbmpc")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

__all__ = [
    "__version__",
    "AffinePolicy",
    "ConfigError",
    "CostSum",
    "ExperimentConfig",
    "HardBounds",
    "KinematicModel",
    "KinematicPlant",
    "LQProblem",
    "ModelPredictiveController",
    "NoSolutionError",
    "OptimalControlProblem",
    "Plan",
    "PlanSolver",
    "Plant",
    "Robot",
    "RobotModelError",
    "SolverNotFoundError",
    "SolverUnavailableError",
    "WbmpcError",
    "evaluate",
    "load_config",
    "load_robot",
    "make_solver",
    "run_closed_loop",
    "run_trial",
]
