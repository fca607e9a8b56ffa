"""The MuJoCo plant: kinematics against pinocchio, the drives, the unicycle, closed loops, and
the message without MuJoCo.

MuJoCo is a test dependency (``.[test]``); CI sets ``WBMPC_REQUIRE_MUJOCO=1`` so that a missing
MuJoCo fails instead of skipping."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

if os.environ.get("WBMPC_REQUIRE_MUJOCO") != "1":
    pytest.importorskip("mujoco")

from wbmpc.evaluation.config import ExperimentConfig  # noqa: E402
from wbmpc.evaluation.trial import run_trial  # noqa: E402
from wbmpc.model.robot import load_robot  # noqa: E402
from wbmpc.resources import bundled_robot_names  # noqa: E402
from wbmpc.sim.mujoco_plant import MuJoCoPlant  # noqa: E402
from wbmpc.sim.plant import Plant  # noqa: E402

from helpers import random_configuration  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = bundled_robot_names()


@pytest.fixture(scope="module", params=ROBOTS)
def plant(request):
    robot = load_robot(request.param)
    p = MuJoCoPlant(robot, arm_effort_scale=2.0)
    yield p
    p.close()


def _yaw(q) -> float:
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))


def test_the_mujoco_plant_implements_the_plant_protocol(plant):
    assert isinstance(plant, Plant) and plant.name == "mujoco" and plant.step_us == 1000


def test_mujoco_and_pinocchio_agree_on_every_link_pose(plant):
    """Every link of the URDF that the MPC's model has as a frame, at random configurations
    (base tilted, arm anywhere within its limits): 1e-6 m and 1e-6 rad."""
    robot = plant.robot
    links = [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY]
    assert len(links) >= robot.n_arm + 3
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = random_configuration(robot, rng)
        plant.place(q)
        np.testing.assert_allclose(plant.true_state(), q, atol=1e-12)
        for link in links:
            position, quaternion = plant.link_pose(link)
            expected = robot.frame_placement(q, link)
            np.testing.assert_allclose(position, expected.translation, atol=1e-6, err_msg=link)
            R = pin.Quaternion(quaternion[3], *quaternion[:3]).toRotationMatrix()
            assert np.linalg.norm(pin.log3(expected.rotation.T @ R)) < 1e-6, link


def test_the_arm_servos_hold_their_rates_one_joint_at_a_time(plant):
    """0.2 rad/s on one joint for 0.5 s, the others at rest, every joint in turn: each joint
    ends within 1 mrad of its integrated command (the other joints within 1 mrad of rest)."""
    robot = plant.robot
    plant.reset(robot.initial_configuration())
    for joint in range(robot.n_arm):
        before = plant.true_state().copy()
        u = np.zeros(robot.nu)
        u[2 + joint] = 0.2
        plant.command(u)
        plant.advance_to(plant.time_us + 500_000)
        moved = plant.true_state()[7:] - before[7:]
        moved[joint] -= 0.1
        assert np.abs(moved).max() < 1e-3, robot.spec.arm_joints[joint]


def test_the_base_driven_at_constant_rates_follows_the_unicycle(plant):
    """(v, omega) = (0.2 m/s, 0.3 rad/s) through the wheels: after a 1 s spin-up, 2 s follow the
    unicycle from the pose then to 1 cm, the yaw rate to 3 %, and the base stays level."""
    robot = plant.robot
    plant.reset(robot.initial_configuration())
    v, omega, T = 0.2, 0.3, 2.0
    u = np.zeros(robot.nu)
    u[:2] = v, omega
    plant.command(u)
    plant.advance_to(1_000_000)
    a = plant.true_state().copy()
    plant.advance_to(3_000_000)
    b = plant.true_state().copy()
    yaw_a, yaw_b = _yaw(a), _yaw(b)
    expected = a[:2] + v / omega * np.array([np.sin(yaw_a + omega * T) - np.sin(yaw_a),
                                             np.cos(yaw_a) - np.cos(yaw_a + omega * T)])
    assert np.linalg.norm(b[:2] - expected) < 0.01
    assert abs((yaw_b - yaw_a) / T - omega) < 0.03 * omega
    assert abs(b[2] - a[2]) < 1e-3


def test_the_suspension_settles_with_the_wheels_on_the_ground(plant):
    robot = plant.robot
    x0 = plant.reset(robot.initial_configuration())
    wheel = robot.spec.base.wheel_joints[0]
    from wbmpc.sim.physical_robot import wheel_child_link

    centre, _ = plant.link_pose(wheel_child_link(robot, wheel))
    assert abs(centre[2] - robot.spec.base.wheel_radius) < 2e-3  # resting on the plane
    assert np.abs(x0[7:] - robot.initial_configuration()[7:]).max() < 5e-3  # the arm held


# ----------------------------------------------------------------------------- closed loops
def _lateral(robot: str) -> ExperimentConfig:
    return ExperimentConfig.model_validate({
        "name": "lateral", "robot": robot, "solvers": ["riccati"], "mpc": {"terminal_weight": 50.0},
        "simulation": {"engine": "mujoco", "noise": "ideal", "settle_time": 0.3},
        "recording": {"poses": 40, "motion_hz": 0},
        "trajectories": [{"name": "lateral", "approach_time": 0.5, "settle_time": 0.2, "tail_time": 0.2,
                          "line": {"start": [0.0, 0.0, 0.0], "end": [0.0, -0.3, 0.0],
                                   "speed": 0.1, "ramp_time": 1.0}}],
    })


@pytest.mark.parametrize("robot", ["ur5_diffdrive", "panda_diffdrive"])
def test_arms_from_a_second_urdf_run_in_mujoco_with_real_validation(robot):
    cfg = _lateral(robot)
    result = run_trial(cfg, cfg.trajectories[0], "riccati")
    exact = run_trial(cfg, cfg.trajectories[0], "riccati", sim="kinematic")
    assert result.status == "ok" and result.qp_failures == 0
    assert result.position_errors.mean() < exact.position_errors.mean() + 1.5e-3
    m = result.extra_metrics
    assert 0.0 < m["min_clearance_m"] <= m["min_arm_base_clearance_m"] < 1.0
    assert m["collision_steps"] == 0 and m["max_joint_limit_violation_rad"] == 0.0
    assert 0.0 < m["max_base_pitch_deg"] < 2.0


def test_mujoco_trials_are_deterministic():
    cfg = _lateral("panda_diffdrive")
    first = run_trial(cfg, cfg.trajectories[0], "riccati", until_s=1.0)
    again = run_trial(cfg, cfg.trajectories[0], "riccati", until_s=1.0)
    np.testing.assert_array_equal(first.position_errors, again.position_errors)


def test_sim_mujoco_without_mujoco_is_exit_2_with_the_pip_command(tmp_path):
    config = tmp_path / "cfg.yaml"
    config.write_text(yaml.safe_dump({"name": "x", "robot": "mabi_mobile", "trajectories": [
        {"name": "dash", "line": {"start": [0, 0, 0], "end": [0, -0.1, 0]}}]}))
    hide = ("import sys; sys.modules['mujoco'] = None; from wbmpc.cli import main; "
            "main(['evaluate', sys.argv[1], '--sim', 'mujoco', '--out', sys.argv[2]])")
    result = subprocess.run([sys.executable, "-c", hide, str(config), str(tmp_path / "out")],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 2, result.stderr
    assert "pip install 'wbmpc[mujoco]'" in result.stderr and str(config) in result.stderr
    assert not (tmp_path / "out" / "trials.jsonl").exists()
