"""Closed-loop trials in simulated time: MPC at its rate, affine policy at its rate, plant.

All timing decisions use integer microseconds, so a trial is a deterministic function of its
config: the MPC replans every ``1/rate_hz`` s of *simulated* time, whatever the wall-clock
cost of a solve (that cost is measured and reported, not slept).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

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
        ee_positions, reference_positions: (M, 3) recorded and desired positions [m].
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
    extra_metrics: dict = field(default_factory=dict)


def _period_us(rate_hz: float, what: str) -> int:
    period = 1e6 / rate_hz
    if abs(period - round(period)) > 1e-6:
        raise ValueError(f"{what} = {rate_hz} Hz has no whole-microsecond period")
    return int(round(period))


def run_trial(config: ExperimentConfig, trajectory: TrajectoryConfig, solver: str,
              robot: Robot | None = None, seed: int | None = None,
              sim: str | None = None) -> TrialResult:
    """Run one trajectory in closed loop and score it (Table I).

    ``sim`` is the plant (default: the config's engine); ``seed`` seeds its noise (default:
    the config's first seed). The kinematic plant is exact and noise-free.
    """
    sim = sim or config.simulation.engine
    if sim != "kinematic":
        raise ValueError(f"unknown simulation engine {sim!r}; valid engines: kinematic")
    wall0 = time.perf_counter()
    robot = robot or load_robot(config.robot)
    x0 = robot.initial_configuration()
    reference = build_reference(trajectory, robot, x0)
    mpc = build_controller(config, robot, reference, solver)
    model = mpc.ocp.model
    plant = KinematicPlant(model, x0)

    mpc_us = _period_us(config.mpc.rate_hz, "mpc.rate_hz")
    policy_us = _period_us(config.mpc.policy_rate_hz, "mpc.policy_rate_hz")
    tick_us = math.gcd(mpc_us, policy_us)
    t_end = reference.t_end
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
        dt = tick_us * 1e-6
        while next_record < len(record_times) and record_times[next_record] < t + dt:
            record_states[next_record] = plant.peek(u, max(record_times[next_record] - t, 0.0))
            next_record += 1
        plant.step(u, dt)
        if not np.all(np.isfinite(plant.state)):
            break
    status = "ok" if next_record == len(record_times) and np.all(np.isfinite(record_states)) else "diverged"
    pos_err, rot_err, ee_pos, ref_pos = tracking_errors(robot, reference, record_times,
                                                        record_states[:next_record])
    timing = np.array(updates) * 1e3 if updates else np.zeros((0, 4))
    return TrialResult(
        trajectory=trajectory.name, solver=solver, status=status,
        record_times=record_times, position_errors=pos_err, rotation_errors=rot_err,
        ee_positions=ee_pos, reference_positions=ref_pos,
        update_ms=timing[:, 0], linearize_ms=timing[:, 1], solve_ms=timing[:, 2],
        qp_ms=timing[:, 3],
        qp_failures=mpc.failures, sim_time_s=n_ticks * tick_us * 1e-6,
        wall_time_s=time.perf_counter() - wall0,
        heading_frame=heading_frame(robot, x0),
    )


def heading_frame(robot: Robot, x0: np.ndarray) -> np.ndarray:
    """(4, 3): the initial end-effector position, then the heading axes as rows."""
    from .experiment import _heading_frame
    H = _heading_frame(x0)
    return np.vstack((robot.end_effector_placement(x0).translation, H.T))
