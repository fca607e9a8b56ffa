"""Everything built from a config, in one place: references, cost terms, OCP, solvers,
controller, plant, monitor and recorder. The layers below never see a config.

A cost term is a class of :mod:`wbmpc.costs` plus one entry of :data:`COST_TERMS` (its key, the
name under which the config weighs it).

The models are built compiled (numba kernels) unless the environment variable ``WBMPC_COMPILED``
is ``0``, which selects the reference numpy / pinocchio implementation (:func:`use_compiled`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..control.mpc import ModelPredictiveController
from ..control.ocp import HardBounds, OptimalControlProblem
from ..costs import (BaseCollision, CostSum, EndEffectorTracking, EnvironmentCollision, InputCost,
                     InputLimits, InputRegularization, JointPositionLimits, RelaxedBarrier,
                     SelfCollision, StateCost)
from ..errors import ConfigError, RobotModelError, WbmpcError
from ..model.kinematic_model import KinematicModel
from ..model.lie import heading_rotation
from ..model.robot import Robot, load_robot
from ..model.distance_field import DistanceField, load_point_cloud
from ..model.scene import Obstacle, Scene, SceneDistances, convex_decomposition
from ..model.self_distances import SelfDistances
from ..sim import (PLANT_NAMES, KinematicPlant, MotionLog, Plant, Recorder, TrialMonitor,
                   period_us)
from ..sim.estimator import PROFILES, StateEstimator
from ..solvers import QPSettings, SolverSettings, make_solver
from ..tasks.path_file import read_poses
from ..tasks.reference import (CircleSegment, GoalSegment, LineSegment, Segment, SplineSegment,
                               Trajectory, WaypointSegment)
from .config import ExperimentConfig, TrajectoryConfig

__all__ = ["use_compiled", "reference_parts", "input_limits", "build_robot", "build_reference",
           "build_motion_log", "CostContext", "COST_TERMS", "build_costs", "build_ocp",
           "solver_settings", "build_controller", "build_plant", "build_monitor", "build_recorder"]


def build_robot(config: ExperimentConfig) -> Robot:
    """The config's robot, tracking with its ``end_effector_frame`` and starting from its
    ``initial_arm_configuration`` where they are set."""
    return load_robot(config.robot, end_effector_frame=config.end_effector_frame,
                      initial_arm_configuration=config.initial_arm_configuration)


#: Parts built on the reference path whatever ``WBMPC_COMPILED`` says (:func:`reference_parts`).
_REFERENCE_PARTS: set[str] = set()


def use_compiled(part: str | None = None) -> bool:
    """Whether models are built with the compiled kernels (``WBMPC_COMPILED`` is not ``0``);
    with ``part``, whether that part is, which :func:`reference_parts` can switch off
    (``"ocp_evaluation"``: the OCP's cost and linearisation,
    :attr:`OptimalControlProblem.reference_evaluation`)."""
    if part is not None and part in _REFERENCE_PARTS:
        return False
    return os.environ.get("WBMPC_COMPILED", "1").strip() != "0"


@contextmanager
def reference_parts(*parts: str) -> Iterator[None]:
    """Build ``parts`` (see :func:`use_compiled`) on the reference path inside the block. The
    warm-up's helper process uses it to compile everything but the linearisation, which the
    main process compiles meanwhile."""
    unknown = set(parts) - {"ocp_evaluation"}
    if unknown:
        raise ValueError(f"unknown parts {sorted(unknown)}; valid: ['ocp_evaluation']")
    before = set(_REFERENCE_PARTS)
    _REFERENCE_PARTS.update(parts)
    try:
        yield
    finally:
        _REFERENCE_PARTS.clear()
        _REFERENCE_PARTS.update(before)


def build_reference(traj: TrajectoryConfig, robot: Robot, q0: np.ndarray) -> Trajectory:
    """The end-effector reference of one trajectory for a robot starting at q0.

    Approach (minimum jerk, ``approach_time``) from the initial end-effector pose to the start
    of the path, hold ``settle_time``, the recorded path, hold ``tail_time``. A goal is its own
    approach: the reference jumps (or ramps) to it at t = 0 and holds it for ``time_limit``,
    then ``tail_time``.
    """
    ee0 = robot.end_effector_placement(q0)
    p0, R0 = ee0.translation.copy(), ee0.rotation.copy()
    if traj.frame == "relative":
        H = heading_rotation(q0)
        to_world = lambda v: p0 + H @ np.asarray(v, float)  # noqa: E731
        axis = lambda v: H @ np.asarray(v, float)  # noqa: E731
    else:
        to_world = lambda v: np.asarray(v, float)  # noqa: E731
        axis = lambda v: np.asarray(v, float)  # noqa: E731

    def orientation(quaternion) -> np.ndarray:
        """World rotation of an (x, y, z, w) quaternion of the config (None: the initial one);
        relative trajectories apply it on top of the initial end-effector orientation."""
        if quaternion is None:
            return R0
        qv = np.asarray(quaternion, float)
        norm = np.linalg.norm(qv)
        if not norm > 0:
            raise ConfigError(f"trajectory {traj.name!r}: a quaternion is zero")
        qv = qv / norm
        R = pin.Quaternion(qv[3], qv[0], qv[1], qv[2]).toRotationMatrix()
        return R0 @ R if traj.frame == "relative" else R

    def interpolated(times, positions, rotations, label) -> Segment:
        quats = np.array([pin.Quaternion(R).coeffs() for R in rotations])
        kind = SplineSegment if traj.interpolation == "smooth" else WaypointSegment
        return kind(times, positions, quats, recorded=True, label=label)

    segments: list[Segment] = []
    main: Segment
    if traj.goal is not None:
        g = traj.goal
        main = GoalSegment(p0, R0, to_world(g.position), orientation(g.quaternion),
                           duration=g.time_limit, transition=g.transition, ramp_time=g.ramp_time,
                           turn_axis=g.turn_axis, recorded=True, label="goal")
        segments.append(main)
    else:
        if traj.line is not None:
            main = LineSegment(to_world(traj.line.start), to_world(traj.line.end), R0,
                               speed=traj.line.speed, ramp_time=traj.line.ramp_time,
                               recorded=True, label="line", run_up=traj.line.run_up)
        elif traj.circle is not None:
            c = traj.circle
            main = CircleSegment(to_world(c.center), c.radius, axis(c.axis_1), axis(c.axis_2), R0,
                                 speed=c.speed, ramp_time=c.ramp_time, turns=c.turns,
                                 recorded=True, label="circle")
        elif traj.path is not None:
            data = read_poses(traj.path.file)
            main = interpolated(data.times, [to_world(p) for p in data.positions],
                                [orientation(q) for q in data.quaternions], "path")
        else:
            wps = traj.waypoints
            main = interpolated([w.time for w in wps], [to_world(w.position) for w in wps],
                                [orientation(w.quaternion) for w in wps], "waypoint path")
        start = main.positions(np.zeros(1))[0]
        start_rotation = main.rotations(np.zeros(1))[0]
        if traj.approach_time > 0:
            if np.allclose(start_rotation, R0, atol=1e-12):
                segments.append(LineSegment(p0, start, R0, profile="min_jerk",
                                            duration=traj.approach_time, label="approach"))
            else:  # the path starts in another orientation: turn while approaching it
                segments.append(GoalSegment(p0, R0, start, start_rotation, traj.approach_time,
                                            transition="ramp", ramp_time=traj.approach_time,
                                            label="approach"))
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


class CostContext(NamedTuple):
    """What a cost term is built from: the config, the robot, the reference, the barrier, the
    scene (empty without ``environment``)."""

    config: ExperimentConfig
    robot: Robot
    reference: Trajectory
    barrier: RelaxedBarrier
    scene: Scene = Scene()


def _end_effector(c: CostContext) -> StateCost:
    return EndEffectorTracking(c.config.weights.end_effector, c.reference)


def _joint_position(c: CostContext) -> StateCost | None:
    if c.config.limits.joint_position != "soft":
        return None  # a hard limit: a QP inequality (see build_ocp)
    return JointPositionLimits(c.config.weights.joint_position, c.robot.arm_q_lower,
                               c.robot.arm_q_upper, c.barrier, margin=c.config.barrier.joint_margin)


def _base_collision(c: CostContext) -> StateCost:
    spec, settings = c.robot.spec.base, c.config.base_collision
    barrier = c.barrier if settings.delta is None else RelaxedBarrier(settings.delta)
    return BaseCollision(c.config.weights.base_collision, spec.footprint, settings.reach or spec.reach,
                         barrier, margin=settings.margin, sigma=settings.sigma)


def _input(c: CostContext) -> InputCost:
    return InputRegularization(1.0, input_weights(c.config, c.robot))


def input_limits(config: ExperimentConfig, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` input limits ``[v, omega, qdot_arm]`` [m/s, rad/s, rad/s]: the
    robot's, with the config's ``limits.base_linear_velocity`` / ``base_angular_velocity`` /
    ``arm_joint_velocity`` in their place where given (symmetric)."""
    upper = np.array(robot.input_upper, dtype=float)
    lower = np.array(robot.input_lower, dtype=float)
    limits = config.limits
    for index, value in ((slice(0, 1), limits.base_linear_velocity),
                         (slice(1, 2), limits.base_angular_velocity),
                         (slice(2, None), limits.arm_joint_velocity)):
        if value is not None:
            upper[index], lower[index] = value, -value
    return lower, upper


