"""Every bundled robot in every plant: one URDF for the engines, mesh collision geometry as
convex hulls, package:// meshes through package_dirs, a 7-DOF arm."""

import shutil
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml

from wbmpc.errors import RobotModelError, WbmpcError
from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.evaluation.trial import run_trial
from wbmpc.model.robot import load_robot, robot_description_files
from wbmpc.resources import bundled_robot_names, robots_dir
from wbmpc.model.self_distances import SelfDistances
from wbmpc.sim.physical_robot import castor_joints
from wbmpc.sim.pybullet_plant import check_castor_damping

from helpers import box_stl as _box_stl, random_configuration

ROBOTS = bundled_robot_names()
ROOT = Path(__file__).resolve().parents[1]


def _reduced_description_model(robot):
    """pinocchio model of the description URDF, reduced to the MPC's joints as load_robot does."""
    full = pin.buildModelFromUrdf(str(robot.description_urdf), pin.JointModelFreeFlyer())
    locked = [full.getJointId(n) for n in list(full.names)[2:] if n not in robot.spec.arm_joints]
    return pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full


def test_the_bundled_robots_include_a_7_dof_arm():
    assert {"mabi_mobile", "ur5_diffdrive", "panda_diffdrive"} <= set(ROBOTS)
    panda = load_robot("panda_diffdrive")
    assert (panda.n_arm, panda.nq, panda.nv, panda.nu) == (7, 14, 13, 9)


@pytest.mark.parametrize("name", ROBOTS)
def test_the_description_urdf_has_the_mpc_model_kinematics(name):
    """The one URDF the engines load (an arm merged in from its own file, meshes as absolute
    paths) gives every frame of the MPC's model the same pose, at random configurations."""
    robot = load_robot(name)
    model = _reduced_description_model(robot)
    assert list(model.names) == list(robot.model.names)
    data = model.createData()
    rng = np.random.default_rng(3)
    frames = [f.name for f in robot.model.frames if f.name != "universe"]
    checked = 0
    for _ in range(10):
        q = random_configuration(robot, rng)
        pin.framesForwardKinematics(model, data, q)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        for frame in frames:
            if not model.existFrame(frame):
                continue
            expected = robot.data.oMf[robot.model.getFrameId(frame)]
            actual = data.oMf[model.getFrameId(frame)]
            np.testing.assert_allclose(actual.homogeneous, expected.homogeneous, atol=1e-12,
                                       err_msg=frame)
            checked += 1
    assert checked >= 10 * (robot.n_arm + 3)
    if robot.spec.arm is not None:  # the assembled file: meshes resolved, visuals dropped
        text = robot.description_urdf.read_text()
        assert "package://" not in text and "<visual" not in text


@pytest.mark.parametrize("name", ["ur5_diffdrive", "panda_diffdrive"])
def test_mesh_collision_geometry_is_checked_as_convex_hulls(name):
    """The arms' STL collision meshes become coal convex hulls; a hull contains its mesh, so a
    hull pair is never farther apart than the meshes, and on these convex-ish links within a
    few centimetres of them."""
    robot = load_robot(name)
    checker = SelfDistances(robot)
    objects = checker.geom.geometryObjects
    hulls = [o.name for o in objects if isinstance(o.geometry, coal.ConvexBase)]
    assert len(hulls) >= robot.n_arm
    meshes = {}  # the same objects as raw BVH meshes
    raw = pin.buildGeomFromUrdf(pin.buildModelFromUrdf(str(robot.description_urdf), pin.JointModelFreeFlyer()),
                                str(robot.description_urdf), pin.GeometryType.COLLISION)
    for obj in raw.geometryObjects:
        meshes[obj.name] = obj.geometry
    rng = np.random.default_rng(0)
    request, compared = coal.DistanceRequest(), 0
    for _ in range(5):
        q = random_configuration(robot, rng)
        distances = checker.distances(q)
        assert np.all(np.isfinite(distances))
        pin.updateGeometryPlacements(checker.model, checker.data, checker.geom, checker.geom_data, q)
        for (a, b), d in zip(checker.pairs, distances):
            if a not in hulls or b not in hulls or d < 0.01:
                continue
            ia, ib = checker.geom.getGeometryId(a), checker.geom.getGeometryId(b)
            result = coal.DistanceResult()
            mesh_distance = coal.distance(meshes[a], coal.Transform3s(checker.geom_data.oMg[ia]),
                                          meshes[b], coal.Transform3s(checker.geom_data.oMg[ib]),
                                          request, result)
            assert d <= mesh_distance + 1e-6, (a, b)
            assert mesh_distance - d < 0.05, (a, b)
            compared += 1
    assert compared >= 20
    closest = checker.clearances(robot.initial_configuration())
    assert 0.0 < closest.overall <= closest.arm_base < 1.0


