"""Every plant honours the Plant protocol and moves the robot as commanded; one closed loop
serves them all (including a plant written here, which needs no loop of its own)."""

import numpy as np
import pytest

from wbmpc.evaluation import ExperimentConfig
from wbmpc.evaluation.builders import (build_controller, build_monitor, build_plant,
                                       build_recorder, build_reference)
from wbmpc.evaluation.trial import run_trial
from wbmpc.model.lie import base_rotation
from wbmpc.sim import PLANT_NAMES, KinematicPlant, Plant, PlantSample, run_closed_loop

CONFIG = ExperimentConfig.model_validate({
    "name": "plants", "mpc": {"terminal_weight": 50.0}, "recording": {"poses": 40},
    "simulation": {"noise": "ideal", "settle_time": 0.5},
    "trajectories": [{"name": "stroke", "approach_time": 1.5, "settle_time": 0.8, "tail_time": 0.2,
                      "line": {"start": [0.0, 0.03, 0.0], "end": [0.0, -0.03, 0.0],
                               "speed": 0.03, "ramp_time": 1.0}}],
})
#: How closely each plant executes a command: the kinematic plant exactly, PyBullet and MuJoCo
#: through wheel friction, a sprung base and velocity servos.
TOLERANCE = {"kinematic": 1e-9, "pybullet": 0.05, "mujoco": 0.05}


@pytest.fixture(params=PLANT_NAMES)
def plant(request, mabi):
    p = build_plant(CONFIG, mabi, request.param)
    yield p
    p.close()


def _yaw(q):
    R = base_rotation(q)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def test_plant_implements_the_protocol(plant, mabi):
    assert isinstance(plant, Plant)
    assert plant.name in PLANT_NAMES and plant.step_us > 0
    x0 = plant.reset(mabi.initial_configuration())
    assert plant.time_us == 0 and x0.shape == (mabi.nq,) and np.all(np.isfinite(x0))
    np.testing.assert_allclose(x0[7:], mabi.spec.initial_arm_configuration, atol=2e-3)
    np.testing.assert_allclose(plant.true_state(), x0, atol=0)
    # the ideal measurement is the true state (PyBullet's estimate rounds its displacement)
    np.testing.assert_allclose(plant.measured_state(), x0, atol=1e-12)
    plant.command(np.zeros(mabi.nu))
    plant.advance_to(3 * plant.step_us)
    assert plant.time_us == 3 * plant.step_us
    plant.advance_to(3 * plant.step_us)  # already there: no step
    assert plant.time_us == 3 * plant.step_us


@pytest.mark.parametrize("v, omega", [(0.1, 0.0), (0.1, 0.2), (0.0, -0.3)])
def test_a_constant_twist_follows_the_unicycle(plant, mabi, v, omega):
    start = plant.reset(mabi.initial_configuration())
    u = np.zeros(mabi.nu)
    u[0], u[1] = v, omega
    plant.command(u)
    duration = 2.0
    plant.advance_to(int(duration * 1e6))
    end = plant.true_state()
    tol = TOLERANCE[plant.name]
    turn = _yaw(end) - _yaw(start)
    assert turn == pytest.approx(omega * duration, abs=tol * max(abs(omega * duration), 0.1))
    # the unicycle's chord: 2 v / omega * sin(omega T / 2) along the mean heading
    chord = v * duration * np.sinc(omega * duration / 2 / np.pi)
    moved = end[:2] - start[:2]
    # on the sprung base the pivot sits off the axle midpoint (turning in place by 0.6 rad
    # moves the base origin 17 mm in PyBullet): 2.5 cm of slack there
    slack = 0.0 if plant.name == "kinematic" else 0.025
    assert np.linalg.norm(moved) == pytest.approx(chord, rel=2 * tol, abs=slack + 1e-9)


def test_arm_rates_move_the_joints(plant, mabi):
    start = plant.reset(mabi.initial_configuration())
    u = np.zeros(mabi.nu)
    u[2:] = [0.2, 0.1, -0.15, 0.3, -0.2, 0.25]
    plant.command(u)
    plant.advance_to(1_000_000)
    moved = plant.true_state()[7:] - start[7:]
    np.testing.assert_allclose(moved, u[2:] * 1.0, rtol=TOLERANCE[plant.name],
                               atol=TOLERANCE[plant.name] * 0.05)


