"""Obstacles: the scene config, signed distances and their gradients, the environment-collision
cost, obstacles as bodies in the physics plants, and the scenario of configs/obstacles.yaml."""

import os
import re
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml

from wbmpc.costs import EnvironmentCollision, RelaxedBarrier
from wbmpc.evaluation import load_config
from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.evaluation.trial import run_trial
from wbmpc.model.robot import load_robot
from wbmpc.model.distance_field import DistanceField
from wbmpc.model.node_kinematics import KinematicChain
from wbmpc.jit import use_implementation
from wbmpc.model.covering import (compiled_chain_placements, covering_spheres, normal_velocity_rows,
                                  reference_chain_placements)
from wbmpc.model.scene_distances import RunningDistance, SceneDistances
from wbmpc.model.obstacles import Obstacle, Scene, convex_decomposition, point_to_shape
from wbmpc.model.scene_kernels import normal_velocity_rows_kernel

from helpers import arch_obj, box_stl

ROOT = Path(__file__).resolve().parents[1]
KINDS = [("box", (0.4, 0.6, 0.2)), ("sphere", (0.3,)), ("cylinder", (0.2, 1.0)),
         ("capsule", (0.15, 0.8)), ("plane", ())]


def _scene(rng, centre, spread=0.4):
    """One obstacle of every kind, at random poses around ``centre``."""
    obstacles = []
    for kind, size in KINDS:
        R = pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3))
        offset = rng.uniform(-spread, spread, 3)
        if kind == "plane":  # a wall 0.4 m beyond the centre, facing it
            R, offset = pin.rpy.rpyToMatrix(0, -np.pi / 2, 0), np.array([0.4, 0, 0])
        obstacles.append(Obstacle(kind, kind, size, pin.SE3(R, centre + offset)))
    return Scene(tuple(obstacles))


@pytest.mark.parametrize("kind, size", KINDS)
def test_the_broad_phase_point_distance_matches_coal(kind, size):
    """The closed-form point-to-shape distance of the broad phase equals coal's distance from a
    point (a 1e-9 m sphere) to the shape, outside the shape."""
    rng = np.random.default_rng(1)
    obstacle = Obstacle("o", kind, size, pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3)),
                                                 rng.uniform(-1, 1, 3)))
    points = rng.uniform(-2, 2, (300, 3))
    closed_form = point_to_shape(obstacle, obstacle.placement.rotation,
                                  obstacle.placement.translation, points)
    request, checked = coal.DistanceRequest(), 0
    for p, d in zip(points, closed_form):
        if d <= 0:
            continue
        exact = coal.distance(coal.Sphere(1e-9), coal.Transform3s(np.eye(3), p), obstacle.shape(),
                              coal.Transform3s(obstacle.placement.rotation, obstacle.placement.translation),
                              request, coal.DistanceResult())
        assert abs(exact - d) < 1e-7
        checked += 1
    assert checked > 50


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "panda_diffdrive"])
def test_signed_distance_gradients_match_finite_differences(robot_name):
    """d(q (+) e dx)/de against grad d . dx for every tangent direction, every pair within
    0.6 m, random configurations, every obstacle kind (the Panda: mesh hulls). Separated pairs
    (GJK) agree to 2e-5 (most to 1e-6; the distance between polytopes is piecewise smooth, and
    closest features switch within some steps); penetrating pairs (coal's EPA, whose depth is
    accurate to its tolerance) to 5e-3."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(2)
    q0 = robot.initial_configuration()
    scene = _scene(rng, robot.end_effector_placement(q0).translation)
    distances = SceneDistances(robot, scene, cutoff=0.6)
    eps, separated, penetrating = 1e-5, [], []
    for _ in range(4):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.2, robot.nv))
        d, g, pairs = distances.distances_and_gradients(q)
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = eps
            plus_d, _, plus_pairs = distances.distances_and_gradients(pin.integrate(robot.model, q, e))
            minus_d, _, minus_pairs = distances.distances_and_gradients(pin.integrate(robot.model, q, -e))
            plus, minus = dict(zip(plus_pairs, plus_d)), dict(zip(minus_pairs, minus_d))
            for row, pair in enumerate(pairs):
                if pair in plus and pair in minus:
                    error = abs((plus[pair] - minus[pair]) / (2 * eps) - g[row, i])
                    (separated if d[row] > 0 else penetrating).append(error)
    separated, penetrating = np.array(separated), np.array(penetrating)
    assert len(separated) > 500 and len(penetrating) > 50
    assert separated.max() < 5e-5 and np.mean(separated < 1e-6) > 0.75
    assert penetrating.max() < 5e-3


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "ur5_diffdrive", "panda_diffdrive"])
def test_the_horizon_pass_equals_the_per_node_reference(robot_name):
    """The vectorised pass over all nodes (batched kinematics, broad phase, point Jacobians
    from the chain) gives the per-node pinocchio reference's distances (1e-9; penetration depths
    from coal's EPA to its tolerance, 1e-6) and gradients:
    1e-9, but where a hull face lies parallel to an obstacle face the witness point is not
    unique and rounding-level differences in the placements pick another one (the UR5's hulls:
    up to 1e-5)."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(4)
    q0 = robot.initial_configuration()
    Q = np.array([pin.integrate(robot.model, q0, rng.normal(0, 0.3, robot.nv)) for _ in range(21)])
    distances = SceneDistances(robot, _scene(rng, robot.end_effector_placement(q0).translation), cutoff=0.3)
    node, d, g = distances.horizon(Q)
    compared, errors = 0, []
    for k, q in enumerate(Q):
        ref_d, ref_g, _ = distances.distances_and_gradients(q)
        mine = np.flatnonzero(node == k)
        assert len(mine) == len(ref_d)
        for value, gradient in zip(ref_d, ref_g):
            match = [i for i in mine if abs(d[i] - value) < 1e-6]  # EPA: 1e-6
            assert match
            errors.append(min(np.abs(g[i] - gradient).max() for i in match))
            compared += 1
    errors = np.array(errors)
    assert compared > 100 and errors.max() < 1e-4 and np.mean(errors < 1e-9) > 0.9
    # a cost evaluation (no gradients, no witness points) finds the same pairs, to the last bit
    node_only, d_only, g_only = distances.horizon(Q, gradients=False)
    np.testing.assert_array_equal(node_only, node)
    np.testing.assert_array_equal(d_only, d)
    assert g_only is None