def test_an_attached_arms_own_base_link_is_adjacent_to_its_first_link():
    """The UR5's base_link (renamed arm/base_link) rides on the mobile base but is what the
    shoulder turns against: that pair is skipped like any adjacent pair, the rest is checked."""
    checker = SelfDistances(load_robot("ur5_diffdrive"))
    assert ("arm/base_link_0", "shoulder_link_0") not in checker.pairs
    assert ("arm/base_link_0", "upper_arm_link_0") in checker.pairs
    # the mobile base's box and the shoulder are checked, but no joint changes their distance
    assert ("base_link_0", "shoulder_link_0") in checker.invariant_pairs


def test_castors_are_the_base_prismatic_joints_not_the_fingers():
    panda = load_robot("panda_diffdrive")
    assert sorted(castor_joints(panda)) == [f"CASTOR_{c}_SUSPENSION" for c in ("FL", "FR", "RL", "RR")]


def test_an_unstable_castor_damper_is_refused_with_what_would_work(mabi):
    with pytest.raises(WbmpcError, match=r"CASTOR_X.*1\.5 kg.*lower the damping below 2850"):
        check_castor_damping(mabi, "CASTOR_X", 1.5, 4000.0, 1e-3)
    check_castor_damping(mabi, "CASTOR_X", 2.5, 4000.0, 1e-3)  # the MabiMobile's castors


# ----------------------------------------------------------------------------- package:// meshes
@pytest.fixture()
def package_robot(tmp_path):
    """The MabiMobile with its forearm's collision cylinder replaced by a mesh named
    ``package://wbmpc_fixture/meshes/forearm.stl``, the package in ``tmp/packages``."""
    folder = tmp_path / "robot"
    folder.mkdir()
    urdf = (robots_dir() / "mabi_mobile" / "mabi_mobile.urdf").read_text()
    cylinder = ('<collision>\n      <origin xyz="0 0.115 0.37" rpy="0 0 0"/>\n'
                '      <geometry><cylinder radius="0.048" length="0.25"/></geometry>')
    assert urdf.count(cylinder) == 1
    urdf = urdf.replace(cylinder, cylinder.split("<geometry>")[0] + '<geometry><mesh filename='
                        '"package://wbmpc_fixture/meshes/forearm.stl"/></geometry>')
    (folder / "mabi_mesh.urdf").write_text(urdf)
    _box_stl(tmp_path / "packages" / "wbmpc_fixture" / "meshes" / "forearm.stl")
    spec = yaml.safe_load((robots_dir() / "mabi_mobile" / "robot.yaml").read_text())
    spec.update(name="mabi_mesh", urdf="mabi_mesh.urdf", package_dirs=["../packages"])
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    return folder / "robot.yaml"


def test_package_meshes_resolve_through_package_dirs(package_robot):
    robot = load_robot(package_robot)
    mesh = (package_robot.parent.parent / "packages" / "wbmpc_fixture" / "meshes" / "forearm.stl").resolve()
    assert robot.description_urdf != robot.urdf_path  # rewritten: PyBullet and MuJoCo need paths
    assert f'filename="{mesh}"' in robot.description_urdf.read_text()
    assert mesh in robot_description_files(package_robot)  # part of the robot's hash
    checker = SelfDistances(robot)
    forearm = [o for o in checker.geom.geometryObjects if o.name == "FOREARM_0"][0]
    assert isinstance(forearm.geometry, coal.ConvexBase)
    assert forearm.geometry.num_points == 8
    closest = checker.clearances(robot.initial_configuration())
    assert np.isfinite([closest.arm_base, closest.arm_arm]).all()


