"""The tasks users write: goals, smooth waypoint paths, paths from files, and their metrics."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
import yaml
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from wbmpc.cli import main
from wbmpc.evaluation import ExperimentConfig, load_config
from wbmpc.evaluation.baseline import diff_tables
from wbmpc.evaluation.builders import build_reference, build_robot
from wbmpc.evaluation.statistics import goal_metrics, quaternion_component_error
from wbmpc.evaluation.trial import run_trial
from wbmpc.resources import configs_dir
from wbmpc.tasks import GoalSegment, PathFileError, SplineSegment, read_poses

GOAL_CONFIGS = configs_dir()


# ------------------------------------------------------------------ smooth waypoints
def _four_poses():
    """Four poses on the wall in front of the robot (relative frame): an arc 0.9 m long in 15 s,
    the tool turning 8 deg about its axis and back."""
    times = np.array([0.0, 5.0, 10.0, 15.0])
    positions = np.array([[0, 0, 0], [0, 0.3, 0.1], [0, 0.6, 0.1], [0, 0.9, 0.0]], float)
    rotations = Rotation.from_euler("xyz", [[0, 0, 0], [0, 0, 8], [0, 0, 8], [0, 0, 0]],
                                    degrees=True)
    return times, positions, rotations


def _zigzag_poses():
    """Four poses with turns at the joins and rotations about every axis."""
    times = np.array([0.0, 3.0, 6.5, 9.0])
    positions = np.array([[0, 0, 0], [0, 0.3, 0.15], [0, 0.65, -0.05], [0, 0.9, 0.2]], float)
    rotations = Rotation.from_euler("xyz", [[0, 0, 0], [10, 0, 25], [-5, 8, -15], [0, -6, 30]],
                                    degrees=True)
    return times, positions, rotations


def test_spline_waypoints_are_c2_in_position_and_rest_at_the_ends():
    """Finite differences across every join: velocity and acceleration are continuous (a
    piecewise-linear path would jump in velocity by its segment speeds), and both ends rest."""
    times, positions, rotations = _four_poses()
    seg = SplineSegment(times, positions, rotations.as_quat())
    h = 1e-4
    for t in times[1:-1]:
        left = seg.positions(np.array([t - 2 * h, t - h, t]))
        right = seg.positions(np.array([t, t + h, t + 2 * h]))
        v_left, v_right = (left[2] - left[1]) / h, (right[1] - right[0]) / h
        a_left = (left[2] - 2 * left[1] + left[0]) / h**2
        a_right = (right[2] - 2 * right[1] + right[0]) / h**2
        np.testing.assert_allclose(v_left, v_right, atol=1e-3)
        np.testing.assert_allclose(a_left, a_right, atol=5e-3)
    ends = seg.positions(np.array([0.0, h, 2 * h, times[-1] - 2 * h, times[-1] - h, times[-1]]))
    assert np.linalg.norm(ends[1] - ends[0]) / h < 1e-3   # zero velocity at the start
    assert np.linalg.norm(ends[5] - ends[4]) / h < 1e-3   # and at the end
    assert np.linalg.norm(ends[2] - 2 * ends[1] + ends[0]) / h**2 < 1e-2  # zero acceleration
    assert np.linalg.norm(ends[5] - 2 * ends[4] + ends[3]) / h**2 < 1e-2
    np.testing.assert_allclose(seg.positions(times), positions, atol=1e-12)


def test_spline_rotation_passes_through_the_waypoints_smoothly():
    times, positions, rotations = _zigzag_poses()
    seg = SplineSegment(times, positions, rotations.as_quat())
    np.testing.assert_allclose(seg.rotations(times), rotations.as_matrix(), atol=1e-10)
    # angular velocity continuous across the joins, zero at the ends
    h = 1e-4
    def omega(t):
        R_a, R_b = seg.rotations(np.array([t, t + h]))
        return pin.log3(R_a.T @ R_b) / h
    for t in times[1:-1]:
        np.testing.assert_allclose(omega(t - h), omega(t), atol=2e-3)
    assert np.linalg.norm(omega(0.0)) < 1e-3 and np.linalg.norm(omega(times[-1] - h)) < 1e-3


def test_spline_unwraps_rotations_beyond_a_half_turn():
    """Three 120 deg steps about z: the interpolated heading turns a full 360 deg (half way at
    180 deg, by symmetry) instead of snapping back at the half turn."""
    quats = Rotation.from_euler("z", [[0], [120], [240], [360]], degrees=True).as_quat()
    seg = SplineSegment([0.0, 1.0, 2.0, 3.0], np.zeros((4, 3)), quats)
    R = seg.rotations(np.linspace(0.0, 3.0, 301))
    yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    assert yaw[-1] - yaw[0] == pytest.approx(2 * np.pi)
    assert yaw[150] - yaw[0] == pytest.approx(np.pi)
    assert np.max(np.abs(np.diff(yaw))) < 0.1  # no snap: at most 0.1 rad per 10 ms


def _waypoint_config(interpolation: str) -> ExperimentConfig:
    times, positions, rotations = _four_poses()
    return ExperimentConfig.model_validate({
        "name": f"four_{interpolation}", "recording": {"poses": 200},
        "mpc": {"terminal_weight": 50.0},
        "trajectories": [{"name": "four", "approach_time": 1.0, "settle_time": 0.5, "tail_time": 0.5,
                          "interpolation": interpolation,
                          "waypoints": [{"time": float(t), "position": p.tolist(),
                                         "quaternion": q.tolist()}
                                        for t, p, q in zip(times, positions, rotations.as_quat())]}]})


def _join_and_mid_errors(config, mabi):
    result = run_trial(config, config.trajectories[0], "riccati", robot=mabi, sim="kinematic")
    assert result.status == "ok"
    reference = build_reference(config.trajectories[0], mabi, mabi.initial_configuration())
    t_a = reference.recorded_interval[0]
    times, _, _ = _four_poses()
    rel = result.record_times - t_a
    mid = np.zeros_like(rel, bool)
    for a, b in zip(times[:-1], times[1:]):
        mid |= (rel > a + 0.25 * (b - a)) & (rel < b - 0.25 * (b - a))
    return result.position_errors, result.position_errors[mid].mean()


def test_smooth_waypoints_have_no_error_spike_at_the_joins(mabi):
    """Four poses tracked in closed loop: the largest error (at the joins and the ends
    included) stays within 2x the mean error of the segments' middle halves; the same poses
    joined linearly (velocity steps at every join) break that bound."""
    errors, mid_mean = _join_and_mid_errors(_waypoint_config("smooth"), mabi)
    assert errors.max() <= 2.0 * mid_mean, (errors.max(), mid_mean)
    errors_lin, mid_mean_lin = _join_and_mid_errors(_waypoint_config("linear"), mabi)
    assert errors_lin.max() > 2.0 * mid_mean_lin, (errors_lin.max(), mid_mean_lin)


# ------------------------------------------------------------------ goals
def test_goal_ramp_turns_about_the_given_axis_the_long_way_if_needed():
    R0 = np.eye(3)
    Rg = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    short = GoalSegment(np.zeros(3), R0, np.ones(3), Rg, 4.0, "ramp", 2.0)
    long = GoalSegment(np.zeros(3), R0, np.ones(3), Rg, 4.0, "ramp", 2.0, turn_axis=[0, 0, -1])
    for seg, half_way in ((short, 45.0), (long, -135.0)):
        R_mid = seg.rotations(np.array([1.0]))[0]  # min jerk: half way at half the ramp
        assert np.degrees(np.arctan2(R_mid[1, 0], R_mid[0, 0])) == pytest.approx(half_way, abs=1e-6)
        np.testing.assert_allclose(seg.rotations(np.array([2.0, 3.0])), [Rg, Rg], atol=1e-12)
        np.testing.assert_allclose(seg.positions(np.array([0.0, 1.0, 2.0])),
                                   [[0, 0, 0], [0.5] * 3, [1, 1, 1]], atol=1e-12)
    jump = GoalSegment(np.zeros(3), R0, np.ones(3), Rg, 4.0)
    np.testing.assert_allclose(jump.positions(np.array([0.0])), [[1, 1, 1]])


def test_goal_metrics_on_a_known_motion(mabi):
    """A synthetic recording: the end effector moves 0.3 m along y (overshooting by 2 cm) and
    settles at t = 3 s; base fixed. Every figure is checked against its definition."""
    q0 = mabi.initial_configuration()
    p0 = mabi.end_effector_placement(q0).translation
    R0 = mabi.end_effector_placement(q0).rotation
    times = np.arange(0.0, 5.01, 0.1)
    offsets = np.interp(times, [0, 2.0, 2.5, 3.0, 5.0], [0, 0.32, 0.305, 0.3, 0.3])
    states = []  # the end effector moved by moving the base (a pure translation)
    for dy in offsets:
        q = q0.copy()
        q[1] += dy
        states.append(q)
    goal = GoalSegment(p0, R0, p0 + [0, 0.3, 0], R0, 5.0)
    tol = SimpleNamespace(position_m=0.01, quaternion=0.01)
    m = goal_metrics(mabi, goal, times, np.array(states), 5.0, tol, contact=False)
    assert m["goal_pos_axis_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["goal_quat_comp"] == pytest.approx(0.0, abs=1e-12)
    assert m["goal_overshoot_m"] == pytest.approx(0.02, abs=1e-9)
    # the band |dy - 0.3| <= 0.01 holds for good from the first 0.1 s sample with dy <= 0.31
    # (dy = 0.31 at t = 2.33 s)
    assert m["goal_settle_s"] == pytest.approx(2.4, abs=1e-9)
    assert m["ee_path_m"] == pytest.approx(0.32 + 0.02, abs=1e-9)
    assert m["base_path_m"] == pytest.approx(0.34, abs=1e-9)
    assert m["goal_success"] is True
    assert goal_metrics(mabi, goal, times, np.array(states), 5.0, tol, contact=True)["goal_success"] is False
    far = GoalSegment(p0, R0, p0 + [0, 0.35, 0], R0, 5.0)
    m_far = goal_metrics(mabi, far, times, np.array(states), 5.0, tol, contact=False)
    assert m_far["goal_pos_axis_m"] == pytest.approx(0.05) and m_far["goal_success"] is False
    assert np.isnan(m_far["goal_settle_s"])


def test_quaternion_component_error_is_sign_aligned():
    R = Rotation.from_euler("z", 30, degrees=True)
    q = R.as_quat()
    assert quaternion_component_error(R.as_matrix(), R.as_matrix()) == pytest.approx(0.0, abs=1e-12)
    small = Rotation.from_euler("z", 31, degrees=True)
    expected = np.max(np.abs(small.as_quat() - q))
    assert quaternion_component_error(small.as_matrix(), R.as_matrix()) == pytest.approx(expected)


@pytest.fixture(scope="module")
def ocs2_goal_rows():
    """The OCS2 goal test (configs/goal_ocs2.yaml): MabiMobile in both plants, both solvers,
    and the UR5 (configs/goal_ocs2_ur5.yaml) in the kinematic plant."""
    rows = []
    mabi_cfg = load_config(GOAL_CONFIGS / "goal_ocs2.yaml")
    ur5_cfg = load_config(GOAL_CONFIGS / "goal_ocs2_ur5.yaml")
    for cfg, sims in ((mabi_cfg, ("kinematic", "pybullet")), (ur5_cfg, ("kinematic",))):
        robot = build_robot(cfg)
        for sim in sims:
            for solver in cfg.solvers:
                r = run_trial(cfg, cfg.trajectories[0], solver, robot=robot, sim=sim)
                rows.append((cfg.robot, sim, solver, r))
    return rows


def test_the_ocs2_goal_test_passes_for_every_bundled_robot_plant_and_solver(ocs2_goal_rows):
    """OCS2's tolerance, 1e-2 on every position axis [m] and every quaternion component at
    the 10 s time limit, without contact or a joint past its limit."""
    seen = set()
    for robot, sim, solver, r in ocs2_goal_rows:
        m = r.extra_metrics
        what = f"{robot}/{sim}/{solver}: {m}"
        assert r.status == "ok", what
        assert m["goal_pos_axis_m"] <= 1e-2 and m["goal_quat_comp"] <= 1e-2, what
        assert m["goal_success"] is True, what
        assert m["goal_settle_s"] < 10.0 and m["ee_path_m"] > 0.5 and m["base_path_m"] > 0.1, what
        assert m.get("max_joint_limit_violation_rad", 0.0) <= 1e-3, what
        seen.add((robot, sim))
    assert seen == {("mabi_mobile", "kinematic"), ("mabi_mobile", "pybullet"),
                    ("ur5_diffdrive", "kinematic")}


def test_a_goal_jumped_to_from_a_half_turn_away_falls_short_and_its_gate_fails(tmp_path):
    """The OCS2 goal for the tool tip with the reference jumping to it (no ramp, no turn axis):
    the MPC stalls short of it (0.26 m when measured); the goal_success gate makes that exit 1
    and the report says what was missed."""
    data = yaml.safe_load((GOAL_CONFIGS / "goal_ocs2.yaml").read_text())
    data.pop("end_effector_frame")
    data["solvers"] = ["riccati"]
    goal = data["trajectories"][0]["goal"]
    for key in ("transition", "ramp_time", "turn_axis"):
        goal.pop(key)
    (tmp_path / "jump.yaml").write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(main, ["evaluate", str(tmp_path / "jump.yaml"), "--out",
                                       str(tmp_path / "out"), "--no-plots"])
    assert result.exit_code == 1, result.output
    assert "goal not reached" in result.output
    row = pd.read_csv(tmp_path / "out" / "table1.csv").iloc[0]
    assert not row["goal_success"] and row["goal_pos_axis_m"] > 1e-2
    report = (tmp_path / "out" / "report.md").read_text()
    assert "### Goals: goal_ocs2" in report and "the goal's time limit" in report


def test_a_goal_that_is_no_longer_reached_is_a_regression():
    base = pd.DataFrame([{"config": "g", "trajectory": "t", "solver": "riccati", "seed": 0,
                          "sim": "kinematic", "mu_pos_m": 0.1, "sigma_pos_m": 0.2, "mu_rot_deg": 5.0,
                          "sigma_rot_deg": 9.0, "max_pos_m": 1.0, "status": "ok", "qp_failures": 0,
                          "goal_pos_m": 0.0004, "final_pos_m": 0.0004, "goal_success": True}])
    new = base.copy()
    new.loc[0, "goal_success"] = False
    new.loc[0, "goal_pos_m"] = new.loc[0, "final_pos_m"] = 0.05
    diff = diff_tables(base, new)
    assert diff.failed
    assert any("goal not reached" in line for line in diff.messages())
    assert diff_tables(base, base.copy()).failed is False


# ------------------------------------------------------------------ paths from files
def _write_path_csv(path, n=1000, duration=20.0):
    """A 1,000-pose wave on the wall in front of the robot (relative frame), the tool turning
    slowly about its own z axis."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    y = 0.8 * (3 * s**2 - 2 * s**3)
    z = 0.15 * np.sin(2 * np.pi * s) * np.sin(np.pi * s)
    quats = Rotation.from_euler("z", 20 * np.sin(np.pi * s)[:, None], degrees=True).as_quat()
    rows = ["time,x,y,z,qx,qy,qz,qw"] + [
        ",".join(f"{v:.9g}" for v in (ti, 0.0, yi, zi, *q)) for ti, yi, zi, q in zip(t, y, z, quats)]
    path.write_text("\n".join(rows) + "\n")
    return path