def _compiled_and_reference(robot, scene, cutoff):
    """The same distance queries compiled (numba kernels) and as the numpy reference."""
    compiled = SceneDistances(robot, scene, cutoff=cutoff)
    with use_implementation("reference"):
        reference = SceneDistances(robot, scene, cutoff=cutoff)
    assert compiled.compiled and not reference.compiled
    return compiled, reference


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "ur5_diffdrive", "panda_diffdrive"])
def test_the_compiled_broad_phase_rows_and_cost_equal_the_numpy_reference(robot_name, tmp_path):
    """The compiled horizon pass (broad-phase kernel with its per-object coarse test, coal
    through one functor per pair, the gradient-row kernel) gives what the numpy reference
    gives: the same pairs and distances, the same gradients (up to the witness-point choice on
    parallel faces), the same closest pair; the row kernel and the compiled pair-cost
    accumulation equal their numpy versions on the same inputs to rounding. Random
    configurations near obstacles of every kind, a mesh hull among them; the broad-phase
    bounds agree below the cutoff and lie above it elsewhere."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(11)
    q0 = robot.initial_configuration()
    scene = _scene(rng, robot.end_effector_placement(q0).translation)
    stl = tmp_path / "block.stl"
    box_stl(stl, half=(150.0, 100.0, 250.0))  # mm
    hull = Obstacle("hull", "mesh", (), pin.SE3(pin.rpy.rpyToMatrix(0.3, 0.0, 0.5),
                                                robot.end_effector_placement(q0).translation + [0.2, 0.3, 0.0]),
                    str(stl), (1e-3,) * 3)
    scene = Scene(scene.obstacles + (hull,))
    cutoff = 0.3
    compiled, reference = _compiled_and_reference(robot, scene, cutoff)
    costs = [EnvironmentCollision(1e-2, compiled, RelaxedBarrier(0.01), margin=0.05, activation=cutoff)]
    pairs = closest = 0
    for _ in range(5):
        Q = np.array([pin.integrate(robot.model, q0, rng.normal(0, 0.3, robot.nv)) for _ in range(21)])
        oR, op = compiled_chain_placements(compiled._chain, Q)
        fast, slow = compiled._horizon_bounds(oR, op), reference._horizon_bounds(oR, op)
        near = slow < cutoff
        np.testing.assert_allclose(fast[near], slow[near], atol=1e-12)
        assert np.all(fast[~near] >= cutoff) and np.all(fast[~near] <= slow[~near] + 1e-12)
        (n1, d1, g1), (n2, d2, g2) = compiled.horizon(Q), reference.horizon(Q)
        np.testing.assert_array_equal(n1, n2)
        separated = d2 > 0  # penetration depths: coal's EPA, to its tolerance
        np.testing.assert_allclose(d1[separated], d2[separated], atol=1e-9)
        np.testing.assert_allclose(d1[~separated], d2[~separated], atol=1e-6)
        # placements differ by rounding, and where faces lie parallel that picks another
        # witness point (see test_the_horizon_pass_equals_the_per_node_reference); EPA's
        # witness points (penetrating pairs) move with its tolerance
        errors = np.abs(g1 - g2).max(axis=1)
        assert errors[separated].max() < 1e-4 and np.mean(errors < 1e-10) > 0.9
        pairs += len(n1)
        # the row kernel on the same inputs as the numpy rows
        points, normals = rng.normal(0, 1, (len(n1), 3)), rng.normal(0, 1, (len(n1), 3))
        joints = compiled._joint[rng.integers(0, len(compiled._joint), len(n1))]
        rows = np.empty((len(n1), robot.nv))
        normal_velocity_rows_kernel(compiled._chain.kind, compiled._chain.subspace,
                                    compiled._chain.v_index, compiled._moved_by, oR, op, n1, joints,
                                    points, normals, rows)
        np.testing.assert_allclose(rows, normal_velocity_rows(compiled._chain, compiled._moved_by, oR,
                                                              op, n1, joints, points, normals),
                                   rtol=1e-13, atol=1e-13)
        # the compiled pair-cost accumulation against pair_cost and np.add.at on the same pairs
        cost = costs[0]
        grad, hess = np.zeros((len(Q), robot.nv)), np.zeros((len(Q), robot.nv, robot.nv))
        values = cost.evaluate(Q, None, np.zeros(len(Q)), grad, hess)
        c, dc, ddc = cost.pair_cost(d1 - cost.margin)
        expected = [np.zeros(len(Q)), np.zeros_like(grad), np.zeros_like(hess)]
        np.add.at(expected[0], n1, cost.weight * c)
        np.add.at(expected[1], n1, (cost.weight * dc)[:, None] * g1)
        np.add.at(expected[2], n1, (cost.weight * ddc)[:, None, None] * g1[:, :, None] * g1[:, None, :])
        for mine, theirs in zip((values, grad, hess), expected):
            np.testing.assert_allclose(mine, theirs, rtol=1e-14, atol=1e-300)
        assert np.array_equal(cost.evaluate(Q, None, np.zeros(len(Q))), values)
        # one configuration (the trial monitor's queries): the same closest pair
        for q in Q[::5]:
            a, b = compiled.closest(q), reference.closest(q)
            assert (a is None) == (b is None)
            if a is None:
                continue
            closest += 1
            assert (a.robot_object, a.obstacle) == (b.robot_object, b.obstacle)
            assert a.distance == pytest.approx(b.distance, abs=1e-10)
    assert pairs > 100 and closest > 5


@pytest.mark.parametrize("shape", [coal.Box(0.8, 0.7, 0.25), coal.Cylinder(0.05, 0.3),
                                   coal.Capsule(0.04, 0.2), coal.Sphere(0.1),
                                   coal.Cylinder(0.15, 0.06)], ids=lambda g: type(g).__name__)
def test_the_covering_spheres_contain_their_shape(shape):
    """Every point of the shape (sampled inside it: coal's signed distance from a 1e-9 m sphere
    is negative) lies in one of its covering spheres: the broad phase's bound is a bound."""

    centres, radii = covering_spheres(shape)
    shape.computeLocalAABB()
    rng = np.random.default_rng(0)
    lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
    request, inside = coal.DistanceRequest(), 0
    request.enable_signed_distance = True
    for p in rng.uniform(lo, hi, (3000, 3)):
        d = coal.distance(coal.Sphere(1e-9), coal.Transform3s(np.eye(3), p), shape, coal.Transform3s(),
                          request, coal.DistanceResult())
        if d < 0:
            inside += 1
            assert (np.linalg.norm(centres - p, axis=1) <= radii + 1e-12).any()
    assert inside > 500


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "ur5_diffdrive", "panda_diffdrive"])
def test_chain_placements_compiled_and_numpy_equal_pinocchio(robot_name):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(2)
    q0 = robot.initial_configuration()
    Q = np.array([pin.integrate(robot.model, q0, rng.normal(0, 1.0, robot.nv)) for _ in range(7)])
    chain = KinematicChain.from_robot(robot)
    compiled, reference = compiled_chain_placements(chain, Q), reference_chain_placements(chain, Q)
    data = robot.model.createData()
    for k, q in enumerate(Q):
        pin.forwardKinematics(robot.model, data, q)
        for j in range(1, robot.model.njoints):
            for oR, op in (compiled, reference):
                np.testing.assert_allclose(oR[k, j], data.oMi[j].rotation, atol=1e-12)
                np.testing.assert_allclose(op[k, j], data.oMi[j].translation, atol=1e-12)


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "panda_diffdrive"])
def test_the_closest_pair_by_branch_and_bound_is_the_exact_minimum(robot_name):
    """closest() queries pairs in the order of their lower bounds and stops early; it returns
    the minimum of every pair's exact distance, penetrating pairs included (with or without
    the witness points)."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(9)
    q0 = robot.initial_configuration()
    distances = SceneDistances(robot, _scene(rng, robot.end_effector_placement(q0).translation))
    penetrating = 0
    for _ in range(30):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.4, robot.nv))
        every = distances.distances(q)
        closest = distances.closest(q)
        a, b = np.unravel_index(np.argmin(every), every.shape)
        assert closest.distance == every[a, b]
        assert (closest.robot_object, closest.obstacle) == (distances.robot_objects[a],
                                                            distances.obstacles[b].name)
        # the trial monitor's query, without the witness points: the same pair and distance
        bare = distances.closest(q, witness_points=False)
        assert bare[:3] == closest[:3] and bare.point_on_robot is None
        # with a running minimum m: the same answer whenever it is at most m
        for within in (0.0, float(np.median(every[np.isfinite(every)])), every[a, b]):
            pruned = distances.closest(q, within=within, witness_points=False)
            if every[a, b] <= within:
                assert pruned[:3] == closest[:3]
            else:
                assert pruned is None or pruned.distance > within
        penetrating += closest.distance < 0
    assert 0 < penetrating < 30


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "panda_diffdrive"])
def test_the_motion_bound_keeps_the_closest_pair_along_a_motion(robot_name):
    """The trial monitor's query with the motion bound (each pair's last exact distance less
    how far its object can have moved) along a slow motion, against the same query without:
    the same answers at every step with a running minimum, for fewer exact queries."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(4)
    q0 = robot.initial_configuration()
    scene = _scene(rng, robot.end_effector_placement(q0).translation, spread=0.6)
    counted, plain = SceneDistances(robot, scene), SceneDistances(robot, scene)
    queries = {}
    for distances, motion in ((counted, True), (plain, False)):
        exact, calls = distances._exact_distance, []

        def counting(a, b, exact=exact, calls=calls):
            calls.append(1)
            return exact(a, b)

        distances._exact_distance = counting
        queries[motion] = calls
    q, minimum = q0.copy(), np.inf
    for _ in range(200):
        q = pin.integrate(robot.model, q, rng.normal(0, 0.01, robot.nv))
        with_motion = counted.closest(q, within=max(minimum, 0.0), witness_points=False,
                                      motion_bound=True)
        without = plain.closest(q, within=max(minimum, 0.0), witness_points=False)
        assert (with_motion is None) == (without is None)
        if without is not None:
            assert with_motion[:3] == without[:3]
            minimum = min(minimum, without.distance)
    assert np.isfinite(minimum)
    assert len(queries[True]) < len(queries[False])