def test_package_meshes_resolve_through_ros_package_path(package_robot, monkeypatch):
    spec = yaml.safe_load(package_robot.read_text())
    spec["package_dirs"] = []
    package_robot.write_text(yaml.safe_dump(spec))
    with pytest.raises(RobotModelError, match=r"package://wbmpc_fixture/meshes/forearm\.stl.*package_dirs"):
        load_robot(package_robot)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(package_robot.parent.parent / "packages"))
    assert load_robot(package_robot).description_urdf.is_file()


def _config(tmp_path, robot, sim, name="cfg.yaml", **extra):
    data = {
        "name": "lateral", "robot": str(robot), "solvers": ["riccati"],
        "mpc": {"terminal_weight": 50.0},
        "simulation": {"engine": sim, "noise": "ideal", "settle_time": 0.3},
        "recording": {"poses": 40, "motion_hz": 0},
        "trajectories": [{"name": "lateral", "approach_time": 0.5, "settle_time": 0.2, "tail_time": 0.2,
                          "line": {"start": [0.0, 0.0, 0.0], "end": [0.0, -0.3, 0.0],
                                   "speed": 0.1, "ramp_time": 1.0}}],
        **extra,
    }
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "wbmpc.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, env=env)


def test_a_package_robot_validates_and_evaluates_and_a_missing_package_is_exit_2(package_robot, tmp_path):
    config = _config(tmp_path, package_robot, "pybullet")
    result = _cli("validate", config)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "out"
    result = _cli("evaluate", config, "--out", out, "--no-plots")
    assert result.returncode == 0, result.stderr
    row = __import__("pandas").read_csv(out / "table1.csv").iloc[0]
    assert row["status"] == "ok" and row["mu_pos_m"] < 0.01  # a short, fast stroke lags a few mm
    shutil.rmtree(package_robot.parent.parent / "packages")
    for command in (("validate", config), ("evaluate", config, "--out", tmp_path / "out2")):
        result = _cli(*command)
        assert result.returncode == 2, result.stderr
        assert "package://wbmpc_fixture/meshes/forearm.stl" in result.stderr
        assert str(package_robot.parent / "mabi_mesh.urdf") in result.stderr
    assert not (tmp_path / "out2" / "trials.jsonl").exists()


# ----------------------------------------------------------------------------- closed loops
@pytest.fixture(scope="module")
def lateral_trials(tmp_path_factory):
    """A 0.3 m lateral line for the two arms from a second URDF, in PyBullet (and MuJoCo, see
    test_mujoco.py): status, accuracy and the validation columns."""
    tmp = tmp_path_factory.mktemp("lateral")
    out = {}
    for robot in ("ur5_diffdrive", "panda_diffdrive"):
        cfg = ExperimentConfig.model_validate(yaml.safe_load(_config(tmp, robot, "pybullet").read_text()))
        out[robot] = run_trial(cfg, cfg.trajectories[0], "riccati")
        out[robot, "kinematic"] = run_trial(cfg, cfg.trajectories[0], "riccati", sim="kinematic")
    return out


@pytest.mark.parametrize("robot", ["ur5_diffdrive", "panda_diffdrive"])
def test_arms_from_a_second_urdf_run_in_pybullet_with_real_validation(lateral_trials, robot):
    result = lateral_trials[robot]
    assert result.status == "ok" and result.qp_failures == 0
    # this short, fast stroke lags several mm in the MPC's own model too: the physics adds
    # little to that
    exact = lateral_trials[robot, "kinematic"].position_errors.mean()
    assert result.position_errors.mean() < exact + 1.5e-3
    assert result.rotation_errors.mean() < 0.2  # deg
    m = result.extra_metrics
    assert 0.0 < m["min_clearance_m"] <= m["min_arm_base_clearance_m"] < 1.0
    assert m["collision_steps"] == 0
    assert m["max_joint_limit_violation_rad"] == 0.0
    assert 0.0 < m["max_base_pitch_deg"] < 2.0
