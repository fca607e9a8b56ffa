"""Closed-loop trials in simulated time: MPC at its rate, affine policy at its rate, plant.

All timing decisions use integer microseconds, so a trial is a deterministic function of its
config: the MPC replans every ``1/rate_hz`` s of *simulated* time, whatever the wall-clock
cost of a solve (that cost is measured and reported, not slept).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from .config import ExperimentConfig, TrajectoryConfig
from .experiment import build_controller, build_reference
from .metrics import tracking_errors
from .plant import KinematicPlant
from .policy import AffinePolicy
from .robot import Robot, load_robot

__all__ = ["TrialResult", "run_trial"]


@dataclass
class TrialResult:
    """What one closed-loop trial produced.

    Attributes:
        trajectory, solver: Identify the trial.
        status: ``ok`` or the reason it did not complete.
        record_times: (M,) times of the recorded poses [s].
        position_errors: (M,) [m]; rotation_errors: (M,) [deg].
        ee_positions, reference_positions: (M, 3) recorded (true) and desired positions [m].
        ee_positions_est: (M, 3) end-effector positions of the state estimate the MPC had [m].
        update_ms, linearize_ms, solve_ms: Wall time of each MPC update [ms].
        qp_ms: Part of solve_ms spent in the LQ subproblem solves (see :class:`~wbmpc.plan.Plan`).
        qp_failures: Updates whose solve failed (the previous plan was kept).
        sim_time_s: Simulated duration [s]; wall_time_s: wall-clock duration [s].
        heading_frame: (4, 3) origin [m] and axes (rows: forward, left, up) of the frame the
            trajectory was commanded in (the initial end-effector position and base heading);
            the wall plane of the airbrush lines is spanned by its left and up axes.
        extra_metrics: Plant-specific figures (e.g. clearance, realtime factor), JSON-able.
    """

    trajectory: str
    solver: str
    status: str
    record_times: np.ndarray
    position_errors: np.ndarray
    rotation_errors: np.ndarray
    ee_positions: np.ndarray
    reference_positions: np.ndarray
    update_ms: np.ndarray
    linearize_ms: np.ndarray
    solve_ms: np.ndarray
    qp_ms: np.ndarray
    qp_failures: int
    sim_time_s: float
    wall_time_s: float
    heading_frame: np.ndarray = field(default_factory=lambda: np.eye(4, 3))
    ee_positions_est: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    extra_metrics: dict = field(default_factory=dict)


def _period_us(rate_hz: float, what: str) -> int:
    period = 1e6 / rate_hz
    if abs(period - round(period)) > 1e-6:
        raise ValueError(f"{what} = {rate_hz} Hz has no whole-microsecond period")
    return int(round(period))


def run_trial(config: ExperimentConfig, trajectory: TrajectoryConfig, solver: str,
              robot: Robot | None = None, seed: int | None = None,
              sim: str | None = None, gui: bool = False, until_s: float | None = None) -> TrialResult:
    """Run one trajectory in closed loop and score it (Table I).

    ``sim`` is the plant, ``kinematic`` (exact integration of the MPC's own model, no noise)
    or ``pybullet`` (physics, state estimation with the config's noise profile); default:
    the config's engine. ``seed`` seeds the noise (default: the config's first seed).
    ``until_s``: stop after this much simulated time [s] (benchmarks); a trial cut before
    its last recorded pose has status ``truncated`` and is scored over the poses it reached.
    """
    sim = sim or config.simulation.engine
    seed = config.simulation.seeds[0] if seed is None else seed
    robot = robot or load_robot(config.robot)
    if sim == "kinematic":
        return _run_kinematic(config, trajectory, solver, robot, until_s)
    if sim == "pybullet":
        return _run_pybullet(config, trajectory, solver, robot, seed, gui, until_s)
    raise ValueError(f"unknown simulation engine {sim!r}; valid engines: kinematic, pybullet")


class _Validation:
    """Per-step checks of the true state: arm-base collisions (coal) and joint limits."""

    def __init__(self, robot: Robot, enabled: bool):
        self.checker = None
        if enabled:
            from .collision import CollisionChecker
            from .errors import RobotModelError
            try:
                self.checker = CollisionChecker(robot)
            except RobotModelError:
                self.checker = None  # e.g. an arm attached from another URDF: not checked
        self.lower, self.upper = robot.arm_q_lower, robot.arm_q_upper
        self.min_clearance = float("inf")
        self.min_arm_base_clearance = float("inf")
        self.collision_steps = 0
        self.max_violation = 0.0

    def check(self, q: np.ndarray) -> None:
        arm = q[7:]
        self.max_violation = max(self.max_violation, float(np.max(self.lower - arm)),
                                 float(np.max(arm - self.upper)))
        if self.checker is not None:
            clearance, arm_base = self.checker.clearances(q)
            self.min_clearance = min(self.min_clearance, clearance)
            self.min_arm_base_clearance = min(self.min_arm_base_clearance, arm_base)
            self.collision_steps += clearance <= 0.0

    def metrics(self) -> dict:
        checked = self.checker is not None
        return {"min_clearance_m": self.min_clearance if checked else float("nan"),
                "min_arm_base_clearance_m": self.min_arm_base_clearance if checked else float("nan"),
                "collision_steps": int(self.collision_steps) if checked else -1,
                "max_joint_limit_violation_rad": max(self.max_violation, 0.0)}


def _finish(robot, reference, record_times, true_states, est_states, n_recorded, status, mpc,
            updates, sim_time, wall0, x0, validation: _Validation, trajectory, solver,
            extra=None) -> TrialResult:
    if status == "ok" and validation.collision_steps > 0:
        status = "collision"
    pos_err, rot_err, ee_pos, ref_pos = tracking_errors(robot, reference, record_times,
                                                        true_states[:n_recorded])
    est_pos, est_rot, ee_est, _ = tracking_errors(robot, reference, record_times, est_states[:n_recorded])
    timing = np.array(updates) * 1e3 if updates else np.zeros((0, 4))
    wall = time.perf_counter() - wall0
    metrics = {
        "mu_pos_est_m": float(np.mean(est_pos)) if len(est_pos) else float("nan"),
        "mu_rot_est_deg": float(np.mean(est_rot)) if len(est_rot) else float("nan"),
        **validation.metrics(),
        "realtime_factor": sim_time / wall if wall > 0 else float("nan"),
        **(extra or {}),
    }
    return TrialResult(
        trajectory=trajectory.name, solver=solver, status=status,
        record_times=record_times, position_errors=pos_err, rotation_errors=rot_err,
        ee_positions=ee_pos, reference_positions=ref_pos,
        update_ms=timing[:, 0], linearize_ms=timing[:, 1], solve_ms=timing[:, 2],
        qp_ms=timing[:, 3], qp_failures=mpc.failures, sim_time_s=sim_time, wall_time_s=wall,
        heading_frame=heading_frame(robot, x0), ee_positions_est=ee_est, extra_metrics=metrics,
    )


def _run_kinematic(config, trajectory, solver, robot, until_s=None) -> TrialResult:
    wall0 = time.perf_counter()
    x0 = robot.initial_configuration()
    reference = build_reference(trajectory, robot, x0)
    mpc = build_controller(config, robot, reference, solver)
    model = mpc.ocp.model
    plant = KinematicPlant(model, x0)
    validation = _Validation(robot, config.validation.collision)

    mpc_us = _period_us(config.mpc.rate_hz, "mpc.rate_hz")
    policy_us = _period_us(config.mpc.policy_rate_hz, "mpc.policy_rate_hz")
    tick_us = math.gcd(mpc_us, policy_us)
    t_end = reference.t_end if until_s is None else min(reference.t_end, until_s)
    n_ticks = int(math.ceil(t_end * 1e6 / tick_us))

    t_a, t_b = reference.recorded_interval
    record_times = np.linspace(t_a, t_b, config.recording.poses)
    record_states = np.empty((len(record_times), robot.nq))
    next_record = 0

    plan = mpc.reset(0.0, x0)
    hard = mpc.ocp.hard_bounds
    policy = AffinePolicy(model, plan, hard.input_lower, hard.input_upper)
    updates: list[tuple[float, float, float, float]] = []
    u = np.zeros(robot.nu)
    for tick in range(n_ticks + 1):
        t_us = tick * tick_us
        t = t_us * 1e-6
        x = plant.state
        if t_us % mpc_us == 0 and tick > 0:
            tic = time.perf_counter()
            new_plan = mpc.update(t, x)
            updates.append((time.perf_counter() - tic, new_plan.linearize_s, new_plan.solve_s,
                            new_plan.qp_s))
            policy.plan = mpc.plan
        if t_us % policy_us == 0:
            u = policy(t, x)
            validation.check(x)
        dt = tick_us * 1e-6
        while next_record < len(record_times) and record_times[next_record] < t + dt:
            record_states[next_record] = plant.peek(u, max(record_times[next_record] - t, 0.0))
            next_record += 1
        plant.step(u, dt)
        if not np.all(np.isfinite(plant.state)):
            break
    if not (np.all(np.isfinite(record_states[:next_record])) and np.all(np.isfinite(plant.state))):
        status = "diverged"
    elif next_record == len(record_times):
        status = "ok"
    else:
        status = "truncated" if t_end < reference.t_end else "diverged"
    return _finish(robot, reference, record_times[:next_record], record_states, record_states,
                   next_record, status, mpc, updates, n_ticks * tick_us * 1e-6, wall0, x0, validation,
                   trajectory, solver)


def _run_pybullet(config, trajectory, solver, robot, seed, gui, until_s=None) -> TrialResult:
    """Physics at ``simulation.physics_hz``, policy and MPC at their rates, estimated state."""
    from .estimation import PROFILES, StateEstimator
    from .plant_pybullet import PyBulletPlant

    wall0 = time.perf_counter()
    sim = config.simulation
    plant = PyBulletPlant(robot, physics_hz=sim.physics_hz, gui=gui,
                          suspension_stiffness=sim.suspension_stiffness,
                          suspension_damping=sim.suspension_damping,
                          arm_effort_scale=sim.arm_effort_scale)
    try:
        # stand the robot on its wheels and let the suspension settle (before t = 0)
        q_start = robot.initial_configuration()
        wheel = robot.spec.base.wheel_joints[0]
        wheel_z = robot.frame_placement(q_start, _child_frame(robot, wheel)).translation[2]
        q_start[2] = robot.spec.base.wheel_radius - wheel_z
        plant.reset(q_start)
        plant.command(np.zeros(robot.nu))
        for _ in range(int(round(sim.settle_time * sim.physics_hz))):
            plant.step()
        x0 = plant.state()
        reference = build_reference(trajectory, robot, x0)
        mpc = build_controller(config, robot, reference, solver)
        model = mpc.ocp.model
        profile = PROFILES[sim.noise]
        if sim.latency_s is not None:
            profile = replace(profile, latency_s=sim.latency_s)
        estimator = StateEstimator(profile, seed, 1.0 / sim.physics_hz, robot.n_arm)
        validation = _Validation(robot, config.validation.collision)

        physics_us = _period_us(sim.physics_hz, "simulation.physics_hz")
        mpc_us = _period_us(config.mpc.rate_hz, "mpc.rate_hz")
        policy_us = _period_us(config.mpc.policy_rate_hz, "mpc.policy_rate_hz")
        if mpc_us % physics_us or policy_us % physics_us:
            raise ValueError("mpc.rate_hz and mpc.policy_rate_hz must divide simulation.physics_hz")
        t_end = reference.t_end if until_s is None else min(reference.t_end, until_s)
        n_ticks = int(math.ceil(t_end * 1e6 / physics_us))

        t_a, t_b = reference.recorded_interval
        targets = np.linspace(t_a, t_b, config.recording.poses)
        record_times = np.empty(len(targets))
        true_states = np.empty((len(targets), robot.nq))
        est_states = np.empty((len(targets), robot.nq))
        next_record = 0

        estimator.observe(x0)
        x_est = estimator.estimate()
        plan = mpc.reset(0.0, x_est)
        hard = mpc.ocp.hard_bounds
        policy = AffinePolicy(model, plan, hard.input_lower, hard.input_upper)
        updates = []
        pending: list[tuple[int, object]] = []  # (activation tick, plan) with apply_after_compute
        max_pitch = 0.0
        status = "ok"
        for tick in range(n_ticks + 1):
            t_us = tick * physics_us
            t = t_us * 1e-6
            x_true = plant.state()
            if not np.all(np.isfinite(x_true)):
                status = "diverged"
                break
            if tick > 0:
                estimator.observe(x_true)
            mpc_tick = t_us % mpc_us == 0 and tick > 0
            policy_tick = t_us % policy_us == 0
            record_tick = next_record < len(targets) and targets[next_record] <= t + 1e-9
            if mpc_tick or policy_tick or record_tick:
                x_est = estimator.estimate()  # one estimate per tick, shared by its consumers
            if mpc_tick:
                tic = time.perf_counter()
                new_plan = mpc.update(t, x_est)
                elapsed = time.perf_counter() - tic
                updates.append((elapsed, new_plan.linearize_s, new_plan.solve_s, new_plan.qp_s))
                if sim.apply_after_compute:
                    delay = int(math.ceil(elapsed * 1e6 / physics_us))
                    pending.append((tick + delay, mpc.plan))
                else:
                    policy.plan = mpc.plan
            while pending and pending[0][0] <= tick:
                policy.plan = pending.pop(0)[1]
            if policy_tick:
                plant.command(policy(t, x_est))
                validation.check(x_true)
                max_pitch = max(max_pitch, abs(_pitch_deg(x_true)))
            while next_record < len(targets) and targets[next_record] <= t + 1e-9:
                record_times[next_record] = t
                true_states[next_record] = x_true
                est_states[next_record] = x_est
                next_record += 1
            plant.step()
        if status == "ok" and next_record < len(targets):
            status = "truncated" if t_end < reference.t_end else "diverged"
        return _finish(robot, reference, record_times[:next_record], true_states, est_states,
                       next_record, status, mpc, updates, n_ticks * physics_us * 1e-6, wall0, x0,
                       validation, trajectory, solver,
                       extra={"max_base_pitch_deg": max_pitch, "noise": sim.noise})
    finally:
        plant.close()


def _child_frame(robot: Robot, joint: str) -> str:
    """Name of the link a (locked) joint of the URDF moves (its child frame)."""
    model = robot.model
    if model.existFrame(joint, pin.FrameType.FIXED_JOINT):
        idx = model.getFrameId(joint, pin.FrameType.FIXED_JOINT)
        for child in model.frames:
            if child.parentFrame == idx and child.type == pin.FrameType.BODY:
                return child.name
    raise ValueError(f"no link found below joint {joint!r}")


def _pitch_deg(q: np.ndarray) -> float:
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    return float(np.rad2deg(pin.rpy.matrixToRpy(R)[1]))


def heading_frame(robot: Robot, x0: np.ndarray) -> np.ndarray:
    """(4, 3): the initial end-effector position, then the heading axes as rows."""
    from .experiment import _heading_frame
    H = _heading_frame(x0)
    return np.vstack((robot.end_effector_placement(x0).translation, H.T))