def _path_config(tmp_path, file_name):
    data = {"name": "from_file", "recording": {"poses": 200}, "mpc": {"terminal_weight": 50.0},
            "trajectories": [{"name": "wave", "approach_time": 1.0, "settle_time": 0.5,
                              "tail_time": 0.5, "path": {"file": file_name}}]}
    cfg = tmp_path / "path.yaml"
    cfg.write_text(yaml.safe_dump(data))
    return cfg


def test_a_csv_path_of_1000_poses_evaluates(tmp_path):
    _write_path_csv(tmp_path / "wave.csv")
    cfg = _path_config(tmp_path, "wave.csv")  # relative to the config's folder
    result = CliRunner().invoke(main, ["evaluate", str(cfg), "--out", str(tmp_path / "out"),
                                       "--no-plots"])
    assert result.exit_code == 0, result.output
    row = pd.read_csv(tmp_path / "out" / "table1.csv").iloc[0]
    assert row["status"] == "ok" and row["mu_pos_m"] < 8e-3 and row["max_pos_m"] < 1.5e-2, row
    assert row["mu_rot_deg"] < 1.0, row
    assert "the whole path" in row["scored_window"]


def test_npz_and_csv_give_the_same_poses(tmp_path):
    data = read_poses(_write_path_csv(tmp_path / "wave.csv", n=50))
    np.savez(tmp_path / "wave.npz", time=data.times + 3.0, position=data.positions,
             quaternion=data.quaternions)
    other = read_poses(tmp_path / "wave.npz")
    np.testing.assert_allclose(other.times, data.times, atol=1e-12)  # shifted to start at 0
    np.testing.assert_allclose(other.positions, data.positions)
    np.testing.assert_allclose(other.quaternions, data.quaternions)


