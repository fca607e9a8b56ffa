"""PyBullet plant, state estimation, coal validation: cross-checks and closed-loop behaviour."""

import numpy as np
import pinocchio as pin
import pybullet
import pytest
import yaml
from click.testing import CliRunner
from scipy.spatial import cKDTree

from wbmpc.cli import main
from wbmpc.model.self_distances import SelfDistances
from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.sim.estimator import PROFILES, NoiseProfile, StateEstimator
from wbmpc.sim.pybullet_plant import PyBulletPlant
from wbmpc.evaluation.trial import run_trial

from helpers import random_configuration


@pytest.fixture(scope="module")
def plant(mabi):
    p = PyBulletPlant(mabi)
    yield p
    p.close()


@pytest.fixture(scope="module")
def checker(mabi):
    return SelfDistances(mabi)


def _configurations(mabi, n=8, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = random_configuration(mabi, rng)
        q[:3] = rng.uniform(-1, 1, 3)
        out.append(q)
    return out


def _full_kinematics(mabi, q):
    """Every link frame of the MPC's model (castors and wheels locked at 0) at q."""
    model, data = mabi.model, mabi.model.createData()
    pin.framesForwardKinematics(model, data, q)
    return {f.name: data.oMf[i] for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}


def test_pinocchio_and_pybullet_agree_on_every_link_pose(mabi, plant):
    for q in _configurations(mabi):
        plant.place(q)
        frames = _full_kinematics(mabi, q)
        links = [name for name in plant.link_index if name in frames]
        assert len(links) >= 15  # base, wheels, castors, arm links, tool
        for name in links:
            position, quaternion = plant.link_pose(name)
            expected = frames[name]
            np.testing.assert_allclose(position, expected.translation, atol=1e-6, err_msg=name)
            R = pin.Quaternion(quaternion[3], *quaternion[:3]).toRotationMatrix()
            assert np.linalg.norm(pin.log3(expected.rotation.T @ R)) < 1e-6, name
        np.testing.assert_allclose(plant.true_state(), q, atol=1e-7)


def _surface_points(checker, index, n=600):
    """Dense samples of a cylinder's surface (side and caps) in the world."""
    obj = checker.geom.geometryObjects[index]
    M = checker.geom_data.oMg[index]
    g = obj.geometry
    r, h = g.radius, 2 * g.halfLength
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    T, Z = np.meshgrid(th, np.linspace(-h / 2, h / 2, n // 3))
    side = np.stack([r * np.cos(T), r * np.sin(T), Z], -1).reshape(-1, 3)
    T2, RR = np.meshgrid(th, np.linspace(0, r, n // 6))
    caps = [np.stack([RR * np.cos(T2), RR * np.sin(T2), np.full_like(RR, s * h / 2)], -1).reshape(-1, 3)
            for s in (-1, 1)]
    return np.vstack([side] + caps) @ M.rotation.T + M.translation


def test_coal_and_pybullet_agree_on_distances(mabi, plant, checker):
    """coal and PyBullet's closest points on every checked link pair, several configurations.

    PyBullet's GJK on (implicit) cylinders reads 0.4-1 mm long here (median 0.36 mm over
    1500 pairs), so the pairs agree to 1.5e-3 m; coal itself is held to 2e-5 m against an
    exact sampled-surface oracle in the next test.
    """
    differences = []
    for q in _configurations(mabi, n=6, seed=1):
        plant.place(q)
        for (a, b), d in checker.link_distances(q).items():
            points = pybullet.getClosestPoints(plant.body, plant.body, 3.0, plant.link_index[a],
                                               plant.link_index[b], physicsClientId=plant.client)
            assert points, (a, b)
            differences.append(min(p[8] for p in points) - d)
    differences = np.array(differences)
    assert len(differences) >= 300
    assert np.abs(differences).max() < 1.5e-3
    assert np.median(np.abs(differences)) < 5e-4
    assert (np.abs(differences) < 1e-4).mean() > 0.1  # axis-aligned cases agree to 1e-4


def test_arm_base_clearance_is_the_minimum_over_the_arm_base_pairs(mabi, checker):
    model = checker.model
    # coal's GJK warm-starts from the previous query: repeated queries differ by ~1e-7 m
    on_base = {f.name for f in model.frames if f.parentJoint == 1}  # the free-flyer's body
    assert {"base_link", "LEFT_WHEEL", "CASTOR_FL", "arm_base"} <= on_base
    frame = {o.name: model.frames[o.parentFrame].name for o in checker.geom.geometryObjects}
    for a, b in checker.pairs:  # the arm-base flag agrees with the links' bodies
        assert checker.arm_base[checker.pairs.index((a, b))] == \
            ((frame[a] in on_base) != (frame[b] in on_base))
    for q in _configurations(mabi, n=4, seed=3):
        distances = checker.distances(q)
        arm_base, arm_arm = distances[checker.arm_base], distances[~checker.arm_base]
        assert len(arm_base) and len(arm_arm)  # both groups are checked
        closest = checker.clearances(q)
        assert closest.overall == pytest.approx(checker.clearance(q), abs=1e-6)
        assert closest.arm_base == pytest.approx(arm_base.min(), abs=1e-6)
        assert closest.arm_arm == pytest.approx(arm_arm.min(), abs=1e-6)
        pair = dict(zip(map(" / ".join, checker.pairs), distances))
        assert pair[closest.arm_base_pair] == pytest.approx(closest.arm_base, abs=1e-6)
        assert pair[closest.arm_arm_pair] == pytest.approx(closest.arm_arm, abs=1e-6)
        # the per-link minimum includes the invariant pairs, at their constant distance
        assert min(checker.link_distances(q).values()) == pytest.approx(
            min(distances.min(), *checker.invariant_pairs.values()), abs=1e-6)


def test_pairs_no_joint_moves_are_left_out_and_the_clearances_vary(mabi, checker):
    """The shoulder cylinder spins about its own axis above the base box: that pair is 0.104 m
    apart at every configuration and was every row's arm-base clearance. It is invariant now
    (not queried), and both clearances change with the configuration."""
    assert ("base_link_0", "SHOULDER_0") in checker.invariant_pairs
    # from the robot description: the shoulder cylinder (0.31 m long, centred 0.03 m below
    # SHOULDER, which is 0.189 m above the arm mount, 0.4 m above base_link) ends at
    # 0.4 + 0.189 - 0.03 - 0.155 = 0.404 m, 0.104 m above the base box's top at 0.3 m
    assert checker.invariant_pairs[("base_link_0", "SHOULDER_0")] == pytest.approx(0.104, abs=1e-4)
    assert ("FOREARM_1", "WRIST_2_0") in checker.invariant_pairs  # the wrist spins in the forearm
    assert not set(checker.invariant_pairs) & set(checker.pairs)
    assert len(checker.pairs) + len(checker.invariant_pairs) + len(checker.excluded) == 84
    rng = np.random.default_rng(7)
    # every remaining pair changes with some joint (seen on configurations of another seed)
    q = mabi.initial_configuration()
    samples = []
    for _ in range(40):
        q[7:] = rng.uniform(np.maximum(mabi.arm_q_lower, -np.pi), np.minimum(mabi.arm_q_upper, np.pi))
        samples.append(checker.distances(q))
    variation = np.ptp(np.array(samples), axis=0)
    assert variation.min() > 1e-5
    closest = [checker.clearances(q) for q in _configurations(mabi, n=10, seed=5)]
    assert np.ptp([c.arm_base for c in closest]) > 0.01
    assert np.ptp([c.arm_arm for c in closest]) > 0.01


def test_coal_cylinder_distances_match_a_sampled_surface_oracle(mabi, checker):
    """Cylinder-cylinder pairs, where PyBullet's GJK is off by up to ~1 mm: coal against
    brute-force distances between densely sampled surfaces."""
    q = mabi.initial_configuration()
    q[7:] = [0.5, -1.2, -1.0, 0.3, -1.0, 0.2]
    distances = dict(zip(checker.pairs, checker.distances(q)))
    names = {o.name: i for i, o in enumerate(checker.geom.geometryObjects)}
    for a, b in [("FOREARM_0", "WRIST_2_0"), ("ELBOW_0", "WRIST_1_0"), ("ARM_2", "WRIST_2_0")]:
        d = distances.get((a, b), distances.get((b, a)))
        # points farther than d + 1 mm are pruned (the KD-tree query of all of them takes 20 s)
        sampled, _ = cKDTree(_surface_points(checker, names[b])).query(
            _surface_points(checker, names[a]), distance_upper_bound=d + 1e-3)
        assert abs(sampled.min() - d) < 2e-5, (a, b)


def _standing_plant(mabi, settle_steps):
    """A fresh plant, the robot on its wheels (base frame 5 cm up), settled at rest."""
    p = PyBulletPlant(mabi)
    q = mabi.initial_configuration()
    q[2] = 0.05
    p.place(q)
    p.command(np.zeros(mabi.nu))
    for _ in range(settle_steps):
        p.step()
    return p


def test_suspension_pitches_the_base_as_the_arm_moves(mabi):
    p = _standing_plant(mabi, 1500)
    try:
        pitch0 = _pitch(p.true_state())
        u = np.zeros(mabi.nu)
        u[3] = 0.4  # lift the upper arm (SH_FLE) for 2 s
        p.command(u)
        for _ in range(2000):
            p.step()
        p.command(np.zeros(mabi.nu))
        for _ in range(1000):
            p.step()
        pitch1 = _pitch(p.true_state())
        assert pitch0 > 0.2  # the folded arm loads the front castors
        assert abs(pitch1 - pitch0) > 0.3  # the centre of mass moved back: the base pitches
        assert abs(pitch1 - pitch0) < 5.0
    finally:
        p.close()


def _pitch(q):
    return float(np.rad2deg(pin.rpy.matrixToRpy(pin.Quaternion(q[6], *q[3:6]).toRotationMatrix())[1]))


def test_ideal_estimator_is_exact_and_default_noise_has_its_magnitudes(mabi):
    x = mabi.initial_configuration()
    ideal = StateEstimator(PROFILES["ideal"], 0, 1e-3, 6)
    ideal.observe(x)
    np.testing.assert_allclose(ideal.estimate(), x, atol=1e-15)

    profile = NoiseProfile(position_noise_m=0.002, joint_noise_rad=1e-4, latency_s=0.005)
    est = StateEstimator(profile, 1, 1e-3, 6)
    states = []
    for k in range(3000):
        xk = x.copy()
        xk[0] = 1e-3 * k  # moving 1 mm per step
        states.append(xk)
        est.observe(xk)
        if k >= 10:
            e = est.estimate()
            delayed = states[k - 5]  # 5 ms latency at 1 kHz
            assert abs(e[0] - delayed[0]) < 0.012
    samples = np.array([est.estimate() - states[-6] for _ in range(4000)])
    assert np.std(samples[:, 0]) == pytest.approx(0.002, rel=0.1)
    assert np.std(samples[:, 7]) == pytest.approx(1e-4, rel=0.1)

    drift = StateEstimator(NoiseProfile(drift_per_distance=0.01), 3, 1e-3, 6)
    drift.observe(x)
    far = x.copy()
    far[0] = 2.0
    drift.observe(far)
    error = drift.estimate()[0] - 2.0
    assert error == pytest.approx(2.0 * (drift.scale - 1.0))  # proportional to the distance


def test_the_estimators_noise_is_numpys_normal_stream_bit_for_bit():
    """The estimator draws its noise from standard normals drawn ahead in blocks; the values
    are those of ``rng.normal(0, scale, n)`` call after call, across block boundaries."""
    profile = PROFILES["default"]
    est = StateEstimator(profile, 7, 1e-3, 6)
    reference = np.random.default_rng(7)
    reference.normal(0.0, profile.drift_per_distance)  # the drift's scale and heading
    reference.normal(0.0, profile.drift_yaw_rad)
    rng = np.random.default_rng(0)
    for _ in range(6000):  # some 16000 values: four blocks
        n, scale = int(rng.integers(1, 7)), float(rng.uniform(1e-5, 1.0))
        assert est._draw(scale, n) == reference.normal(0.0, scale, n).tolist()


SHORT_PB = {
    "name": "short_pybullet", "mpc": {"terminal_weight": 50.0}, "recording": {"poses": 40},
    "simulation": {"engine": "pybullet", "noise": "ideal", "settle_time": 0.5},
    "trajectories": [{"name": "stroke", "approach_time": 1.5, "settle_time": 0.8, "tail_time": 0.2,
                      "line": {"start": [0.0, 0.03, 0.0], "end": [0.0, -0.03, 0.0],
                               "speed": 0.03, "ramp_time": 1.0}}],
}


@pytest.fixture(scope="module")
def short_trials(mabi):
    cfg = ExperimentConfig.model_validate(SHORT_PB)
    noisy = ExperimentConfig.model_validate({**SHORT_PB, "simulation": {**SHORT_PB["simulation"], "noise": "default"}})
    delayed = ExperimentConfig.model_validate(
        {**SHORT_PB, "simulation": {**SHORT_PB["simulation"], "apply_after_compute": True}})
    return {
        "ideal": run_trial(cfg, cfg.trajectories[0], "riccati", robot=mabi),
        "kinematic": run_trial(cfg, cfg.trajectories[0], "riccati", robot=mabi, sim="kinematic"),
        "default_0": run_trial(noisy, noisy.trajectories[0], "riccati", robot=mabi, seed=0),
        "default_0_again": run_trial(noisy, noisy.trajectories[0], "riccati", robot=mabi, seed=0),
        "default_1": run_trial(noisy, noisy.trajectories[0], "riccati", robot=mabi, seed=1),
        "delayed": run_trial(delayed, delayed.trajectories[0], "riccati", robot=mabi),
    }


def test_pybullet_closed_loop_tracks_and_validates(short_trials):
    trial = short_trials["ideal"]
    assert trial.status == "ok" and trial.qp_failures == 0
    # this short stroke's own lag (its run-up is brief) is in the kinematic plant too: the
    # physics (suspension, wheels, velocity servos) adds less than a millimetre to it
    exact = short_trials["kinematic"].position_errors.mean()
    assert trial.position_errors.mean() < exact + 1e-3
    assert trial.position_errors.mean() < 4e-3
    m = trial.extra_metrics
    assert m["collision_steps"] == 0 and m["min_clearance_m"] > 0
    assert m["max_joint_limit_violation_rad"] == 0.0
    assert m["max_base_pitch_deg"] > 0.1  # the base does pitch on its suspension
    assert m["mu_pos_est_m"] == pytest.approx(trial.position_errors.mean())  # ideal estimate
    assert m["realtime_factor"] > 0


def test_pybullet_trials_are_deterministic_per_seed(short_trials):
    a, b, c = short_trials["default_0"], short_trials["default_0_again"], short_trials["default_1"]
    np.testing.assert_array_equal(a.position_errors, b.position_errors)
    np.testing.assert_array_equal(a.ee_positions, b.ee_positions)
    assert a.extra_metrics["mu_pos_est_m"] == b.extra_metrics["mu_pos_est_m"]
    assert not np.array_equal(a.position_errors, c.position_errors)  # another seed, other noise
    # the estimate is noisier than the truth it is built from
    assert a.extra_metrics["mu_pos_est_m"] > a.position_errors.mean()


def test_plans_applied_after_their_compute_time(short_trials):
    """apply_after_compute: each plan waits for its measured solve (>= 1 physics step here),
    so the closed loop differs from the immediate one, and still tracks."""
    now, later = short_trials["ideal"], short_trials["delayed"]
    assert later.status == "ok"
    assert not np.array_equal(now.position_errors, later.position_errors)
    assert later.position_errors.mean() < now.position_errors.mean() + 1e-3


OVER_BASE = {
    "name": "over_base", "mpc": {"terminal_weight": 50.0}, "recording": {"poses": 50},
    "self_collision": None,  # the paper's cost set: the base-collision cost alone
    # the base held in place (heavy base input weights): the arm has to do it alone
    "weights": {"input": [1e4, 1e4, 1, 1, 1, 1, 1, 1]},
    "trajectories": [{"name": "over", "approach_time": 0.0, "settle_time": 0.2, "tail_time": 0.5,
                      "waypoints": [{"time": 0.0, "position": [0, 0, 0]},
                                    {"time": 4.0, "position": [-0.15, 0.04, -1.0]},
                                    {"time": 6.0, "position": [-0.15, 0.04, -1.0]}]}],
}


def test_base_collision_cost_keeps_the_arm_off_the_base(tmp_path):
    """A reference that dives down the base's front face (the end effector to 7 mm above the
    ground at x = 0.4 m, the base held still): without the cost the wrists and forearm hit the
    base (coal: -4 cm, status collision, exit 3, flagged in the report); at the paper's weight
    (1e-3) with the base-collision cost's own delta of 1e-4 (the authors' value for base
    avoidance, the default) the arm stays clear (1.4 mm here). With the joint limits' delta =
    0.1 the same weight still lets the arm 2 cm into the base -- unless the self-collision
    term (on by default) guards the arm's links against the base's."""
    off = dict(OVER_BASE, weights={**OVER_BASE["weights"], "base_collision": 0.0})
    on = dict(OVER_BASE, weights={**OVER_BASE["weights"], "base_collision": 1e-3},
              base_collision={"delta": 1e-4})
    shared_delta = ExperimentConfig.model_validate(dict(on, base_collision={"delta": 0.1}))
    assert ExperimentConfig.model_validate(dict(on, base_collision={})).base_collision.delta == 1e-4
    loose = run_trial(shared_delta, shared_delta.trajectories[0], "riccati")
    assert loose.status == "collision" and loose.extra_metrics["min_arm_base_clearance_m"] < -0.01
    data = dict(on, base_collision={"delta": 0.1})
    data.pop("self_collision")
    guarded = ExperimentConfig.model_validate(data)
    assert guarded.self_collision is not None
    kept = run_trial(guarded, guarded.trajectories[0], "riccati")
    assert kept.status == "ok" and kept.extra_metrics["min_arm_base_clearance_m"] > 0
    for data, name in ((off, "off.yaml"), (on, "on.yaml")):
        (tmp_path / name).write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(main, ["evaluate", str(tmp_path / "off.yaml"), "--out",
                                       str(tmp_path / "off"), "--no-plots"])
    assert result.exit_code == 3, result.output
    import pandas as pd
    row = pd.read_csv(tmp_path / "off" / "table1.csv").iloc[0]
    assert row["status"] == "collision" and row["collision_steps"] > 0 and row["min_clearance_m"] < 0
    assert row["min_arm_base_clearance_m"] == row["min_clearance_m"] < -0.02  # with the base
    assert "**collision**" in (tmp_path / "off" / "report.md").read_text()

    result = CliRunner().invoke(main, ["evaluate", str(tmp_path / "on.yaml"), "--out",
                                       str(tmp_path / "on"), "--no-plots"])
    assert result.exit_code == 0, result.output
    row = pd.read_csv(tmp_path / "on" / "table1.csv").iloc[0]
    assert row["status"] == "ok" and row["collision_steps"] == 0 and row["min_clearance_m"] > 0
    assert row["min_arm_base_clearance_m"] > 0


def test_gui_is_refused_without_a_display(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(SHORT_PB))
    result = CliRunner().invoke(main, ["evaluate", str(tmp_path / "c.yaml"), "--gui", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "--gui: no display" in result.output


def test_pybullets_own_prints_do_not_reach_the_console(tmp_path):
    """Its build time (stderr, when the module loads) and "No inertial data for link" (stdout,
    per link while a URDF loads) stay out of the tool's output; the tool's own lines remain."""
    import subprocess
    import sys
    from pathlib import Path

    from wbmpc.resources import configs_dir
    root = Path(__file__).resolve().parent.parent
    result = subprocess.run([sys.executable, "-m", "wbmpc.cli", "validate",
                             str(configs_dir() / "obstacles.yaml")],
                            capture_output=True, text=True, cwd=root)
    assert result.returncode == 0, result.stderr
    assert "ok (obstacles" in result.stdout
    for noise in ("pybullet build time", "b3Warning", "No inertial data"):
        assert noise not in result.stdout + result.stderr
    verbose = subprocess.run([sys.executable, "-m", "wbmpc.cli", "--verbose", "validate",
                              str(configs_dir() / "obstacles.yaml")],
                             capture_output=True, text=True, cwd=root)
    assert verbose.returncode == 0 and "ok (obstacles" in verbose.stdout
    assert "pybullet build time" in verbose.stdout + verbose.stderr  # --verbose shows it
