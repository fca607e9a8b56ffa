"""Everything built from a config, in one place: the config's keys mapped onto the library's
public constructors (the same a script calls), so the layers below never see a config.

- references: :mod:`wbmpc.tasks.trajectories` (``line``, ``circle``, ``waypoints``, ``path``,
  ``goal``);
- cost terms: :func:`~wbmpc.costs.paper_costs` with the config's weights, then the terms of
  :data:`CONFIG_TERMS` (obstacles, self-collision) where the config asks for them;
- the controller: :func:`~wbmpc.solvers.make_ocp` and :func:`~wbmpc.solvers.make_mpc`;
- plants, monitor, recorder.

Compiled kernels or the reference implementation: :mod:`wbmpc.jit` chooses for every object
(``WBMPC_COMPILED=0`` selects the reference).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..control.mpc import ModelPredictiveController
from ..control.constraints import BaseCollisionConstraint, CollisionConstraint, ConstraintSet
from ..control.ocp import HardBounds, OptimalControlProblem
from ..costs import (BaseCollision, CostSum, EnvironmentCollision, InputCost, RelaxedBarrier,
                     SelfCollision, StateCost, paper_costs)
from ..errors import ConfigError, RobotModelError, WbmpcError
from ..model.lie import heading_rotation
from ..model.robot import Robot, load_robot
from ..model.distance_field import DistanceField, field_padding, load_point_cloud
from ..model.scene_distances import SceneDistances
from ..model.self_distances import SelfDistances
from ..model.obstacles import Obstacle, Scene, convex_decomposition
from ..sim import (PLANT_NAMES, KinematicPlant, MotionLog, Plant, Recorder, TrialMonitor,
                   period_us)
from ..sim.estimator import PROFILES, StateEstimator
from ..sim.hardware import SOURCES, HardwarePlant, HardwareProfile, load_hardware_profile
from ..solvers import QPSettings, SolverSettings, make_mpc, make_ocp
from ..tasks import trajectories
from ..tasks.reference import Trajectory
from .config import ExperimentConfig, TrajectoryConfig

__all__ = ["input_limits", "build_robot", "build_reference", "build_motion_log",
           "CONFIG_TERMS", "build_costs", "build_constraints", "build_ocp", "solver_settings", "build_controller",
           "build_plant", "build_monitor", "build_recorder", "build_scene"]


def build_robot(config: ExperimentConfig) -> Robot:
    """The config's robot, tracking with its ``end_effector_frame`` and starting from its
    ``initial_arm_configuration`` where they are set."""
    return load_robot(config.robot, end_effector_frame=config.end_effector_frame,
                      initial_arm_configuration=config.initial_arm_configuration)


def build_reference(traj: TrajectoryConfig, robot: Robot, q0: np.ndarray) -> Trajectory:
    """The end-effector reference of one trajectory for a robot starting at q0
    (:mod:`wbmpc.tasks.trajectories`: approach, settle, the recorded path, tail; a goal is its
    own approach)."""
    holds = dict(q0=q0, frame=traj.frame, approach_time=traj.approach_time,
                 settle_time=traj.settle_time, tail_time=traj.tail_time, name=traj.name)
    try:
        if traj.goal is not None:
            g = traj.goal
            return trajectories.goal(robot, g.position, g.quaternion, time_limit=g.time_limit,
                                     transition=g.transition, ramp_time=g.ramp_time,
                                     turn_axis=g.turn_axis, q0=q0, frame=traj.frame,
                                     tail_time=traj.tail_time, name=traj.name)
        if traj.line is not None:
            line = traj.line
            return trajectories.line(robot, line.end, line.start, speed=line.speed,
                                     ramp_time=line.ramp_time, run_up=line.run_up, **holds)
        if traj.circle is not None:
            c = traj.circle
            return trajectories.circle(robot, c.center, c.radius, axis_1=c.axis_1, axis_2=c.axis_2,
                                       speed=c.speed, ramp_time=c.ramp_time, turns=c.turns, **holds)
        if traj.path is not None:
            return trajectories.path(robot, traj.path.file, interpolation=traj.interpolation, **holds)
        wps = traj.waypoints
        return trajectories.waypoints(robot, [w.time for w in wps], [w.position for w in wps],
                                      [w.quaternion for w in wps],
                                      interpolation=traj.interpolation, **holds)
    except ValueError as err:
        raise ConfigError([(f"trajectories[{traj.name}]", str(err))]) from err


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


def _environment_collision(config: ExperimentConfig, robot: Robot, scene: Scene) -> StateCost | None:
    env = config.environment
    if env is None or not env.cost or not scene or env.constraint == "hard":
        return None
    return EnvironmentCollision.for_scene(robot, scene, env.weight, margin=env.margin,
                                          activation=env.activation, delta=env.delta)


def _self_collision(config: ExperimentConfig, robot: Robot, scene: Scene) -> StateCost | None:
    s = config.self_collision
    if s is None or s.constraint == "hard":
        return None
    return SelfCollision.for_robot(robot, s.weight, margin=s.margin, activation=s.activation,
                                   delta=s.delta, clear_at_start=_default_self_collision(config))


def _default_self_collision(config: ExperimentConfig) -> bool:
    """Whether the self-collision section is the default one (not in the config file): its
    pairs that start inside the margin are left out rather than an error."""
    return "self_collision" not in config.model_fields_set


#: The terms a config adds to the paper's (:func:`~wbmpc.costs.paper_costs`), by the config
#: section that turns them on: the obstacle term (``environment:``) and the self-collision term
#: (``self_collision:``). A new config-driven term is a class in :mod:`wbmpc.costs` plus an entry.
CONFIG_TERMS: dict[str, Callable[[ExperimentConfig, Robot, Scene], StateCost | InputCost | None]] = {
    "environment_collision": _environment_collision,
    "self_collision": _self_collision,
}


def build_costs(config: ExperimentConfig, robot: Robot, reference: Trajectory,
                scene: Scene = Scene()) -> CostSum:
    """The named, weighted cost terms of ``config``: the paper's (``weights:``, ``barrier:``,
    ``base_collision:``; a limit that ``limits:`` makes hard is a QP constraint instead of a
    term), then those of :data:`CONFIG_TERMS`."""
    w, limits, base = config.weights, config.limits, config.base_collision
    lower, upper = input_limits(config, robot)
    costs = paper_costs(
        robot, reference, end_effector=w.end_effector,
        joint_position=w.joint_position if limits.joint_position == "soft" else None,
        joint_velocity=w.joint_velocity if limits.input == "soft" else None,
        base_collision=w.base_collision if base.constraint == "soft" else None,
        input_weights=input_weights(config, robot),
        delta=config.barrier.delta, joint_margin=config.barrier.joint_margin, input_lower=lower,
        input_upper=upper, base_collision_delta=base.delta, base_collision_margin=base.margin,
        base_collision_sigma=base.sigma, base_collision_reach=base.reach)
    for name, build in CONFIG_TERMS.items():
        term = build(config, robot, scene)
        if term is not None:
            costs.add(name, term)
    return costs


def _hard_bounds(config: ExperimentConfig, robot: Robot) -> HardBounds:
    lower, upper = input_limits(config, robot)
    return HardBounds.of_robot(robot, joint_positions=config.limits.joint_position == "hard",
                               inputs=config.limits.input == "hard",
                               joint_margin=config.barrier.joint_margin, input_lower=lower,
                               input_upper=upper)


def build_constraints(config: ExperimentConfig, robot: Robot,
                      scene: Scene = Scene()) -> ConstraintSet | None:
    """The hard collision constraints of the sections with ``constraint: hard``
    (:mod:`wbmpc.control.constraints`), or None."""
    items = []
    env, own, base = config.environment, config.self_collision, config.base_collision
    if env is not None and env.cost and env.constraint == "hard" and scene:
        items.append(CollisionConstraint.for_scene(robot, scene, margin=env.margin,
                                                   activation=env.activation, rows=env.rows,
                                                   penalty=env.penalty))
    if own is not None and own.constraint == "hard":
        items.append(CollisionConstraint.for_robot(robot, margin=own.margin,
                                                   activation=own.activation, rows=own.rows,
                                                   penalty=own.penalty,
                                                   clear_at_start=_default_self_collision(config)))
    if base.constraint == "hard":
        spec = robot.spec.base
        geometry = BaseCollision(0.0, spec.footprint, base.reach or spec.reach,
                                 RelaxedBarrier(base.delta), margin=base.margin, sigma=base.sigma)
        items.append(BaseCollisionConstraint(geometry, penalty=base.penalty))
    return ConstraintSet(items) if items else None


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
    return make_ocp(robot, build_costs(config, robot, reference, scene), horizon=mpc.horizon,
                    steps=mpc.steps, twist_frame=mpc.twist_frame,
                    terminal_weight=mpc.terminal_weight, hard_bounds=_hard_bounds(config, robot),
                    constraints=build_constraints(config, robot, scene))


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
    """MPC with the named solver at the config's rates; the first plan is solved to
    convergence (:func:`~wbmpc.solvers.make_mpc`)."""
    return make_mpc(build_ocp(config, robot, reference, scene), solver_name,
                    solver_settings(config), rate_hz=config.mpc.rate_hz,
                    policy_rate_hz=config.mpc.policy_rate_hz)


# ----------------------------------------------------------------------------- plants
def resolve_hardware(config: ExperimentConfig, robot: Robot) -> HardwareProfile | None:
    """The error sources of the config's ``hardware:`` section: its profile (the robot's
    ``hardware.yaml``, a file, or none) with the section's fields in place of the profile's,
    reduced to ``sources`` (None without a section).

    Raises:
        ConfigError: the profile is missing or invalid, or ``sources`` names a source neither
            the profile nor the section gives.
    """
    hw = config.hardware
    if hw is None:
        return None
    if hw.profile is None:
        profile = HardwareProfile(name="config")
    else:
        path = robot.spec_path.parent / "hardware.yaml" if hw.profile == "robot" else Path(hw.profile)
        if hw.profile == "robot" and not path.is_file():
            raise ConfigError([("hardware.profile", f"robot {robot.spec.name!r} has no hardware "
                                f"profile ({path} does not exist): give a profile file, or null "
                                "and the sources' sections")])
        try:
            profile = load_hardware_profile(path)
        except WbmpcError as err:
            raise ConfigError([("hardware.profile", str(err))]) from err
    update = {}
    for source in SOURCES:
        section = getattr(hw, source)
        if section is None:
            continue
        given = getattr(profile, source)
        update[source] = section if given is None else given.model_copy(
            update={k: getattr(section, k) for k in section.model_fields_set})
    profile = profile.model_copy(update=update)
    if hw.sources is not None:
        missing = [s for s in hw.sources if s not in profile.sources]
        if missing:
            raise ConfigError([("hardware.sources", f"{', '.join(missing)}: not in the profile "
                                f"{profile.name!r} (it gives: {', '.join(profile.sources) or 'none'})")])
        profile = profile.only(hw.sources)
    if profile.compliance is not None:
        try:
            profile.compliance.per_joint(robot.n_arm)
        except WbmpcError as err:
            raise ConfigError([("hardware.compliance.stiffness_nm_per_rad", str(err))]) from err
    return profile


def _kinematic_plant(config: ExperimentConfig, robot: Robot, seed: int, gui: bool) -> Plant:
    # the loop's tick: the gcd of the MPC and policy periods (2 ms for 100 Hz / 250 Hz); with
    # hardware sources, also of the physics period (their delays are whole steps of it)
    step = math.gcd(period_us(config.mpc.rate_hz, "mpc.rate_hz"),
                    period_us(config.mpc.policy_rate_hz, "mpc.policy_rate_hz"))
    estimator = None
    if config.hardware is not None:
        step = math.gcd(step, period_us(config.simulation.physics_hz, "simulation.physics_hz"))
        estimator = _estimator(config, robot, seed, step * 1e-6)
    return KinematicPlant(robot, step, estimator=estimator, twist_frame=config.mpc.twist_frame)


def _estimator(config: ExperimentConfig, robot: Robot, seed: int,
               physics_dt: float | None = None) -> StateEstimator:
    """The state estimator: ``simulation.noise``'s profile, or with a ``hardware:`` section
    its localisation (none: exact)."""
    from dataclasses import replace

    sim = config.simulation
    dt = 1.0 / sim.physics_hz if physics_dt is None else physics_dt
    if config.hardware is not None:
        hardware = resolve_hardware(config, robot)
        camera = hardware.localisation
        profile = camera.noise_profile("localisation") if camera is not None else PROFILES["ideal"]
        return StateEstimator(profile, seed, dt, robot.n_arm)
    profile = PROFILES[sim.noise]
    if sim.latency_s is not None:
        profile = replace(profile, latency_s=sim.latency_s)
    return StateEstimator(profile, seed, dt, robot.n_arm)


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
    plant = build(config, robot, seed, gui)
    hardware = resolve_hardware(config, robot)
    if hardware is None:
        return plant
    return HardwarePlant(plant, robot, hardware, seed)


def build_scene(config: ExperimentConfig, robot: Robot, x0: np.ndarray) -> Scene:
    """The obstacles of ``environment:`` placed for a robot that starts at x0 (the plant's true
    initial state): ``relative`` poses from the initial end-effector position along the base
    heading, ``world`` poses with z above the floor the wheels stand on. A mesh with
    ``convex: decomposition`` becomes one ``convex`` obstacle per part, ``NAME[i]``.

    Raises:
        ImportError: CoACD is missing for a decomposition
            (:data:`~wbmpc.model.obstacles.MISSING_DECOMPOSITION`)."""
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
            field = DistanceField(cloud, o.voxel, padding=field_padding(env.activation))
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
        try:
            checker = SelfDistances(robot)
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
