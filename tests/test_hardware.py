"""Hardware error sources from first principles, and the error budget.

Each source alone has the effect its physics says: a dead time and a first-order velocity loop
lag a constant-speed command by ``v (D + 1 / (2 pi f))`` and reach 63 % of a step one time
constant after the dead time; an encoder zero offset e at lever r moves the believed tool by
``r e``; a joint spring k deflects the link by ``g(q) / k`` with g the derivative of the
potential energy; the camera's height and heading drift grow with the distance travelled at the
sampled rates; wheel radius and slip errors scale the base's motion; encoders read whole counts.
The budget's shares and root-sum-square check follow their definitions; the CLI refuses a config
without sources; a plant with every source off is the ideal plant bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
import yaml

from wbmpc.evaluation.budget import budget_cases, budget_tables, top_sources
from wbmpc.evaluation.sweep_points import SweepPoint
from wbmpc.model.lie import base_rotation
from wbmpc.sim import KinematicPlant
from wbmpc.sim.estimator import NoiseProfile, StateEstimator
from wbmpc.sim.hardware import (SOURCES, BaseDriveModel, CalibrationModel, CalibrationSample,
                                ComplianceModel, EncoderModel, HardwarePlant, HardwareProfile,
                                LocalisationModel, ServoModel, TrueKinematics, load_hardware_profile)

from test_cli import TINY, _cli, _write


def _plant(robot, profile: HardwareProfile, seed: int = 0, step_us: int = 1000, estimator=None):
    inner = KinematicPlant(robot, step_us, estimator=estimator)
    return HardwarePlant(inner, robot, profile, seed)


# --------------------------------------------------------------------------- servo
@pytest.mark.parametrize("delay_s, bandwidth_hz", [(0.006, 5.0), (0.0, 20.0), (0.012, 0.0)])
def test_a_constant_rate_lags_by_the_dead_time_and_the_time_constant(mabi, delay_s, bandwidth_hz):
    """A ramp through a dead time D and a first-order lag of time constant tau = 1/(2 pi f)
    trails the ideal ramp by v (D + tau) once the lag has settled (a discrete lag per step dt:
    tau_d = dt (1 - alpha) / alpha, within 1 % of tau at dt = 1 ms)."""
    rate = 0.2
    profile = HardwareProfile(servo=ServoModel(bandwidth_hz=bandwidth_hz, dead_time_s=delay_s))
    plant, ideal = _plant(mabi, profile), KinematicPlant(mabi, 1000)
    q0 = mabi.initial_configuration()
    plant.reset(q0)
    ideal.reset(q0)
    u = np.zeros(mabi.nu)
    u[2:] = rate
    plant.command(u)
    ideal.command(u)
    plant.advance_to(2_000_000)
    ideal.advance_to(2_000_000)
    lag = ideal.true_state()[7:] - plant.true_state()[7:]
    dt = 1e-3
    alpha = 1 - math.exp(-2 * math.pi * bandwidth_hz * dt) if bandwidth_hz else 1.0
    expected = rate * (round(delay_s / dt) * dt + dt * (1 - alpha) / alpha)
    np.testing.assert_allclose(lag, expected, rtol=1e-6, atol=1e-12)
    if bandwidth_hz:
        assert abs(expected / rate - delay_s - 1 / (2 * math.pi * bandwidth_hz)) < 0.01 / (2 * math.pi * bandwidth_hz) + 1e-3


def test_a_velocity_step_reaches_63_percent_one_time_constant_after_the_dead_time(mabi):
    f, dead = 5.0, 0.004
    servo = HardwarePlant(KinematicPlant(mabi, 1000), mabi,
                          HardwareProfile(servo=ServoModel(bandwidth_hz=f, dead_time_s=dead)), 0)
    servo.reset(mabi.initial_configuration())
    u = np.zeros(mabi.nu)
    u[2] = 1.0
    servo.command(u)
    tau_us = int(round(1e6 / (2 * math.pi * f)))
    servo.advance_to(int(dead * 1e6) + tau_us)
    assert servo._arm_path.output[0] == pytest.approx(1 - math.exp(-1), abs=0.01)
    servo.advance_to(int(dead * 1e6) + 5 * tau_us)
    assert servo._arm_path.output[0] == pytest.approx(1 - math.exp(-5), abs=0.01)


# --------------------------------------------------------------------------- calibration
def test_an_encoder_offset_moves_the_believed_tool_by_the_lever_times_the_offset(mabi):
    """The encoder of SH_ROT (a vertical axis) reads q + e: the tool the MPC believes in is
    displaced by r e, r the tool's distance from that axis."""
    profile = HardwareProfile(calibration=CalibrationModel(joint_offset_rad=0.002))
    plant = _plant(mabi, profile, seed=3)
    x_true = plant.reset(mabi.configuration(arm=[0.3, -2.16, -2.02, 0.0, 1.04, 0.0]))
    x_meas = plant.measured_state()
    np.testing.assert_allclose(x_meas[7:] - x_true[7:], plant.joint_offsets, atol=1e-15)
    only_first = x_true.copy()
    only_first[7] += plant.joint_offsets[0]
    tool_true = mabi.end_effector_placement(x_true).translation
    tool_believed = mabi.end_effector_placement(only_first).translation
    pin.forwardKinematics(mabi.model, mabi.data, x_true)
    shoulder = mabi.data.oMi[mabi.model.getJointId("SH_ROT")]
    axis = shoulder.rotation[:, 2]
    radial = tool_true - shoulder.translation
    lever = np.linalg.norm(radial - axis * (axis @ radial))
    assert lever > 0.5
    e = plant.joint_offsets[0]
    assert np.linalg.norm(tool_believed - tool_true) == pytest.approx(lever * abs(e), rel=1e-3)