GOOD_ROW = "0.5,0.0,0.1,0.0,0.0,0.0,0.0,1.0"
BAD_FILES = {
    # name: (contents after the header, expected row, expected column, words in the message)
    "non_monotone": (["0.0,0,0,0,0,0,0,1", "1.0,0,0.1,0,0,0,0,1", "0.8,0,0.2,0,0,0,0,1"], 4, 1,
                     "does not increase"),
    "non_unit": (["0.0,0,0,0,0,0,0,1", "1.0,0,0.1,0,0,0,0.5,0.5"], 3, 5, "unit quaternion"),
    "nan": (["0.0,0,0,0,0,0,0,1", "1.0,0,nan,0,0,0,0,1"], 3, 3, "must be finite"),
    "too_few": (["0.0,0,0,0,0,0,0,1"], 3, 1, "at least 2 poses"),
    "not_a_number": (["0.0,0,0,0,0,0,0,1", "1.0,0,0.1,zero,0,0,0,1"], 3, 4, "not a number"),
    "short_row": (["0.0,0,0,0,0,0,0,1", "1.0,0,0.1,0,0,0,1"], 3, 1, "expected 8 values"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_a_bad_poses_file_is_exit_2_naming_file_row_and_column(tmp_path, name):
    lines, row, col, words = BAD_FILES[name]
    (tmp_path / f"{name}.csv").write_text("\n".join(["time,x,y,z,qx,qy,qz,qw", *lines]) + "\n")
    cfg = _path_config(tmp_path, f"{name}.csv")
    result = CliRunner().invoke(main, ["evaluate", str(cfg), "--out", str(tmp_path / "out"),
                                       "--no-plots"])
    assert result.exit_code == 2, result.output
    assert f"{name}.csv:{row}:{col}:" in result.output and words in result.output, result.output
    assert "path.yaml:" in result.output and "trajectories[0].path" in result.output  # the field
    assert not (tmp_path / "out" / "table1.csv").exists()
    with pytest.raises(PathFileError):
        read_poses(tmp_path / f"{name}.csv")


def test_a_missing_poses_file_names_the_file(tmp_path):
    cfg = _path_config(tmp_path, "nowhere.csv")
    result = CliRunner().invoke(main, ["validate", str(cfg)])
    assert result.exit_code == 2 and "nowhere.csv" in result.output and "not found" in result.output


# ------------------------------------------------------------------ what is scored
def test_recording_window_path_scores_the_ramps_too(mabi):
    cfg = load_config(configs_dir() / "airbrush.yaml")
    traj = cfg.trajectories[0]
    reference = build_reference(traj, mabi, mabi.initial_configuration())
    t_a, t_b, what = reference.window("scored")
    p_a, p_b, what_path = reference.window("path")
    a_a, a_b, what_all = reference.window("all")
    assert "constant-speed" in what and "ramps" in what_path and what_all == "the whole trajectory"
    assert p_a < t_a and p_b > t_b and a_a <= p_a and a_b >= p_b
    assert t_b - t_a == pytest.approx(1.5 / traj.line.speed)
