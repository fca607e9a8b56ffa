"""wbmpc: whole-body kinematic model predictive control of mobile manipulators.

An implementation of Pankert & Hutter, "Whole-Body Kinematic Model Predictive Control for
Continuous Mobile Manipulation Tasks", as a library and a batch evaluation CLI::

    import wbmpc

    robot = wbmpc.load_robot("mabi_mobile", initial_arm_configuration="spray_forward")
    reference = wbmpc.tasks.line(robot, end=[0.0, -0.5, 0.0], speed=0.05)
    mpc = wbmpc.paper_mpc(robot, reference, solver="riccati")
    log = wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot))

The sub-packages are layers; each imports only those before it in this list:
:mod:`~wbmpc.model` (the robot and its scene), :mod:`~wbmpc.tasks` (references),
:mod:`~wbmpc.costs`, :mod:`~wbmpc.control` (OCP, MPC, policy), :mod:`~wbmpc.solvers`,
:mod:`~wbmpc.sim` (plants and the closed loop), :mod:`~wbmpc.evaluation` (the batch tool), then
:mod:`wbmpc.cli`. Importing ``wbmpc`` loads the library layers only; the batch tool's names
(``ExperimentConfig``, ``load_config``, ``evaluate``, ``run_trial``) and the physics plants
(``PyBulletPlant``, ``MuJoCoPlant``) are imported on first use.
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

from . import costs, model, tasks
from .control import (AffinePolicy, BaseCollisionConstraint, CollisionConstraint, ConstraintSet,
                      HardBounds, LQProblem, ModelPredictiveController, OptimalControlProblem,
                      Plan, PlanSolver)
from .costs import CostSum, InputCost, StateCost, paper_costs
from .errors import (ConfigError, NoSolutionError, RobotModelError, SolverNotFoundError,
                     SolverUnavailableError, WbmpcError)
from .jit import use_implementation
from .model import KinematicModel, Obstacle, Robot, Scene, load_robot
from .sim import KinematicPlant, Plant, SimulationLog, run_closed_loop, simulate
from .solvers import (QPBackend, QPResult, QPSettings, SolverSettings, make_mpc, make_ocp,
                      make_solver, paper_mpc, solver_names)
from .tasks import FunctionReference, Reference, Trajectory

#: The controller under its short name.
MPC = ModelPredictiveController

try:
    __version__ = version("wbmpc")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

#: Names imported on first use: (module, attribute).
_LAZY = {
    "ExperimentConfig": ("wbmpc.evaluation", "ExperimentConfig"),
    "load_config": ("wbmpc.evaluation", "load_config"),
    "evaluate": ("wbmpc.evaluation", "evaluate"),
    "run_trial": ("wbmpc.evaluation", "run_trial"),
    "PyBulletPlant": ("wbmpc.sim.pybullet_plant", "PyBulletPlant"),
    "MuJoCoPlant": ("wbmpc.sim.mujoco_plant", "MuJoCoPlant"),
}


def __getattr__(name: str):
    if name in _LAZY:
        module, attribute = _LAZY[name]
        value = getattr(import_module(module), attribute)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wbmpc' has no attribute {name!r}")


__all__ = [
    "__version__",
    "AffinePolicy",
    "BaseCollisionConstraint",
    "CollisionConstraint",
    "ConfigError",
    "ConstraintSet",
    "CostSum",
    "ExperimentConfig",
    "FunctionReference",
    "HardBounds",
    "InputCost",
    "KinematicModel",
    "KinematicPlant",
    "LQProblem",
    "MPC",
    "ModelPredictiveController",
    "MuJoCoPlant",
    "NoSolutionError",
    "Obstacle",
    "OptimalControlProblem",
    "Plan",
    "PlanSolver",
    "Plant",
    "PyBulletPlant",
    "QPBackend",
    "QPResult",
    "QPSettings",
    "Reference",
    "Robot",
    "RobotModelError",
    "Scene",
    "SimulationLog",
    "SolverNotFoundError",
    "SolverSettings",
    "SolverUnavailableError",
    "StateCost",
    "Trajectory",
    "WbmpcError",
    "costs",
    "evaluate",
    "load_config",
    "load_robot",
    "make_mpc",
    "make_ocp",
    "make_solver",
    "model",
    "paper_costs",
    "paper_mpc",
    "run_closed_loop",
    "run_trial",
    "simulate",
    "solver_names",
    "tasks",
    "use_implementation",
]