def test_a_tool_offset_moves_the_true_tool_by_it_in_the_tool_frame(mabi):
    model = CalibrationModel(tool_position_m=0.003, tool_rotation_rad=0.01)
    sample = CalibrationSample(model, mabi.n_arm, np.random.default_rng(1))
    truth = TrueKinematics(mabi, sample)
    q = mabi.initial_configuration()
    nominal, true = mabi.end_effector_placement(q), truth.end_effector_placement(q)
    np.testing.assert_allclose(true.translation - nominal.translation,
                               nominal.rotation @ sample.tool[:3], atol=1e-12)
    np.testing.assert_allclose(pin.log3(nominal.rotation.T @ true.rotation), sample.tool[3:], atol=1e-12)


def test_calibration_samples_have_the_stated_spread():
    model = CalibrationModel(joint_offset_rad=0.001, link_length_m=0.0005, tool_position_m=0.002)
    offsets = np.array([CalibrationSample(model, 6, np.random.default_rng(s)).joint_offsets
                        for s in range(400)])
    assert offsets.std() == pytest.approx(0.001, rel=0.05)
    assert abs(offsets.mean()) < 0.0002


# --------------------------------------------------------------------------- compliance
def test_a_joint_spring_deflects_the_link_by_the_potential_energys_slope_over_k(mabi):
    """g(q) = dU/dq (U the potential energy, pinocchio's, by central differences): the link
    sits g / k behind the motor, joint by joint."""
    k = np.array([4e4, 4e4, 2.5e4, 1e4, 1e4, 1e4])
    plant = _plant(mabi, HardwareProfile(compliance=ComplianceModel(stiffness_nm_per_rad=tuple(k))))
    q_motor = mabi.initial_configuration()
    q_motor[7:] = [0.2, -2.16, -2.02, 0.1, 1.04, 0.0]
    q_links = plant.reset(q_motor)
    model, data = mabi.model, mabi.model.createData()
    h = 1e-6
    slope = []
    for j in range(mabi.n_arm):
        up, down = q_motor.copy(), q_motor.copy()
        up[7 + j] += h
        down[7 + j] -= h
        slope.append((pin.computePotentialEnergy(model, data, up)
                      - pin.computePotentialEnergy(model, data, down)) / (2 * h))
    np.testing.assert_allclose(q_motor[7:] - q_links[7:], np.array(slope) / k, rtol=1e-5, atol=1e-10)
    # the shoulder holds the arm out: a deflection of the order of a milliradian
    assert 1e-4 < abs(q_motor[8] - q_links[8]) < 1e-2
    # the MPC's encoders read the motors
    np.testing.assert_allclose(plant.measured_state()[7:], q_motor[7:], atol=1e-15)


def test_stiffness_count_must_match_the_arm():
    with pytest.raises(Exception, match="3 values for 6 arm joints"):
        ComplianceModel(stiffness_nm_per_rad=(1.0, 2.0, 3.0)).per_joint(6)