def _joint_velocity(c: CostContext) -> InputCost | None:
    if c.config.limits.input != "soft":
        return None
    lower, upper = input_limits(c.config, c.robot)
    return InputLimits(c.config.weights.joint_velocity, lower, upper, c.barrier)


def _environment_collision(c: CostContext) -> StateCost | None:
    env = c.config.environment
    if env is None or not env.cost or not c.scene:
        return None
    distances = SceneDistances(c.robot, c.scene, compiled=use_compiled())
    return EnvironmentCollision(env.weight, distances, RelaxedBarrier(env.delta),
                                margin=env.margin, activation=env.activation)


def _self_collision(c: CostContext) -> StateCost | None:
    settings = c.config.self_collision
    if settings is None:
        return None
    distances = SelfDistances(c.robot, compiled=use_compiled(), min_variation=settings.margin)
    return SelfCollision(settings.weight, distances,
                         RelaxedBarrier(settings.delta), margin=settings.margin,
                         activation=settings.activation)


#: The paper's cost terms (eq. 4) by the ``weights:`` key that scales them, in evaluation order,
#: then the obstacle term (``environment:``) and the self-collision term (``self_collision:``).
#: A builder returns None when the config enforces that limit as a hard QP constraint instead.
COST_TERMS: dict[str, Callable[[CostContext], StateCost | InputCost | None]] = {
    "end_effector": _end_effector,
    "joint_position": _joint_position,
    "base_collision": _base_collision,
    "input": _input,
    "joint_velocity": _joint_velocity,
    "environment_collision": _environment_collision,
    "self_collision": _self_collision,
}