def test_samples_refer_to_times_within_the_last_step(plant, mabi):
    plant.reset(mabi.initial_configuration())
    u = np.zeros(mabi.nu)
    u[2] = 0.5
    plant.command(u)
    plant.advance_to(10 * plant.step_us)
    plant.measured_state()
    now = plant.time_us * 1e-6
    t = now - 0.25 * plant.step_us * 1e-6
    sample = plant.sample(t)
    assert isinstance(sample, PlantSample)
    if plant.name == "kinematic":  # exact between steps: a quarter step before the end
        assert sample.time_s == t
        assert sample.true_state[7] == pytest.approx(plant.true_state()[7] - 0.5 * (now - t), abs=1e-12)
    else:  # known at the steps only: the current state, stamped now
        assert sample.time_s == pytest.approx(now)
        np.testing.assert_array_equal(sample.true_state, plant.true_state())


@pytest.mark.parametrize("sim", PLANT_NAMES)
def test_the_closed_loop_tracks_a_stroke_in_every_plant(mabi, sim):
    trial = run_trial(CONFIG, CONFIG.trajectories[0], "riccati", robot=mabi, sim=sim)
    assert trial.status == "ok" and trial.qp_failures == 0
    assert len(trial.position_errors) == 40
    assert trial.position_errors.mean() < 4e-3 and trial.rotation_errors.mean() < 0.3
    assert trial.extra_metrics["collision_steps"] == 0
    assert len(trial.update_ms) == pytest.approx(trial.sim_time_s * 100, abs=2)


class LaggyPlant:
    """A plant written outside the package: the kinematic plant behind first-order actuators
    (time constant ``tau`` [s]), implementing the protocol by delegation."""

    name = "laggy"

    def __init__(self, inner: KinematicPlant, tau: float):
        self.inner, self.tau = inner, tau
        self.step_us, self.estimator = inner.step_us, None
        self._target = None

    @property
    def time_us(self):
        return self.inner.time_us

    def reset(self, q):
        self._target = None
        return self.inner.reset(q)

    def command(self, u):
        self._target = np.asarray(u, float)

    def advance_to(self, t_us):
        alpha = 1.0 - np.exp(-self.step_us * 1e-6 / self.tau)
        while self.inner.time_us < t_us:
            self.inner.command(self.inner._u + alpha * (self._target - self.inner._u))
            self.inner.advance_to(self.inner.time_us + self.step_us)

    def true_state(self):
        return self.inner.true_state()

    def measured_state(self):
        return self.inner.measured_state()

    def sample(self, t):
        return self.inner.sample(t)

    def close(self):
        self.inner.close()


def _mean_error(mabi, reference, recorder):
    """Mean position error [m] over the scored poses (the recorder's first
    ``recording.poses``; the one after them is the pose after the tail)."""
    n = CONFIG.recording.poses
    p_ref, _ = reference.sample(recorder.times[:n])
    return float(np.mean([np.linalg.norm(mabi.end_effector_placement(q).translation - p)
                          for q, p in zip(recorder.true_states[:n], p_ref)]))


@pytest.mark.parametrize("tau", [1e-5, 0.05])
def test_a_new_plant_runs_in_the_same_loop(mabi, tau):
    """With negligible lag it reproduces the kinematic plant; with 50 ms it is another loop
    that still tracks."""
    inner = build_plant(CONFIG, mabi, "kinematic")
    plant = LaggyPlant(inner, tau)
    assert isinstance(plant, Plant)
    x0 = plant.reset(mabi.initial_configuration())
    reference = build_reference(CONFIG.trajectories[0], mabi, x0)
    result = run_closed_loop(build_controller(CONFIG, mabi, reference, "riccati"), plant,
                             reference.t_end, recorder=build_recorder(CONFIG, reference, mabi),
                             monitor=build_monitor(CONFIG, mabi))
    assert result.status == "ok" and result.recorder.complete
    laggy = _mean_error(mabi, reference, result.recorder)
    exact = run_trial(CONFIG, CONFIG.trajectories[0], "riccati", robot=mabi, sim="kinematic")
    if tau < 1e-3:
        assert laggy == pytest.approx(exact.position_errors.mean(), abs=2e-5)
    else:
        assert abs(laggy - exact.position_errors.mean()) > 1e-5 and laggy < 1e-2


def test_rates_that_do_not_fit_the_physics_step_are_refused(mabi):
    plant = build_plant(CONFIG, mabi, "kinematic")  # 2 ms steps
    x0 = plant.reset(mabi.initial_configuration())
    reference = build_reference(CONFIG.trajectories[0], mabi, x0)
    controller = build_controller(CONFIG, mabi, reference, "riccati")
    controller.policy_rate_hz = 400.0
    with pytest.raises(ValueError, match="multiples of the kinematic plant's physics step"):
        run_closed_loop(controller, plant, reference.t_end,
                        recorder=build_recorder(CONFIG, reference, mabi),
                        monitor=build_monitor(CONFIG, mabi))