# --------------------------------------------------------------------------- base
def test_wheel_radius_track_and_slip_errors_scale_the_base_motion(mabi):
    profile = HardwareProfile(base=BaseDriveModel(wheel_radius_error=0.01, track_width_error=0.02,
                                                  slip=0.03))
    plant = _plant(mabi, profile, seed=5)
    e_r, e_b = np.random.default_rng([5, 29, SOURCES.index("base")]).normal(0.0, [0.01, 0.02])
    q0 = mabi.initial_configuration()
    plant.reset(q0)
    u = np.zeros(mabi.nu)
    u[0] = 0.2
    plant.command(u)
    plant.advance_to(2_000_000)
    travelled = np.linalg.norm(plant.true_state()[:2] - q0[:2])
    assert travelled == pytest.approx(0.4 * (1 + e_r) * (1 - 0.03), rel=1e-9)
    u[:] = 0.0
    u[1] = 0.3
    plant.reset(q0)
    plant.command(u)
    plant.advance_to(1_000_000)
    yaw = math.atan2(base_rotation(plant.true_state())[1, 0], base_rotation(plant.true_state())[0, 0])
    assert yaw == pytest.approx(0.3 * (1 + e_r) * (1 - 0.03) / (1 + e_b), rel=1e-9)


# --------------------------------------------------------------------------- localisation
def _drive(estimator: StateEstimator, distance: float, steps: int = 2000):
    x = np.zeros(13)
    x[6] = 1.0
    for i in range(steps + 1):
        x[0] = distance * i / steps
        estimator.observe(x)
    return x, estimator.estimate()


@pytest.mark.parametrize("distance", [0.5, 2.0])
def test_the_cameras_height_and_heading_drift_grow_with_the_distance_travelled(distance):
    profile = LocalisationModel(vertical_drift_per_distance=0.01, heading_drift_deg_per_m=0.5)
    estimator = StateEstimator(profile.noise_profile("t"), 7, 1e-3, 6)
    x, estimate = _drive(estimator, distance)
    assert estimate[2] - x[2] == pytest.approx(estimator.vertical * distance, rel=1e-9)
    R = base_rotation(estimate)
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(estimator.yaw * distance, rel=1e-9)
    rates = np.array([StateEstimator(profile.noise_profile("t"), s, 1e-3, 6).vertical
                      for s in range(2000)])
    assert rates.std() == pytest.approx(0.01, rel=0.05)


def test_the_camera_holds_its_frame_between_frames():
    profile = NoiseProfile(position_noise_m=0.001, rate_hz=200.0)
    estimator = StateEstimator(profile, 0, 1e-3, 6)
    x = np.zeros(13)
    x[6] = 1.0
    frames = []
    for step in range(20):
        estimator.observe(x)
        frames.append(estimator.estimate()[:3].copy())
    changes = [i for i in range(1, 20) if not np.array_equal(frames[i], frames[i - 1])]
    assert changes == [5, 10, 15]


def test_encoders_read_whole_counts(mabi):
    plant = _plant(mabi, HardwareProfile(encoders=EncoderModel(bits=12)))
    plant.reset(mabi.initial_configuration())
    counts = plant.measured_state()[7:] / (2 * math.pi / 4096)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    truth = plant.true_state()[7:]
    assert np.max(np.abs(plant.measured_state()[7:] - truth)) <= math.pi / 4096 + 1e-15


# --------------------------------------------------------------------------- the profile
def test_the_bundled_profile_gives_every_source_and_the_sources_are_independent(mabi):
    profile = load_hardware_profile(mabi.spec_path.parent / "hardware.yaml")
    assert profile.sources == SOURCES
    alone = HardwarePlant(KinematicPlant(mabi, 1000), mabi, profile.only(["calibration"]), 4)
    together = HardwarePlant(KinematicPlant(mabi, 1000), mabi, profile, 4)
    np.testing.assert_array_equal(alone.joint_offsets, together.joint_offsets)


