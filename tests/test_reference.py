import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wbmpc.evaluation import ExperimentConfig, load_config
from wbmpc.evaluation.builders import build_reference
from wbmpc.resources import default_config_path
from wbmpc.tasks.reference import CircleSegment, LineSegment, Trajectory, WaypointSegment


def test_cruise_line_with_run_up_scores_the_constant_speed_part():
    R = np.eye(3)
    seg = LineSegment([0, 0, 0], [1.5, 0, 0], R, speed=0.05, ramp_time=3.0, recorded=True, run_up=True)
    traj = Trajectory([LineSegment([0, 0, 0], [0, 0, 0], R, profile="min_jerk", duration=2.0), seg])
    t_a, t_b = traj.recorded_interval
    assert t_b - t_a == pytest.approx(1.5 / 0.05)
    times = np.linspace(t_a, t_b, 200)
    p, _ = traj.sample(times)
    np.testing.assert_allclose(p[0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(p[-1], [1.5, 0, 0], atol=1e-12)
    # constant speed inside the window
    np.testing.assert_allclose(np.diff(p[:, 0]) / np.diff(times), 0.05, rtol=1e-9)
    # holds outside
    p_out, _ = traj.sample(np.array([-1.0, traj.t_end + 5.0]))
    np.testing.assert_allclose(p_out[1], seg.end)


def test_waypoints_interpolate_linearly_and_by_slerp():
    q_a = Rotation.from_euler("z", 0.0).as_quat()
    q_b = Rotation.from_euler("z", 1.0).as_quat()
    seg = WaypointSegment([0.0, 2.0], [[0, 0, 0], [1, 2, 3]], np.array([q_a, q_b]))
    p = seg.positions(np.array([0.5]))
    np.testing.assert_allclose(p[0], [0.25, 0.5, 0.75])
    R = seg.rotations(np.array([1.0]))[0]
    np.testing.assert_allclose(R, Rotation.from_euler("z", 0.5).as_matrix(), atol=1e-12)


def test_circle_stays_on_its_circle():
    seg = CircleSegment([1, 0, 1], 0.2, [0, 1, 0], [0, 0, 1], np.eye(3), speed=0.1, ramp_time=1.0)
    p = seg.positions(np.linspace(0, seg.duration, 50))
    np.testing.assert_allclose(np.linalg.norm(p - [1, 0, 1], axis=1), 0.2, atol=1e-12)
    np.testing.assert_allclose(p[-1], p[0], atol=1e-9)  # one full turn


def test_paper_experiment_has_six_distinct_1_5_m_lines(mabi):
    cfg = load_config(default_config_path())
    assert len(cfg.trajectories) == 6 and cfg.recording.poses == 200
    x0 = mabi.initial_configuration()
    directions = []
    for traj in cfg.trajectories:
        ref = build_reference(traj, mabi, x0)
        assert ref.recorded_length() == pytest.approx(1.5, abs=1e-4)
        p, R = ref.sample(np.linspace(*ref.recorded_interval, 200))
        # on the wall plane through the initial nozzle position, nozzle orientation held
        np.testing.assert_allclose(p[:, 0], mabi.end_effector_placement(x0).translation[0], atol=1e-12)
        np.testing.assert_allclose(R, np.broadcast_to(mabi.end_effector_placement(x0).rotation, R.shape))
        directions.append(tuple(np.round(p[-1] - p[0], 3)) + (round(float(p[0, 2]), 3),))
    assert len(set(directions)) == 6


def test_relative_frame_follows_the_initial_base_heading(mabi):
    cfg = ExperimentConfig.model_validate({"name": "x", "trajectories": [
        {"name": "a", "line": {"start": [0, 0, 0], "end": [1, 0, 0]}}]})
    x0 = mabi.configuration(base_yaw=np.pi / 2)
    ref = build_reference(cfg.trajectories[0], mabi, x0)
    p, _ = ref.sample(np.array(ref.recorded_interval))
    np.testing.assert_allclose(p[1] - p[0], [0, 1, 0], atol=1e-12)  # "forward" is world +y