def build_costs(config: ExperimentConfig, robot: Robot, reference: Trajectory,
                scene: Scene = Scene()) -> CostSum:
    """The named, weighted cost terms of ``config`` (:data:`COST_TERMS`)."""
    context = CostContext(config, robot, reference, RelaxedBarrier(config.barrier.delta), scene)
    costs = CostSum()
    for name, build in COST_TERMS.items():
        term = build(context)
        if term is not None:
            costs.add(name, term)
    return costs


def _hard_bounds(config: ExperimentConfig, robot: Robot) -> HardBounds:
    bounds = {}
    if config.limits.joint_position == "hard":
        margin = config.barrier.joint_margin
        bounds.update(joint_lower=np.asarray(robot.arm_q_lower) + margin,
                      joint_upper=np.asarray(robot.arm_q_upper) - margin)
    if config.limits.input == "hard":
        lower, upper = input_limits(config, robot)
        bounds.update(input_lower=lower, input_upper=upper)
    return HardBounds(**bounds)


def input_weights(config: ExperimentConfig, robot: Robot) -> np.ndarray:
    """The diagonal of R (``weights.input``; ones when not given), one per input of the robot.

    Raises:
        ConfigError: ``weights.input`` has the wrong number of values for the robot.
    """
    given = config.weights.input
    if given is None:
        return np.ones(robot.nu)
    if len(given) != robot.nu:
        raise ConfigError([("weights.input", f"needs {robot.nu} values for robot "
                                              f"{robot.spec.name!r}, got {len(given)}")])
    return np.asarray(given, dtype=float)