# --------------------------------------------------------------------------- the budget
def test_budget_shares_and_the_root_sum_square_follow_their_definitions():
    cases = budget_cases(("servo", "localisation", "base"))
    assert [c.name for c in cases] == ["ideal", "only servo", "only base", "only localisation",
                                       "all", "without servo", "without base", "without localisation"]
    assert [c.name for c in budget_cases(("servo", "base"))] == ["ideal", "only servo", "only base", "all"]
    mu = {"ideal": 0.003, "only servo": 0.004, "only localisation": 0.008, "only base": 0.003,
          "all": 0.0087, "without servo": 0.0085, "without localisation": 0.0041,
          "without base": 0.0087}
    points = [SweepPoint(i, f"c.p{i:04d}", {}, {}, None) for i in range(len(cases))]
    rows = [{"config": p.name, "trajectory": "t", "status": "ok", "mu_pos_m": mu[c.name] + d,
             "mu_rot_deg": 10 * mu[c.name]} for c, p in zip(cases, points) for d in (-1e-4, 1e-4)]
    frame, shares = budget_tables(cases, points, pd.DataFrame(rows))
    assert len(frame) == 8
    assert frame.set_index("case").loc["only servo", "mu_pos_m"] == pytest.approx(0.004)
    shares = shares.set_index("source")
    c_servo, c_loc = 0.004 ** 2 - 0.003 ** 2, 0.008 ** 2 - 0.003 ** 2  # base: 0
    assert shares.loc["servo", "share_pos"] == pytest.approx(c_servo / (c_servo + c_loc))
    assert shares.loc["localisation", "rss_pos_m"] == pytest.approx(math.sqrt(0.003 ** 2 + c_servo + c_loc))
    assert shares.loc["servo", "removal_gain_pos_m"] == pytest.approx(0.0087 - 0.0085)
    assert top_sources(shares.reset_index(), n=1)[0][0] == "localisation"


def _hardware_config(tmp_path, **hardware):
    data = dict(TINY, name="tiny_hw", trajectories=TINY["trajectories"][:1],
                hardware={"profile": "robot", **hardware})
    return _write(tmp_path, data)


def test_budget_runs_every_case_and_writes_its_report(tmp_path):
    path = _hardware_config(tmp_path, sources=["compliance", "localisation"])
    out = tmp_path / "budget"
    run = _cli("budget", path, "--sim", "kinematic", "--out", out, "--workers", "2")
    assert run.returncode == 0, run.stderr
    table = pd.read_csv(out / "budget.csv")
    assert list(table["case"]) == ["ideal", "only compliance", "only localisation", "all"]
    assert (table["not_ok"] == 0).all()
    ideal = table.set_index("case").loc["ideal", "mu_pos_m"]
    assert table.set_index("case").loc["only localisation", "mu_pos_m"] > ideal
    shares = pd.read_csv(out / "shares.csv")
    assert set(shares["source"]) == {"compliance", "localisation"}
    # with two sources "all but one" is the other alone: its removal gain from that case
    loc = shares.set_index("source").loc["localisation"]
    only_compliance = table.set_index("case").loc["only compliance", "mu_pos_m"]
    assert loc["removal_gain_pos_m"] == pytest.approx(loc["all_pos_m"] - only_compliance)
    assert shares["share_pos"].sum() == pytest.approx(1.0)
    assert (out / "plots" / "budget.png").stat().st_size > 10_000
    report = (out / "budget.md").read_text()
    assert "Largest sources of the position error" in report and "RSS check" in report


def test_budget_refuses_a_config_without_sources(tmp_path):
    path = _write(tmp_path, dict(TINY, name="tiny_plain"))
    run = _cli("budget", path, "--sim", "kinematic", "--out", tmp_path / "b")
    assert run.returncode == 2
    assert "hardware" in run.stderr and "needs a hardware: section" in run.stderr
    assert not (tmp_path / "b" / "trials.jsonl").exists()


@pytest.mark.parametrize("hardware, words", [
    ({"profile": "missing.yaml"}, ["hardware.profile", "missing.yaml"]),
    ({"profile": None, "sources": ["servo"]}, ["hardware.sources", "servo: not in the profile"]),
    ({"compliance": {"stiffness_nm_per_rad": [1.0, 2.0]}}, ["stiffness_nm_per_rad", "2 values for 6"]),
    ({"servo": {"bandwidth_hz": -1}}, ["hardware.servo.bandwidth_hz", "greater than or equal"]),
])
def test_bad_hardware_sections_are_refused_at_their_field(tmp_path, hardware, words):
    data = dict(TINY, name="tiny_bad_hw", hardware=hardware)
    path = _write(tmp_path, data)
    run = _cli("validate", path)
    assert run.returncode == 2, run.stdout
    for word in words:
        assert word in run.stderr, run.stderr
    assert f"{path}:" in run.stderr


