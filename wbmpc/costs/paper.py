"""The paper's cost set (eq. 4) as one function, with the paper's weights as its defaults.

``L = lambda_0 C_ee + lambda_1 C_joint_pos + lambda_2 C_joint_vel + lambda_3 C_base_collision
+ u^T R u`` with lambda_0 = 10, lambda_1..3 = 1e-3, R = I and the relaxed barriers' delta = 0.1
(Pankert & Hutter, Sec. II-C). The batch tool's config schema takes its defaults from here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..model.robot import Robot
from ..tasks.reference import Reference
from .barrier import RelaxedBarrier
from .base_collision import BaseCollision
from .cost_sum import CostSum
from .end_effector_tracking import EndEffectorTracking
from .input_regularization import InputRegularization
from .joint_limits import InputLimits, JointPositionLimits

__all__ = ["paper_costs", "PAPER_WEIGHTS", "PAPER_DELTA", "BASE_COLLISION_DELTA", "BASE_COLLISION_MARGIN",
           "BASE_COLLISION_SIGMA", "COST_NAMES"]

#: The paper's lambda_0..3 by the name of the term they weigh.
PAPER_WEIGHTS = {"end_effector": 10.0, "joint_position": 1e-3, "joint_velocity": 1e-3,
                 "base_collision": 1e-3}
#: The paper's relaxed-barrier threshold (joint position and velocity limits).
PAPER_DELTA = 0.1
#: The base-collision barrier's threshold: the authors' code's 1e-4 (the paper's delta = 0.1 is
#: for the joint limits; at the paper's weight it lets the end effector about 2 cm into the
#: footprint's margin).
BASE_COLLISION_DELTA = 1e-4
#: Clearance [m] added to the base footprint by the base-collision cost.
BASE_COLLISION_MARGIN = 0.05
#: Scale of the base-collision constraint functions [1/m, 1/m^2].
BASE_COLLISION_SIGMA = 10.0
#: The names of :func:`paper_costs`' terms, in evaluation order.
COST_NAMES = ("end_effector", "joint_position", "base_collision", "input", "joint_velocity")


def paper_costs(robot: Robot, reference: Reference, *, end_effector: float = PAPER_WEIGHTS["end_effector"],
                joint_position: float | None = PAPER_WEIGHTS["joint_position"],
                joint_velocity: float | None = PAPER_WEIGHTS["joint_velocity"],
                base_collision: float | None = PAPER_WEIGHTS["base_collision"],
                input_weights: Sequence[float] | None = None, delta: float = PAPER_DELTA,
                joint_margin: float = 0.0, input_lower: Sequence[float] | None = None,
                input_upper: Sequence[float] | None = None,
                base_collision_delta: float | None = BASE_COLLISION_DELTA,
                base_collision_margin: float = BASE_COLLISION_MARGIN,
                base_collision_sigma: float = BASE_COLLISION_SIGMA,
                base_collision_reach: float | None = None) -> CostSum:
    """The paper's cost terms for ``robot`` tracking ``reference``, named as a config's
    ``weights:`` keys (:data:`COST_NAMES`):

    - ``end_effector``: :class:`EndEffectorTracking` of ``reference`` (a
      :class:`~wbmpc.tasks.Reference` or any callable of time returning a pose), lambda_0;
    - ``joint_position``: :class:`JointPositionLimits` within the robot's limits less
      ``joint_margin`` [rad], lambda_1 (None: no term, e.g. when the limits are hard
      constraints);
    - ``base_collision``: :class:`BaseCollision` on the robot's footprint and reach, lambda_3,
      its own barrier threshold ``base_collision_delta`` (default
      :data:`BASE_COLLISION_DELTA`; None: ``delta``) (weight None: no term, e.g. when the
      base collision is a hard constraint);
    - ``input``: uᵀRu with ``R = diag(input_weights)`` (default: I);
    - ``joint_velocity``: :class:`InputLimits` on ``input_lower``..``input_upper``
      [m/s, rad/s, rad/s...] (default: the robot's), lambda_2 (None: no term).

    Raises:
        ValueError: a weight, a limit or ``input_weights`` that does not fit the robot (the
            message names it).
    """
    nu = robot.nu
    R = np.ones(nu) if input_weights is None else np.asarray(input_weights, dtype=float).ravel()
    if R.shape != (nu,):
        raise ValueError(f"input_weights: {R.size} values for the {nu} inputs of robot "
                         f"{robot.spec.name!r} [v, omega, qdot_arm ({nu - 2})]")
    lower = robot.input_lower if input_lower is None else np.asarray(input_lower, dtype=float)
    upper = robot.input_upper if input_upper is None else np.asarray(input_upper, dtype=float)
    barrier = RelaxedBarrier(delta)
    spec = robot.spec.base
    costs = CostSum()
    costs.bind(robot.nq, robot.nv, nu)
    costs.add("end_effector", EndEffectorTracking(end_effector, reference))
    if joint_position is not None:
        costs.add("joint_position", JointPositionLimits(joint_position, robot.arm_q_lower,
                                                        robot.arm_q_upper, barrier,
                                                        margin=joint_margin))
    base_barrier = barrier if base_collision_delta is None else RelaxedBarrier(base_collision_delta)
    if base_collision is not None:
        costs.add("base_collision", BaseCollision(base_collision, spec.footprint,
                                                  base_collision_reach or spec.reach, base_barrier,
                                                  margin=base_collision_margin,
                                                  sigma=base_collision_sigma))
    costs.add("input", InputRegularization(1.0, R))
    if joint_velocity is not None:
        costs.add("joint_velocity", InputLimits(joint_velocity, lower, upper, barrier))
    return costs