def build_ocp(config: ExperimentConfig, robot: Robot, reference: Trajectory,
              scene: Scene = Scene()) -> OptimalControlProblem:
    """The paper's OCP (eq. 3-4) with the config's weights, limits and horizon."""
    mpc = config.mpc
    input_weights(config, robot)
    return OptimalControlProblem(KinematicModel(robot, mpc.twist_frame, compiled=use_compiled()),
                                 build_costs(config, robot, reference, scene), mpc.steps,
                                 mpc.horizon / mpc.steps, terminal_weight=mpc.terminal_weight,
                                 hard_bounds=_hard_bounds(config, robot),
                                 reference_evaluation=not use_compiled("ocp_evaluation"))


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
                     solver_name: str, scene: Scene = Scene()) -> ModelPredictiveController:
    """MPC with the named solver; the first plan is solved to convergence."""
    ocp = build_ocp(config, robot, reference, scene)
    solver = make_solver(solver_name, ocp, solver_settings(config))
    initial = make_solver(solver_name, ocp, solver_settings(
        config, max_iterations=50, tolerance=1e-8, line_search=True))
    return ModelPredictiveController(ocp, solver, initial)


# ----------------------------------------------------------------------------- plants
def _kinematic_plant(config: ExperimentConfig, robot: Robot, seed: int, gui: bool) -> Plant:
    # the loop's tick: the gcd of the MPC and policy periods (2 ms for 100 Hz / 250 Hz)
    step = math.gcd(period_us(config.mpc.rate_hz, "mpc.rate_hz"),
                    period_us(config.mpc.policy_rate_hz, "mpc.policy_rate_hz"))
    return KinematicPlant(KinematicModel(robot, config.mpc.twist_frame, compiled=use_compiled()), step)


def _estimator(config: ExperimentConfig, robot: Robot, seed: int) -> StateEstimator:
    from dataclasses import replace

    sim = config.simulation
    profile = PROFILES[sim.noise]
    if sim.latency_s is not None:
        profile = replace(profile, latency_s=sim.latency_s)
    return StateEstimator(profile, seed, 1.0 / sim.physics_hz, robot.n_arm)


def _mujoco_plant(config: ExperimentConfig, robot: Robot, seed: int, gui: bool) -> Plant:
    from ..sim.mujoco_plant import MuJoCoPlant

    if gui:
        raise WbmpcError("--gui is PyBullet's window; the MuJoCo plant runs without one "
                         "(wbmpc replay shows any run in a browser)")
    sim = config.simulation
    return MuJoCoPlant(robot, physics_hz=sim.physics_hz,
                       suspension_stiffness=sim.suspension_stiffness,
                       suspension_damping=sim.suspension_damping,
                       arm_effort_scale=sim.arm_effort_scale,
                       estimator=_estimator(config, robot, seed), settle_time=sim.settle_time)


def _pybullet_plant(config: ExperimentConfig, robot: Robot, seed: int, gui: bool) -> Plant:
    from ..sim.pybullet_plant import PyBulletPlant

    sim = config.simulation
    estimator = _estimator(config, robot, seed)
    return PyBulletPlant(robot, physics_hz=sim.physics_hz, gui=gui,
                         suspension_stiffness=sim.suspension_stiffness,
                         suspension_damping=sim.suspension_damping,
                         arm_effort_scale=sim.arm_effort_scale, estimator=estimator,
                         settle_time=sim.settle_time)


_PLANTS: dict[str, Callable[[ExperimentConfig, Robot, int, bool], Plant]] = {
    "kinematic": _kinematic_plant,
    "pybullet": _pybullet_plant,
    "mujoco": _mujoco_plant,
}


def check_physics_model(robot: Robot, sim: str) -> None:
    """Load the robot into the physics engine ``sim`` (nothing for ``kinematic``), so that what
    the engine cannot load (a mesh format, a missing effort limit, MuJoCo not installed) is
    found before any trial runs.

    Raises:
        WbmpcError: the engine cannot load the robot (the message says why and what to do).
    """
    if sim == "mujoco":
        from ..sim.mujoco_plant import build_mujoco_model

        build_mujoco_model(robot)
    elif sim == "pybullet":
        from ..sim.pybullet_plant import PyBulletPlant

        PyBulletPlant(robot, settle_time=0.0).close()


