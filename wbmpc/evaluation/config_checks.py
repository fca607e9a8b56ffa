"""Model checks of a schema-valid config: everything that needs the robot or the registry.

:func:`validate_config_file` collects every problem of one file (never stops at the first)
and raises one :class:`~wbmpc.errors.ConfigError` with ``FILE:LINE:COL: dotted.path: message``
lines: an unknown or unusable solver, a robot that does not load (unknown name, missing
file, a frame not in the model, lower > upper limits), weights that do not fit the robot, a
rate without a whole-microsecond period, a trajectory that cannot be built.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError, WbmpcError
from ..model.robot import load_robot
from ..model.scene_distances import SceneDistances
from ..model.obstacles import convex_decomposition
from ..model.self_distances import SelfDistances
from ..sim import period_us
from ..solvers import check_solver
from .builders import build_reference, build_robot, build_scene, check_physics_model
from .yaml_loader import ConfigFile

__all__ = ["validate_config_file"]


def _self_collision_margin_clear_at_the_start(cf: ConfigFile, robot) -> list:
    """An issue when a pair of the self-collision cost starts inside its margin (the barrier
    would push from the first step)."""
    margin = cf.config.self_collision.margin
    distances = SelfDistances(robot, min_variation=margin)
    if not distances.pairs:
        return []
    values = distances.distances(robot.initial_configuration())
    i = int(np.argmin(values))
    if values[i] > margin:
        return []
    a, b = distances.pairs[i]
    return [(cf.location(("self_collision", "margin")),
             f"{margin} m exceeds the distance of {a} / {b} at the initial configuration "
             f"({values[i]:.4f} m): the barrier would act from the start; use a margin below "
             f"{values[i]:.4f} m")]


def _obstacles_clear_of_the_robot(cf: ConfigFile, robot) -> list:
    """An issue for every obstacle that touches or overlaps the robot at its initial
    configuration (the robot could never start)."""
    issues = []
    for b, o in enumerate(cf.config.environment.obstacles):
        if o.shape == "mesh" and o.convex == "decomposition":
            try:
                convex_decomposition(o.file, o.scale, o.decomposition_threshold)
            except (ImportError, RuntimeError, ValueError) as err:
                issues.append((cf.location(("environment", "obstacles", b, "convex")),
                               f"obstacle {o.name!r}: {err}"))
    if issues:
        return issues
    x0 = robot.initial_configuration()
    scene = build_scene(cf.config, robot, x0)
    checks = SceneDistances(robot, scene)
    distances = checks.distances(x0)
    index = {o.name: i for i, o in enumerate(cf.config.environment.obstacles)}
    for b, obstacle in enumerate(scene.obstacles):
        a = int(np.argmin(distances[:, b]))
        if distances[a, b] <= 0.0:
            # a decomposed mesh's part NAME[i]: its mesh
            entry = index.get(obstacle.name, index.get(obstacle.name.rsplit("[", 1)[0], 0))
            issues.append((cf.location(("environment", "obstacles", entry)),
                           f"obstacle {obstacle.name!r} overlaps the robot at its initial "
                           f"configuration (signed distance {distances[a, b]:.3f} m to "
                           f"{checks.robot_objects[a]})"))
    return issues


def _point_clouds_fit(cf: ConfigFile, engine: str) -> list:
    """An issue for a cloud whose distance grid would be too large for its voxel, and, in a
    physics engine, for one with more occupied voxels than the engines take; each names the
    voxel that would fit."""
    from ..model.distance_field import (MAX_GRID_VOXELS, field_padding, finest_voxel,
                                        grid_shape, load_point_cloud, occupied_voxels)
    from ..model.obstacles import MAX_ENGINE_VOXELS

    env, issues = cf.config.environment, []
    padding = field_padding(env.activation)
    for i, o in enumerate(env.obstacles):
        if o.shape != "points":
            continue
        where = cf.location(("environment", "obstacles", i, "voxel"))
        points = load_point_cloud(o.file, o.scale)
        shape = grid_shape(points, o.voxel, padding)
        if math.prod(shape) > MAX_GRID_VOXELS:
            finest = finest_voxel(points, padding,
                                  lambda v: math.prod(grid_shape(points, v, padding)) <= MAX_GRID_VOXELS)
            extent = " x ".join(f"{e:.2f}" for e in np.ptp(points, axis=0) + 2 * padding)
            issues.append((where, f"obstacle {o.name!r}: a {o.voxel} m voxel makes a distance grid of "
                                  f"{' x '.join(map(str, shape))} = {math.prod(shape)} voxels over the "
                                  f"cloud's {extent} m (padded), more than {MAX_GRID_VOXELS}; the finest "
                                  f"voxel that fits is {math.ceil(finest * 1e4) / 1e4:.4f} m"))
            continue
        occupied = occupied_voxels(points, o.voxel)
        if engine != "kinematic" and occupied > MAX_ENGINE_VOXELS:
            coarsest = finest_voxel(points, padding,
                                    lambda v: occupied_voxels(points, v) <= MAX_ENGINE_VOXELS)
            issues.append((where, f"obstacle {o.name!r}: {occupied} occupied voxels are more than the "
                                  f"{engine} plant takes ({MAX_ENGINE_VOXELS}); a voxel of "
                                  f"{math.ceil(coarsest * 1e4) / 1e4:.4f} m or more fits (or run the "
                                  "kinematic plant)"))
    return issues


def validate_config_file(cf: ConfigFile, solvers: list[str] | None = None,
                         sim: str | None = None) -> None:
    """Check ``cf`` against the robot model and the solver registry (all problems at once).

    Every geometry the trials will load is loaded here: the robot's meshes (load_robot), the
    collision model of the validation (convex hulls of its meshes) and the physics engine's model
    of the robot for ``sim`` (default: ``simulation.engine``).
    """
    config, issues = cf.config, []
    hard = config.needs_inequalities
    constrained = bool(config.hard_constraints)
    if solvers is None:
        for i, name in enumerate(config.solvers):
            try:
                check_solver(name, needs_inequalities=hard, needs_constraints=constrained)
            except WbmpcError as err:
                issues.append((cf.location(("solvers", i)), str(err)))
    else:
        for name in solvers:
            try:
                check_solver(name, needs_inequalities=hard, needs_constraints=constrained)
            except WbmpcError as err:
                issues.append((cf.location(("solvers",)), f"--solver {name}: {err}"))
    for key in ("rate_hz", "policy_rate_hz"):
        try:
            period_us(getattr(config.mpc, key), f"mpc.{key}")
        except ValueError as err:
            issues.append((cf.location(("mpc", key)), str(err)))
    try:
        robot = load_robot(config.robot)
    except WbmpcError as err:
        issues.append((cf.location(("robot",)), str(err)))
        raise ConfigError(issues) from None
    except OSError as err:
        issues.append((cf.location(("robot",)), f"cannot read the robot description: {err}"))
        raise ConfigError(issues) from None
    if config.hardware is not None:
        from .builders import resolve_hardware
        try:
            resolve_hardware(config, robot)
        except ConfigError as err:
            for loc, msg in err.issues:
                issues.append((cf.location(tuple(loc.split("."))), msg))
    if config.end_effector_frame is not None:
        try:
            robot = load_robot(config.robot, end_effector_frame=config.end_effector_frame)
        except WbmpcError as err:
            issues.append((cf.location(("end_effector_frame",)), str(err)))
            raise ConfigError(issues) from None
    if config.initial_arm_configuration is not None:
        try:
            robot = build_robot(config)
        except WbmpcError as err:
            message = str(err).removeprefix("initial_arm_configuration: ")
            issues.append((cf.location(("initial_arm_configuration",)), message))
            raise ConfigError(issues) from None
    if config.weights.input is not None and len(config.weights.input) != robot.nu:
        issues.append((cf.location(("weights", "input")),
                       f"needs {robot.nu} values for robot {robot.spec.name!r}, got "
                       f"{len(config.weights.input)}"))
    if config.validation.collision:
        try:
            SelfDistances(robot)
        except WbmpcError as err:
            issues.append((cf.location(("validation", "collision")), str(err)))
    engine = sim or config.simulation.engine
    try:
        check_physics_model(robot, engine)
    except WbmpcError as err:
        where = cf.location(("simulation", "engine")) if sim is None else cf.location(())
        issues.append((where, f"--sim {engine}: {err}" if sim else str(err)))
    if config.environment is not None:
        cloud_issues = _point_clouds_fit(cf, engine)
        issues += cloud_issues
        if not cloud_issues:
            issues += _obstacles_clear_of_the_robot(cf, robot)
    if config.self_collision is not None and "self_collision" in config.model_fields_set:
        issues += _self_collision_margin_clear_at_the_start(cf, robot)
    span = min(u - lo for lo, u in zip(robot.arm_q_lower, robot.arm_q_upper))
    if 2 * config.barrier.joint_margin >= span:
        issues.append((cf.location(("barrier", "joint_margin")),
                       f"a margin of {config.barrier.joint_margin} rad leaves an empty joint range"))
    x0 = robot.initial_configuration()
    for i, trajectory in enumerate(config.trajectories):
        try:
            build_reference(trajectory, robot, x0)
        except (WbmpcError, ValueError) as err:
            message = "; ".join(m for _, m in err.issues) if isinstance(err, ConfigError) else str(err)
            issues.append((cf.location(("trajectories", i)), message))
    if issues:
        raise ConfigError(issues)
