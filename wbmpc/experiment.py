"""Build the controller of a config: references, cost terms, OCP, solvers."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .config import ExperimentConfig, TrajectoryConfig
from .costs import (BaseCollision, EndEffectorTracking, InputLimits, InputRegularization,
                    JointPositionLimits, RelaxedBarrier)
from .dynamics import KinematicModel
from .errors import ConfigError
from .mpc import ModelPredictiveController
from .ocp import HardBounds, OptimalControlProblem
from .reference import CircleSegment, LineSegment, Segment, Trajectory, WaypointSegment
from .robot import Robot
from .solvers import QPSettings, SolverSettings, make_solver

__all__ = ["build_reference", "build_ocp", "build_controller", "solver_settings"]


def _heading_frame(q0: np.ndarray) -> np.ndarray:
    """Rotation of the initial base heading: yaw only (x forward, y left, z up)."""
    R = pin.Quaternion(q0[6], q0[3], q0[4], q0[5]).toRotationMatrix()
    yaw = np.arctan2(R[1, 0], R[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def build_reference(traj: TrajectoryConfig, robot: Robot, q0: np.ndarray) -> Trajectory:
    """The end-effector reference of one trajectory for a robot starting at q0.

    Approach (minimum jerk, ``approach_time``) from the initial end-effector pose to the start
    of the path, hold ``settle_time``, the recorded path, hold ``tail_time``.
    """
    ee0 = robot.end_effector_placement(q0)
    p0, R0 = ee0.translation.copy(), ee0.rotation.copy()
    if traj.frame == "relative":
        H = _heading_frame(q0)
        to_world = lambda v: p0 + H @ np.asarray(v, float)  # noqa: E731
        axis = lambda v: H @ np.asarray(v, float)  # noqa: E731
    else:
        to_world = lambda v: np.asarray(v, float)  # noqa: E731
        axis = lambda v: np.asarray(v, float)  # noqa: E731

    main: Segment
    if traj.line is not None:
        start, end = to_world(traj.line.start), to_world(traj.line.end)
        main = LineSegment(start, end, R0, speed=traj.line.speed, ramp_time=traj.line.ramp_time,
                           recorded=True, label="line", run_up=traj.line.run_up)
        start = main.start  # where the stroke begins (before the scored part with a run-up)
        start_rotation = R0
    elif traj.circle is not None:
        c = traj.circle
        main = CircleSegment(to_world(c.center), c.radius, axis(c.axis_1), axis(c.axis_2), R0,
                             speed=c.speed, ramp_time=c.ramp_time, turns=c.turns,
                             recorded=True, label="circle")
        start = main.positions(np.zeros(1))[0]
        start_rotation = R0
    else:
        wps = traj.waypoints
        quat0 = pin.Quaternion(R0).coeffs()
        quats = []
        for w in wps:
            if w.quaternion is None:
                quats.append(quat0)
            else:
                qv = np.asarray(w.quaternion, float)
                norm = np.linalg.norm(qv)
                if not norm > 0:
                    raise ConfigError(f"trajectory {traj.name!r}: waypoint quaternion is zero")
                qv = qv / norm
                if traj.frame == "relative":
                    # relative orientation: applied on top of the initial end-effector orientation
                    Rw = R0 @ pin.Quaternion(qv[3], qv[0], qv[1], qv[2]).toRotationMatrix()
                    qv = pin.Quaternion(Rw).coeffs()
                quats.append(qv)
        main = WaypointSegment([w.time for w in wps], [to_world(w.position) for w in wps],
                               np.array(quats), recorded=True, label="waypoints")
        start = main.positions(np.zeros(1))[0]
        start_rotation = main.rotations(np.zeros(1))[0]

    segments: list[Segment] = []
    if traj.approach_time > 0:
        if not np.allclose(start_rotation, R0):
            raise ConfigError(
                f"trajectory {traj.name!r}: the approach keeps the initial orientation; "
                "the first waypoint must have it too")
        segments.append(LineSegment(p0, start, R0, profile="min_jerk",
                                    duration=traj.approach_time, label="approach"))
    if traj.settle_time > 0:
        segments.append(LineSegment(start, start, start_rotation, profile="min_jerk",
                                    duration=traj.settle_time, label="settle"))
    segments.append(main)
    if traj.tail_time > 0:
        end_p = main.positions(np.array([main.duration]))[0]
        end_R = main.rotations(np.array([main.duration]))[0]
        segments.append(LineSegment(end_p, end_p, end_R, profile="min_jerk",
                                    duration=traj.tail_time, label="tail"))
    return Trajectory(segments, name=traj.name)


def build_ocp(config: ExperimentConfig, robot: Robot, reference: Trajectory) -> OptimalControlProblem:
    """The paper's OCP (eq. 3-4) with the config's weights and horizon."""
    w, mpc = config.weights, config.mpc
    if len(w.input) != robot.nu:
        raise ConfigError([("weights.input", f"needs {robot.nu} values for robot "
                                              f"{robot.spec.name!r}, got {len(w.input)}")])
    barrier = RelaxedBarrier(config.barrier.delta)
    model = KinematicModel(robot, mpc.twist_frame)
    spec = robot.spec.base
    limits, margin = config.limits, config.barrier.joint_margin
    state_costs = [
        EndEffectorTracking(w.end_effector, reference),
        BaseCollision(w.base_collision, spec.footprint, config.base_collision.reach or spec.reach,
                      barrier, margin=config.base_collision.margin, sigma=config.base_collision.sigma),
    ]
    input_costs = [InputRegularization(1.0, np.asarray(w.input))]
    bounds = {}
    if limits.joint_position == "soft":
        state_costs.insert(1, JointPositionLimits(w.joint_position, robot.arm_q_lower,
                                                  robot.arm_q_upper, barrier, margin=margin))
    else:
        bounds.update(joint_lower=np.asarray(robot.arm_q_lower) + margin,
                      joint_upper=np.asarray(robot.arm_q_upper) - margin)
    if limits.input == "soft":
        input_costs.append(InputLimits(w.joint_velocity, robot.input_lower, robot.input_upper, barrier))
    else:
        bounds.update(input_lower=np.asarray(robot.input_lower, float),
                      input_upper=np.asarray(robot.input_upper, float))
    return OptimalControlProblem(model, state_costs, input_costs, mpc.steps,
                                 mpc.horizon / mpc.steps, terminal_weight=mpc.terminal_weight,
                                 hard_bounds=HardBounds(**bounds))


def solver_settings(config: ExperimentConfig, **overrides) -> SolverSettings:
    """The config's solver settings (iteration control and QP backend settings)."""
    mpc, qp = config.mpc, config.mpc.qp
    values = dict(max_iterations=mpc.max_iterations, tolerance=mpc.tolerance,
                  line_search=mpc.line_search,
                  qp=QPSettings(form=qp.form, eps_abs=qp.eps_abs, eps_rel=qp.eps_rel,
                                max_iter=qp.max_iter, time_limit_s=qp.time_limit_s,
                                options=dict(qp.options)))
    values.update(overrides)
    return SolverSettings(**values)


def build_controller(config: ExperimentConfig, robot: Robot, reference: Trajectory,
                     solver_name: str) -> ModelPredictiveController:
    """MPC with the named solver; the first plan is solved to convergence."""
    ocp = build_ocp(config, robot, reference)
    solver = make_solver(solver_name, ocp, solver_settings(config))
    initial = make_solver(solver_name, ocp, solver_settings(
        config, max_iterations=50, tolerance=1e-8, line_search=True))
    return ModelPredictiveController(ocp, solver, initial)