def build_plant(config: ExperimentConfig, robot: Robot, sim: str | None = None, seed: int = 0,
                gui: bool = False) -> Plant:
    """The plant ``sim`` (default: ``simulation.engine``) for ``robot``, not yet reset.

    The kinematic plant integrates the MPC's own model exactly and measures exactly; PyBullet and
    MuJoCo are physics with the config's state-estimation profile, seeded by ``seed``.
    """
    name = sim or config.simulation.engine
    try:
        build = _PLANTS[name]
    except KeyError:
        raise ValueError(f"unknown plant {name!r}; valid plants: {', '.join(PLANT_NAMES)}") from None
    return build(config, robot, seed, gui)


def build_scene(config: ExperimentConfig, robot: Robot, x0: np.ndarray) -> Scene:
    """The obstacles of ``environment:`` placed for a robot that starts at x0 (the plant's true
    initial state): ``relative`` poses from the initial end-effector position along the base
    heading, ``world`` poses with z above the floor the wheels stand on. A mesh with
    ``convex: decomposition`` becomes one ``convex`` obstacle per part, ``NAME[i]``.

    Raises:
        ImportError: CoACD is missing for a decomposition
            (:data:`~wbmpc.model.scene.MISSING_DECOMPOSITION`)."""
    env = config.environment
    if env is None:
        return Scene()
    origin = robot.end_effector_placement(x0).translation
    heading = heading_rotation(x0)
    floor = _floor_height(robot, x0)
    obstacles = []
    for o in env.obstacles:
        R = pin.rpy.rpyToMatrix(*o.rpy)
        if o.frame == "relative":
            placement = pin.SE3(heading @ R, origin + heading @ np.asarray(o.position, float))
        else:
            placement = pin.SE3(R, np.asarray(o.position, float) + [0.0, 0.0, floor])
        if o.shape == "points":
            cloud = load_point_cloud(o.file, o.scale)
            field = DistanceField(cloud, o.voxel, padding=max(0.5, env.activation + 0.25))
            obstacles.append(Obstacle(o.name, "field", (), placement, o.file, tuple(o.scale),
                                      field=field))
            continue
        if o.shape == "mesh" and o.convex == "decomposition":
            for i, points in enumerate(convex_decomposition(o.file, o.scale, o.decomposition_threshold)):
                obstacles.append(Obstacle(f"{o.name}[{i}]", "convex", (), placement,
                                          points=tuple(map(tuple, points))))
            continue
        obstacles.append(Obstacle(o.name, o.shape, tuple(o.size), placement, o.file, tuple(o.scale)))
    return Scene(tuple(obstacles))


def _floor_height(robot: Robot, x0: np.ndarray) -> float:
    """World height [m] of the floor under the robot at x0: the driven wheels' lowest point (a
    robot without wheel joints: its base frame)."""
    if robot.spec.base.wheel_joints is None:
        return float(x0[2])
    from ..sim.physical_robot import wheel_ground_height

    return wheel_ground_height(robot, x0)


def build_monitor(config: ExperimentConfig, robot: Robot, scene: Scene = Scene()) -> TrialMonitor:
    """Joint-limit and pitch checks, coal collision checks if ``validation.collision``, and
    the robot's clearance to the scene's obstacles."""
    checker = None
    if config.validation.collision:
        from ..sim.collision_checker import CollisionChecker
        try:
            checker = CollisionChecker(robot, compiled=use_compiled())
        except RobotModelError:
            checker = None  # a collision model coal cannot load: not checked
    return TrialMonitor(robot, checker, SceneDistances(robot, scene) if scene else None)


def build_recorder(config: ExperimentConfig, reference: Trajectory, robot: Robot) -> Recorder:
    """``recording.poses`` poses uniform in time over the scored window
    (``recording.window``), and one more at the end of the trajectory when it ends later (the
    final pose, after the tail)."""
    t_a, t_b, _ = reference.window(config.recording.window)
    targets = np.linspace(t_a, t_b, config.recording.poses)
    if reference.t_end > t_b + 1e-9:
        targets = np.append(targets, reference.t_end)
    return Recorder(targets, robot.nq)


def build_motion_log(config: ExperimentConfig, reference: Trajectory, robot: Robot) -> MotionLog | None:
    """The true configuration at ``recording.motion_hz`` from t = 0 to the end (None at 0 Hz)."""
    if config.recording.motion_hz <= 0:
        return None
    return MotionLog(config.recording.motion_hz, reference.t_end, robot.nq)