def test_a_config_may_override_one_field_of_the_profile(mabi, tmp_path):
    from wbmpc.evaluation.builders import resolve_hardware
    from wbmpc.evaluation.yaml_loader import load_config

    path = _hardware_config(tmp_path, servo={"bandwidth_hz": 2.0})
    profile = resolve_hardware(load_config(path), mabi)
    bundled = yaml.safe_load((mabi.spec_path.parent / "hardware.yaml").read_text())
    assert profile.servo.bandwidth_hz == 2.0
    assert profile.servo.dead_time_s == bundled["servo"]["dead_time_s"]
    assert profile.sources == SOURCES


def test_every_source_off_is_the_ideal_plant_bit_for_bit(tmp_path):
    """In PyBullet (same physics step), hardware with no source and the ideal estimator give
    the same trial."""
    from wbmpc.evaluation.trial import run_trial
    from wbmpc.evaluation.yaml_loader import load_config

    plain = load_config(_write(tmp_path, dict(TINY, name="tiny_ideal",
                                              simulation={"engine": "pybullet", "noise": "ideal",
                                                          "settle_time": 0.2}), "plain.yaml"))
    off = plain.model_copy(update={"hardware": plain.model_validate(
        dict(plain.model_dump(), hardware={"profile": "robot", "sources": []})).hardware})
    a = run_trial(plain, plain.trajectories[0], "riccati", sim="pybullet")
    b = run_trial(off, off.trajectories[0], "riccati", sim="pybullet")
    np.testing.assert_array_equal(a.position_errors, b.position_errors)
    np.testing.assert_array_equal(a.rotation_errors, b.rotation_errors)


def test_budget_tables_of_no_trials_are_empty_tables():
    cases = budget_cases(("servo",))
    points = [SweepPoint(i, f"c.p{i:04d}", {}, {}, None) for i in range(len(cases))]
    frame, shares = budget_tables(cases, points, pd.DataFrame())
    assert len(frame) == 0 and "mu_pos_m" in frame and len(shares) == 0 and "share_pos" in shares


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_the_engines_motor_torques_at_rest_are_the_gravity_torques(mabi, engine):
    """Compliance in a physics plant deflects by the engine's motor torque: held still, that is
    the torque that carries the arm, pinocchio's g(q) (to the engines' contact and castor
    forces: 5 % of the shoulder's)."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
        from wbmpc.sim.mujoco_plant import MuJoCoPlant as Engine
    else:
        from wbmpc.sim.pybullet_plant import PyBulletPlant as Engine
    k = 4e4
    inner = Engine(mabi, arm_effort_scale=2.0, settle_time=1.0)
    plant = HardwarePlant(inner, mabi, HardwareProfile(
        compliance=ComplianceModel(stiffness_nm_per_rad=(k,))), 0)
    try:
        q = mabi.initial_configuration()
        q[7:] = [0.0, -2.16, -2.02, 0.0, 1.04, 0.0]
        links = plant.reset(q)
        plant.command(np.zeros(mabi.nu))
        plant.advance_to(200_000)
        motors = inner.true_state()
        gravity = plant.gravity_torques(motors)
        torques = inner.arm_torques()
        assert abs(gravity[1]) > 50.0  # the shoulder carries the arm
        np.testing.assert_allclose(torques, gravity, atol=0.05 * abs(gravity[1]))
        links = plant.true_state()
        np.testing.assert_allclose(motors[7:] - links[7:], torques / k, rtol=1e-12, atol=1e-15)
    finally:
        plant.close()


def test_a_trial_is_keyed_by_its_hardware_profiles_content(tmp_path):
    """Editing the profile file invalidates the recorded trials (--resume reruns them)."""
    from wbmpc.evaluation.trial_tasks import trial_hash
    from wbmpc.evaluation.yaml_loader import load_config
    from wbmpc.resources import robots_dir

    profile = tmp_path / "hw.yaml"
    profile.write_text((robots_dir() / "mabi_mobile" / "hardware.yaml").read_text())
    config = load_config(_hardware_config(tmp_path, profile="hw.yaml"))
    before = trial_hash(config, config.trajectories[0].name)
    assert trial_hash(config, config.trajectories[0].name) == before
    profile.write_text(profile.read_text().replace("bandwidth_hz: 5.0", "bandwidth_hz: 4.0", 1))
    assert trial_hash(config, config.trajectories[0].name) != before
