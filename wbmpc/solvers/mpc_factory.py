"""Controllers built from a robot, a reference and solver names: the short path of a script.

:func:`make_mpc` puts an :class:`~wbmpc.control.OptimalControlProblem` and the named solver
together (the first plan solved to convergence, then one real-time iteration per update);
:func:`paper_mpc` builds the paper's whole controller for a robot and a reference. The batch
tool builds its controllers through the same two functions.
"""

from __future__ import annotations

from dataclasses import replace

from ..control.mpc import ModelPredictiveController
from ..control.constraints import ConstraintSet
from ..control.ocp import HardBounds, OptimalControlProblem
from ..costs import CostSum, EnvironmentCollision, paper_costs
from ..model.kinematic_model import KinematicModel, TwistFrame
from ..model.robot import Robot
from .ocp_solver import SolverSettings
from .registry import make_solver

__all__ = ["make_mpc", "make_ocp", "paper_mpc", "INITIAL_SOLVE"]

#: How the first plan is solved: to convergence, with the merit line search.
INITIAL_SOLVE = dict(max_iterations=50, tolerance=1e-8, line_search=True)


def make_ocp(robot: Robot, costs: CostSum, *, horizon: float = 2.0, steps: int = 20,
             twist_frame: TwistFrame = "world", terminal_weight: float = 1.0,
             hard_bounds: HardBounds = HardBounds(),
             constraints: ConstraintSet | None = None) -> OptimalControlProblem:
    """The OCP of ``costs`` for ``robot`` over ``horizon`` [s] in ``steps`` stages (the paper:
    2 s, 20 stages of 0.1 s), eq. (1) with the yaw rate about world z (``twist_frame``);
    ``hard_bounds`` and ``constraints`` (hard collision constraints) make its QP inequality
    constrained."""
    if not horizon > 0:
        raise ValueError(f"horizon must be positive [s], got {horizon}")
    return OptimalControlProblem(KinematicModel(robot, twist_frame), costs, steps, horizon / steps,
                                 terminal_weight=terminal_weight, hard_bounds=hard_bounds,
                                 constraints=constraints)


def make_mpc(ocp: OptimalControlProblem, solver: str = "riccati",
             settings: SolverSettings = SolverSettings(), *, rate_hz: float = 100.0,
             policy_rate_hz: float = 250.0) -> ModelPredictiveController:
    """The MPC of ``ocp`` with the solver registered as ``solver`` (``wbmpc solvers`` lists
    them): ``settings`` for every update (default: one real-time iteration), the same solver
    run to convergence (:data:`INITIAL_SOLVE`) for the first plan.

    Raises:
        SolverNotFoundError: unknown name (the message lists the valid ones).
        SolverUnavailableError: not installed here (names the extra), or it cannot enforce
            the OCP's hard bounds.
    """
    return ModelPredictiveController(
        ocp, make_solver(solver, ocp, settings),
        make_solver(solver, ocp, replace(settings, **INITIAL_SOLVE)),
        rate_hz=rate_hz, policy_rate_hz=policy_rate_hz)


def paper_mpc(robot: Robot, reference, solver: str = "riccati", *, scene=None,
              horizon: float = 2.0, steps: int = 20, terminal_weight: float = 1.0,
              twist_frame: TwistFrame = "world", rate_hz: float = 100.0,
              policy_rate_hz: float = 250.0, settings: SolverSettings = SolverSettings(),
              **cost_options) -> ModelPredictiveController:
    """The paper's controller for ``robot`` tracking ``reference`` (a
    :class:`~wbmpc.tasks.Reference` or any function of time returning a pose): the cost set
    of :func:`~wbmpc.costs.paper_costs` (``cost_options`` are its keywords: weights, barrier
    thresholds, limits), a ``scene``'s obstacles kept off by
    :class:`~wbmpc.costs.EnvironmentCollision` (its defaults), the 2 s horizon, the MPC at
    100 Hz and the affine policy at 250 Hz.

    Example::

        robot = wbmpc.load_robot("mabi_mobile", initial_arm_configuration="spray_forward")
        mpc = wbmpc.paper_mpc(robot, wbmpc.tasks.line(robot, end=[0, -0.5, 0]))
        mpc.costs["end_effector"].weight = 20.0
    """
    costs = paper_costs(robot, reference, **cost_options)
    if scene:
        costs.add("environment_collision", EnvironmentCollision.for_scene(robot, scene))
    ocp = make_ocp(robot, costs, horizon=horizon, steps=steps, twist_frame=twist_frame,
                   terminal_weight=terminal_weight)
    return make_mpc(ocp, solver, settings, rate_hz=rate_hz, policy_rate_hz=policy_rate_hz)