@pytest.mark.parametrize("robot_name", ["mabi_mobile", "panda_diffdrive"])
def test_a_scan_gives_the_answers_of_closest_at_each_configuration_in_turn(robot_name):
    """SceneDistances.scan (one kernel call per check that needs coal) against closest() with
    the motion bound at each configuration: the same minimum, pair and contacts."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(6)
    q0 = robot.initial_configuration()
    scene = _scene(rng, robot.end_effector_placement(q0).translation, spread=0.6)
    Q, q = [], q0.copy()
    for _ in range(200):
        q = pin.integrate(robot.model, q, rng.normal(0, 0.02, robot.nv))
        Q.append(q)
    scanned, stepped = SceneDistances(robot, scene), SceneDistances(robot, scene)
    batch, one_by_one = RunningDistance(), RunningDistance()
    scanned.scan(np.array(Q[:90]), batch)
    scanned.scan(np.array(Q[90:]), batch)
    for q in Q:
        one_by_one.update(stepped.closest(q, within=max(one_by_one.distance, 0.0),
                                          witness_points=False, motion_bound=True))
    assert vars(batch) == vars(one_by_one)
    assert np.isfinite(batch.distance)


def test_the_environment_cost_is_c1_at_activation_and_its_gradient_is_exact():
    robot = load_robot("mabi_mobile")
    rng = np.random.default_rng(3)
    q0 = robot.initial_configuration()
    scene = _scene(rng, robot.end_effector_placement(q0).translation, spread=0.5)
    cost = EnvironmentCollision(1e-2, SceneDistances(robot, scene), RelaxedBarrier(0.01),
                                margin=0.05, activation=0.3)
    # the pair cost and its slope vanish as a pair reaches the activation distance
    h_on = 0.3 - 0.05
    c, dc, ddc = cost.pair_cost(np.array([h_on - 1e-7, h_on, h_on + 0.1, 0.02, -0.05]))
    assert abs(c[0]) < 1e-12 and abs(dc[0]) < 1e-5 and c[1] == dc[1] == c[2] == dc[2] == 0.0
    assert c[3] > 0 and dc[3] < 0 and c[4] > c[3] and np.all(ddc[3:] > 0)
    # gradient and Gauss-Newton Hessian of the whole term at a node, finite differences
    active = 0
    for _ in range(3):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.2, robot.nv))
        grad, hess = np.zeros((1, robot.nv)), np.zeros((1, robot.nv, robot.nv))
        value = cost.evaluate(q[None], None, np.zeros(1), grad, hess)[0]
        assert value == pytest.approx(cost.evaluate(q[None], None, np.zeros(1))[0], abs=1e-12)
        if value == 0:
            continue
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = 1e-6
            fd = (cost.evaluate(pin.integrate(robot.model, q, e)[None], None, np.zeros(1))[0]
                  - cost.evaluate(pin.integrate(robot.model, q, -e)[None], None, np.zeros(1))[0]) / 2e-6
            assert abs(fd - grad[0, i]) < 1e-4 * max(1.0, abs(fd)), i
        assert np.linalg.eigvalsh(hess[0]).min() > -1e-9
        active += 1
    assert active >= 2


# ----------------------------------------------------------------------------- config errors
def _validate(tmp_path, environment, name="cfg.yaml"):
    data = {"name": "env", "robot": "mabi_mobile", "environment": environment,
            "trajectories": [{"name": "t", "line": {"start": [0, 0, 0], "end": [0, -0.2, 0]}}]}
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    result = subprocess.run([sys.executable, "-m", "wbmpc.cli", "validate", str(path)],
                            capture_output=True, text=True, cwd=ROOT)
    return result, path


def test_bad_obstacles_are_exit_2_naming_file_field_and_problem(tmp_path):
    result, path = _validate(tmp_path, {"obstacles": [
        {"name": "a", "shape": "box", "size": [0.1, 0.2], "position": [1, 0, 0]},
        {"name": "b", "shape": "sphere", "size": [-1.0], "position": [1, 0, 0]},
        {"name": "c", "shape": "cone", "position": [1, 0, 0]}]})
    assert result.returncode == 2
    assert f"{path}:" in result.stderr
    assert "environment.obstacles[0]: a box takes size [x, y, z], got [0.1, 0.2]" in result.stderr
    assert "environment.obstacles[1].size[0]" in result.stderr
    assert "environment.obstacles[2].shape" in result.stderr and "'plane'" in result.stderr
    result, _ = _validate(tmp_path, {"margin": 0.3, "activation": 0.2, "obstacles": [
        {"name": "a", "shape": "sphere", "size": [0.1], "position": [2, 0, 0]},
        {"name": "a", "shape": "sphere", "size": [0.1], "position": [3, 0, 0]}]})
    assert result.returncode == 2
    assert re.search(r"cfg.yaml:\d+:\d+: environment.obstacles\[1\].name: obstacle name 'a' is also "
                     r"obstacle 0's: names must be unique", result.stderr), result.stderr
    assert "activation (0.2 m) must exceed margin (0.3 m)" in result.stderr


def test_an_obstacle_overlapping_the_robot_at_the_start_is_refused(tmp_path):
    result, path = _validate(tmp_path, {"obstacles": [
        {"name": "ok", "shape": "sphere", "size": [0.1], "position": [0.0, -0.5, 0.3], "frame": "relative"},
        {"name": "in_the_wrist", "shape": "sphere", "size": [0.05], "position": [0.0, 0.0, 0.2],
         "frame": "relative"}]})
    assert result.returncode == 2
    assert "environment.obstacles[1]: obstacle 'in_the_wrist' overlaps the robot at its initial" in result.stderr
    assert "'ok'" not in result.stderr


def test_a_mesh_obstacle_is_its_convex_hull_everywhere(tmp_path):
    """A box written as an STL (in mm, scale 0.001) measures as the box primitive: same
    distances and gradients at random configurations."""
    stl = tmp_path / "block.stl"
    box_stl(stl, half=(200.0, 300.0, 100.0))  # mm
    robot = load_robot("mabi_mobile")
    q0 = robot.initial_configuration()
    centre = robot.end_effector_placement(q0).translation + [0.0, -0.6, 0.2]
    placement = pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), centre)
    mesh = SceneDistances(robot, Scene((Obstacle("m", "mesh", (), placement, str(stl), (1e-3,) * 3),)), 1.0)
    box = SceneDistances(robot, Scene((Obstacle("b", "box", (0.4, 0.6, 0.2), placement),)), 1.0)
    rng = np.random.default_rng(5)
    Q = np.array([pin.integrate(robot.model, q0, rng.normal(0, 0.3, robot.nv)) for _ in range(10)])
    node_m, d_m, g_m = mesh.horizon(Q)
    node_b, d_b, g_b = box.horizon(Q)
    np.testing.assert_array_equal(node_m, node_b)
    np.testing.assert_allclose(d_m, d_b, atol=1e-6)
    separated = d_b > 0
    assert separated.sum() > 20
    np.testing.assert_allclose(g_m[separated], g_b[separated], atol=1e-4)


def test_a_concave_mesh_is_its_convex_decomposition_when_asked(tmp_path):
    """An arch over the robot (its opening around the base and the arm): as its hull it is a
    solid block the robot stands in (exit 2); decomposed (CoACD) into its legs and lintel it
    leaves the robot clear, and the parts measure the distances of the arch itself."""
    obj = tmp_path / "arch.obj"
    arch_obj(obj, width=1.8, height=1.8, depth=0.4, leg=0.2, top=0.2)
    arch = {"name": "arch", "shape": "mesh", "file": str(obj), "position": [0.0, 0.0, 0.0],
            "rpy": [0.0, 0.0, 1.5707963268]}
    result, _ = _validate(tmp_path, {"obstacles": [arch]})
    assert result.returncode == 2 and "obstacle 'arch' overlaps the robot" in result.stderr
    result, _ = _validate(tmp_path, {"obstacles": [dict(arch, convex="decomposition")]})
    assert result.returncode == 0, result.stderr
    parts = convex_decomposition(str(obj), (1.0, 1.0, 1.0), 0.05)
    assert 3 <= len(parts) <= 8
    robot = load_robot("mabi_mobile")
    q0 = robot.initial_configuration()
    obstacles = tuple(Obstacle(f"arch[{i}]", "convex", (), pin.SE3.Identity(), points=tuple(map(tuple, p)))
                      for i, p in enumerate(parts))
    probe, request = coal.Sphere(0.05), coal.DistanceRequest()
    for point, true in (([0.0, 0.0, 0.5], 0.65), ([0.0, 0.0, 1.4], 0.15), ([0.5, 0.1, 1.0], 0.15)):
        d = min(coal.distance(probe, coal.Transform3s(np.eye(3), np.array(point)), o.shape(),
                              coal.Transform3s(), request, coal.DistanceResult()) for o in obstacles)
        assert abs(d - true) < 0.01, (point, d)  # the legs at |x| >= 0.7, the lintel from 1.6 m
    assert SceneDistances(robot, Scene(obstacles)).closest(q0).distance > 0.0


def test_a_decomposition_without_coacd_names_what_to_install(monkeypatch, tmp_path):
    obj = tmp_path / "arch.obj"
    arch_obj(obj)
    monkeypatch.setitem(sys.modules, "coacd", None)  # import coacd raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'wbmpc\[decomposition\]'"):
        convex_decomposition(str(obj), (1.0, 1.0, 1.0), 0.0123)  # a threshold not cached


def test_a_missing_or_unreadable_mesh_is_exit_2(tmp_path):
    (tmp_path / "junk.stl").write_text("not a mesh\n")
    result, path = _validate(tmp_path, {"obstacles": [
        {"name": "gone", "shape": "mesh", "file": "missing.stl", "position": [1, 0, 0]},
        {"name": "junk", "shape": "mesh", "file": "junk.stl", "position": [1, 0, 0]},
        {"name": "nofile", "shape": "mesh", "position": [1, 0, 0]}]})
    assert result.returncode == 2
    assert f"environment.obstacles[0]: mesh file not found: {tmp_path / 'missing.stl'}" in result.stderr
    assert f"environment.obstacles[1]: cannot read the mesh {tmp_path / 'junk.stl'}" in result.stderr
    assert "environment.obstacles[2]: a mesh obstacle needs a file" in result.stderr


# ----------------------------------------------------------------------------- plants
@pytest.mark.parametrize("shape", ["box", "mesh", "points"])
@pytest.mark.parametrize("sim", ["pybullet", "mujoco"])
def test_obstacles_are_bodies_in_the_physics_plants(sim, shape, tmp_path):
    """A block 0.5 m ahead of the base's front (a box, or the same box as an STL mesh): driven
    at it for 4 s, the base stops at the block (contact is the engine's) instead of passing
    through it."""
    if sim == "mujoco":
        pytest.importorskip("mujoco") if os.environ.get("WBMPC_REQUIRE_MUJOCO") != "1" else None
        from wbmpc.sim.mujoco_plant import MuJoCoPlant as Plant
    else:
        from wbmpc.sim.pybullet_plant import PyBulletPlant as Plant
    robot = load_robot("mabi_mobile")
    plant = Plant(robot, arm_effort_scale=2.0, settle_time=0.3)
    x0 = plant.reset(robot.initial_configuration()).copy()
    front = x0[0] + robot.spec.base.footprint[0] / 2
    placement = pin.SE3(np.eye(3), np.array([front + 0.6, 0, 0.3]))
    if shape == "box":
        box = Obstacle("block", "box", (0.2, 1.5, 0.6), placement)
    elif shape == "points":  # the block's surface as a sensor's cloud, 4 cm voxels
        field = DistanceField(_box_surface_points((0.2, 1.5, 0.6), 8000), 0.04, 0.5)
        box = Obstacle("block", "field", (), placement, field=field)
    else:
        box_stl(tmp_path / "block.stl", half=(0.1, 0.75, 0.3))
        box = Obstacle("block", "mesh", (), placement, str(tmp_path / "block.stl"))
    plant.set_scene(Scene((box,)))
    u = np.zeros(robot.nu)
    u[0] = 0.3
    plant.command(u)
    plant.advance_to(4_000_000)
    x = plant.true_state()
    assert x[0] - x0[0] > 0.3  # it drove
    distances = SceneDistances(robot, Scene((box,)))
    assert distances.distances(x).min() > -0.02  # but not through the box (penetration < 2 cm)
    plant.close()


def _box_surface_points(size, n, seed=0) -> np.ndarray:
    """n points on the surface of a box of edges ``size`` centred at the origin [m]."""
    rng = np.random.default_rng(seed)
    half = np.asarray(size) / 2
    points = rng.uniform(-half, half, (n, 3))
    axis = rng.integers(3, size=n)
    points[np.arange(n), axis] = half[axis] * rng.choice([-1.0, 1.0], n)
    return points


def test_a_distance_field_measures_a_cloud_to_a_voxel_and_its_gradient_is_exact():
    """A sphere's surface as 20 000 points, 2 cm voxels: outside the sphere the field is the
    distance to it within one voxel; the gradient is the trilinear interpolant's own (central
    differences, away from the cell faces where it jumps); beyond the padding the field is inf."""
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(20000, 3))
    cloud = 0.3 * directions / np.linalg.norm(directions, axis=1)[:, None]
    field = DistanceField(cloud, 0.02, 0.3)
    points = rng.uniform(-0.55, 0.55, (3000, 3))
    radius = np.linalg.norm(points, axis=1)
    distance, gradient = field.query(points)
    outside = (radius > 0.34) & np.isfinite(distance)
    assert outside.sum() > 1000
    assert np.abs(distance[outside] - (radius[outside] - 0.3)).max() < 0.02 * 1.25
    hollow = (radius < 0.26) & np.isfinite(distance)  # a cloud is a surface: free inside it
    assert np.abs(distance[hollow] - (0.3 - radius[hollow])).max() < 0.02 * 1.5
    u = (points - field.origin) / field.voxel
    interior = np.all(np.abs(u - np.round(u)) > 0.01, axis=1) & np.isfinite(distance)
    eps = 1e-7
    fd = np.stack([(field.query(points + eps * e)[0] - field.query(points - eps * e)[0]) / (2 * eps)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(fd[interior], gradient[interior], atol=1e-5)
    far, _ = field.query(np.array([[2.0, 0.0, 0.0]]))
    assert far[0] == np.inf


def test_a_point_cloud_obstacle_measures_as_its_solid_and_its_gradients_are_exact(tmp_path):
    """A block's surface cloud against the block itself: each link's closest surface point
    measures as the solid to a voxel and the sampling (2 cm each); the cost's per-sphere
    gradients (the covering spheres) match finite differences."""
    robot = load_robot("mabi_mobile")
    q0 = robot.initial_configuration()
    centre = robot.end_effector_placement(q0).translation + [0.25, -0.3, -0.1]
    placement = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.3), centre)
    size = (0.3, 0.6, 0.4)
    field = DistanceField(_box_surface_points(size, 12000), 0.02, 1.0)
    cloud = SceneDistances(robot, Scene((Obstacle("cloud", "field", (), placement, field=field),)))
    solid = SceneDistances(robot, Scene((Obstacle("block", "box", size, placement),)))
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.2, robot.nv))
        d_cloud, d_solid = cloud.distances(q)[:, 0], solid.distances(q)[:, 0]
        near = np.isfinite(d_cloud) & (d_solid > 0)
        assert near.sum() >= 3
        np.testing.assert_allclose(d_cloud[near], d_solid[near], atol=0.03)
    Q = np.array([pin.integrate(robot.model, q0, rng.normal(0, 0.1, robot.nv)) for _ in range(3)])
    cloud.cutoff = 0.3
    node, d, g = cloud.horizon(Q)
    assert len(d) > 10
    eps, errors = 1e-6, []
    for j in range(robot.nv):
        step = np.zeros(robot.nv)
        step[j] = eps
        plus = cloud.horizon(np.array([pin.integrate(robot.model, q, step) for q in Q]), gradients=False)
        minus = cloud.horizon(np.array([pin.integrate(robot.model, q, -step) for q in Q]), gradients=False)
        if len(plus[1]) == len(d) == len(minus[1]):
            errors.append(np.abs((plus[1] - minus[1]) / (2 * eps) - g[:, j]))
    errors = np.concatenate(errors)
    assert len(errors) >= 6 * len(d) and np.median(errors) < 1e-6 and np.mean(errors < 1e-4) > 0.95


def test_point_clouds_are_read_from_every_file_type(tmp_path):
    from plyfile import PlyData, PlyElement

    from wbmpc.model.distance_field import load_point_cloud

    points = np.random.default_rng(1).normal(size=(40, 3))
    np.savez(tmp_path / "a.npz", points=points)
    np.save(tmp_path / "b.npy", points)
    np.savetxt(tmp_path / "c.xyz", points)
    np.savetxt(tmp_path / "d.csv", np.column_stack([points, np.ones(40)]), delimiter=",")
    vertex = np.array([tuple(p) for p in points], dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(tmp_path / "e.ply"))
    for name in ("a.npz", "b.npy", "c.xyz", "d.csv", "e.ply"):
        np.testing.assert_allclose(load_point_cloud(str(tmp_path / name)), points, atol=1e-12)
    np.testing.assert_allclose(load_point_cloud(str(tmp_path / "a.npz"), (1e-3,) * 3), points * 1e-3)
    np.save(tmp_path / "flat.npy", points[:, :2])
    with pytest.raises(ValueError, match=r"flat\.npy: needs N x 3 points"):
        load_point_cloud(str(tmp_path / "flat.npy"))


def test_a_point_cloud_config_validates_and_its_errors_name_the_field(tmp_path):
    cloud = tmp_path / "board.xyz"
    np.savetxt(cloud, _box_surface_points((0.05, 1.0, 0.6), 3000) + [1.2, 0.0, 0.0])
    ok = {"name": "board", "shape": "points", "file": str(cloud), "voxel": 0.02,
          "position": [0.0, 0.0, 0.0], "frame": "relative"}
    result, _ = _validate(tmp_path, {"obstacles": [ok]})
    assert result.returncode == 0, result.stderr
    for bad, message in ((dict(ok, voxel=None), "needs a file (the cloud) and a voxel size"),
                         (dict(ok, file=str(tmp_path / "none.npz")), "point cloud file not found"),
                         (dict(ok, file=str(tmp_path / "cfg.yaml")), "a point cloud is one of")):
        result, path = _validate(tmp_path, {"obstacles": [bad]}, name="bad.yaml")
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert re.search(rf"{re.escape(str(path))}:\d+:\d+: environment\.obstacles\[0\]", result.stderr)


# ----------------------------------------------------------------------------- scenario
def _short(config: ExperimentConfig, trajectory: str, cost: bool) -> ExperimentConfig:
    data = config.model_dump(mode="json")
    data["environment"]["cost"] = cost
    data["trajectories"] = [dict(t, approach_time=1.0, settle_time=0.2, tail_time=0.2)
                            for t in data["trajectories"] if t["name"] == trajectory]
    data["trajectories"][0]["line"].update(speed=0.1, ramp_time=1.0)
    data["simulation"]["engine"] = "kinematic"
    data["recording"]["poses"] = 40
    return ExperimentConfig.model_validate(data)


@pytest.mark.parametrize("trajectory", ["past_the_pillar", "under_the_shelf", "over_the_counter"])
def test_the_cost_keeps_the_robot_off_the_obstacles_and_without_it_they_are_hit(trajectory):
    config = load_config(ROOT / "configs" / "obstacles.yaml")
    results = {}
    for cost in (False, True):
        cfg = _short(config, trajectory, cost)
        results[cost] = run_trial(cfg, cfg.trajectories[0], "riccati")
    off, on = results[False].extra_metrics, results[True].extra_metrics
    assert results[False].status == "collision" and off["env_collision_steps"] > 0
    assert off["min_env_clearance_m"] < 0
    assert results[True].status == "ok" and on["env_collision_steps"] == 0
    assert on["min_env_clearance_m"] > 0.02
    assert results[True].qp_failures == 0


def test_the_report_draws_the_scene_from_above(tmp_path):
    """plot_scene on the committed obstacle runs: one PNG per config with obstacles (and none
    for a config without)."""
    import json

    from wbmpc.evaluation.plots import plot_scene

    records = [json.loads(line) for line in (ROOT / "results" / "obstacles" / "trials.jsonl").open()]
    config = load_config(ROOT / "configs" / "obstacles.yaml")
    path = plot_scene(config, records, tmp_path)
    assert path.name == "obstacles_scene.png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 20_000
    assert plot_scene(load_config(ROOT / "configs" / "airbrush.yaml"), records, tmp_path) is None


def test_the_distance_field_kernel_is_its_reference():
    from wbmpc.jit import use_implementation
    rng = np.random.default_rng(3)
    cloud = _box_surface_points((0.4, 0.2, 0.6), 3000)
    field = DistanceField(cloud, 0.03, 0.3)
    with use_implementation("reference"):
        reference = DistanceField(cloud, 0.03, 0.3)
    queries = rng.uniform(-0.8, 0.8, (4000, 3))  # inside, near and outside the grid
    d, g = field.query(queries)
    d_ref, g_ref = reference.query(queries)
    assert field._compiled and not reference._compiled
    assert np.array_equal(np.isinf(d), np.isinf(d_ref)) and np.isinf(d).any() and np.isfinite(d).any()
    finite = np.isfinite(d)
    assert np.abs(d[finite] - d_ref[finite]).max() <= 1e-10
    assert np.abs(g - g_ref).max() <= 1e-10


def test_a_clouds_engine_shapes_are_its_occupied_voxels():
    """The surface mesh (PyBullet) is closed and outward, enclosing exactly the occupied
    voxels; the boxes (MuJoCo) cover each occupied voxel once and nothing else."""
    field = DistanceField(_box_surface_points((0.4, 0.3, 0.5), 4000, seed=2), 0.04, 0.2)
    voxel, centres = field.voxel, field.occupied_centres()
    vertices, triangles = field.surface_mesh()
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6  # > 0 only if outward
    assert volume == pytest.approx(len(centres) * voxel ** 3, rel=1e-9)
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts % 2 == 0).all()  # every edge shared: no hole
    boxes, halves = field.occupied_boxes()
    assert len(boxes) < len(centres)
    cover = np.zeros(len(centres), dtype=int)
    for centre, half in zip(boxes, halves):
        cover += np.all(np.abs(centres - centre) < half, axis=1)
    assert (cover == 1).all()
    assert np.prod(2 * halves, axis=1).sum() == pytest.approx(len(centres) * voxel ** 3, rel=1e-9)


def test_a_scanned_box_measures_as_the_box_to_half_a_voxel_and_its_gradient_is_the_normal():
    """A box's surface with 2 mm noise, 2 cm voxels, queried 0-25 cm outside it: the field is
    the exact distance less at most half a voxel (the solid layer the engines collide with),
    to the noise, and its gradient within 3 cm of the faces is their normal (the patches'
    planes: 3 degrees median)."""
    size, voxel, noise = np.array([0.4, 0.3, 0.6]), 0.02, 0.002
    rng = np.random.default_rng(5)
    cloud = _box_surface_points(tuple(size), 40000, seed=5) + rng.normal(0, noise, (40000, 3))
    field = DistanceField(cloud, voxel, 0.5)
    half = size / 2
    points = rng.uniform(-half - 0.25, half + 0.25, (20000, 3))
    outside = np.maximum(np.abs(points) - half, 0.0)
    exact = np.linalg.norm(outside, axis=1)
    keep = (exact > 0.0) & (exact < 0.25)
    points, exact, outside = points[keep], exact[keep], outside[keep]
    distance, gradient = field.query(points)
    error = distance - (exact - voxel / 2)
    assert np.abs(error).mean() < 2 * noise, np.abs(error).mean()
    assert np.percentile(np.abs(error), 95) < voxel / 2 + 2 * noise
    # against the exact surface: within half a voxel plus the noise, and (but for 1 %) never
    # farther than it by more than the noise
    assert np.percentile(np.abs(distance - exact), 95) < voxel / 2 + noise
    assert np.percentile(distance - exact, 99) < noise
    near_face = (exact < 0.03) & (np.count_nonzero(outside > 0, axis=1) == 1)  # off a face, not an edge
    normal = np.sign(points) * (outside > 0)
    cos = np.einsum("ij,ij->i", gradient[near_face], normal[near_face]) / np.linalg.norm(gradient[near_face], axis=1)
    assert near_face.sum() > 100 and np.isfinite(cos).all()  # no flat cell near the surface
    assert np.median(np.degrees(np.arccos(np.clip(cos, -1, 1)))) < 5.0


def test_the_distance_only_query_is_the_querys_distance():
    rng = np.random.default_rng(4)
    cloud = _box_surface_points((0.3, 0.4, 0.5), 6000, seed=4) + rng.normal(0, 0.002, (6000, 3))
    field = DistanceField(cloud, 0.03, 0.3)
    points = rng.uniform(-0.5, 0.5, (3000, 3))
    np.testing.assert_array_equal(field.distances(points), field.query(points)[0])
    np.testing.assert_allclose(field.distances(points), field.query_reference(points)[0],
                               rtol=0, atol=1e-12)
