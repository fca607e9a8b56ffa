"""One trial from a config: build the plant and the controller, run the closed loop, score it."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..model.lie import heading_rotation
from ..model.robot import Robot
from ..sim import run_closed_loop
from ..sim.hardware import AnchoredReference, HardwarePlant
from ..tasks.reference import GoalSegment
from .blocked import blocked_metrics, blocked_spans
from .builders import (build_controller, build_monitor, build_motion_log, build_plant,
                       build_recorder, build_reference, build_robot, build_scene)
from .config import ExperimentConfig, TrajectoryConfig
from .statistics import goal_metrics, tracking_errors

__all__ = ["TrialResult", "run_trial", "heading_frame"]


@dataclass
class TrialResult:
    """What one closed-loop trial produced, scored.

    Attributes:
        trajectory, solver: Identify the trial.
        status: ``ok``, ``degraded`` (more than ``gates.degraded_share`` of the MPC updates
            failed and kept the previous plan), ``blocked`` (with hard collision constraints:
            the end effector left the reference by more than ``gates.blocked_tolerance_m``
            while a constraint held it, :mod:`~wbmpc.evaluation.blocked`) or the reason it did not complete (see
            :class:`~wbmpc.sim.closed_loop.ClosedLoopResult`).
        record_times: (M,) times of the scored poses [s] (the ``recording.poses`` samples of
            the scored window; the final pose after the tail is in ``extra_metrics``).
        position_errors: (M,) [m]; rotation_errors: (M,) [deg].
        ee_positions, reference_positions: (M, 3) recorded (true) and desired positions [m].
        ee_positions_est: (M, 3) end-effector positions of the state estimate the MPC had [m].
        update_ms, linearize_ms, solve_ms: Wall time of each MPC update [ms].
        qp_ms: Part of solve_ms spent in the LQ subproblem solves (a QP backend: its call
            alone; see :class:`~wbmpc.control.Plan`).
        gains_ms, transcription_ms: For a QP backend, the parts of solve_ms spent on the
            policy's gains and on refreshing the QP [ms].
        qp_stats: (updates, 9) per MPC update: solved, QP iterations, primal residual, duality
            gap, bound violation, active input and joint bounds, active constraint rows and
            their largest slack
            (:data:`~wbmpc.sim.closed_loop.QP_STATS`).
        qp_failures: Updates whose solve failed (the previous plan was kept).
        sim_time_s: Simulated duration [s]; wall_time_s: wall-clock duration [s].
        heading_frame: (4, 3) origin [m] and axes (rows: forward, left, up) of the frame the
            trajectory was commanded in (the initial end-effector position and base heading);
            the wall plane of the airbrush lines is spanned by its left and up axes.
        scored_window: Which part of the trajectory was scored, in words, with its times.
        motion_times, motion_states: (K,) [s] and (K, nq): the true configuration at
            ``recording.motion_hz`` over the whole trial (empty at 0 Hz), for replays.
        extra_metrics: Validation figures (final pose errors, goal metrics for a goal, estimate
            errors, clearance, realtime factor, pitch, estimation profile), JSON-able.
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
    scored_window: str = ""
    motion_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    motion_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    extra_metrics: dict = field(default_factory=dict)
    gains_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    transcription_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qp_stats: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)))
    blocked_spans: list = field(default_factory=list)


def heading_frame(robot: Robot, x0: np.ndarray) -> np.ndarray:
    """(4, 3): the initial end-effector position, then the heading axes as rows."""
    return np.vstack((robot.end_effector_placement(x0).translation, heading_rotation(x0).T))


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
    wall0 = time.perf_counter()
    seed = config.simulation.seeds[0] if seed is None else seed
    robot = robot or build_robot(config)
    plant = build_plant(config, robot, sim, seed, gui)
    try:
        x0 = plant.reset(robot.initial_configuration())
        scene = build_scene(config, robot, x0)
        if scene and hasattr(plant, "set_scene"):
            plant.set_scene(scene)  # the obstacles appear at t = 0, after the settling
        hardware = isinstance(plant, HardwarePlant)
        # with hardware sources the path is commanded relative to the robot's estimate of its
        # initial tool pose (as on the robot) and scored from the true tool's start
        anchored = hardware and bool(plant.profile.sources)
        x0_believed = plant.measured_state() if anchored else x0
        reference = build_reference(trajectory, robot, x0_believed)
        scoring = (AnchoredReference(reference, robot.end_effector_placement(x0_believed),
                                     plant.kinematics.end_effector_placement(x0))
                   if anchored else reference)
        controller = build_controller(config, robot, reference, solver, scene)
        monitor = build_monitor(config, robot, scene)
        motion = build_motion_log(config, reference, robot)
        loop = run_closed_loop(controller, plant, reference.t_end,
                               recorder=build_recorder(config, reference, robot), monitor=monitor,
                               apply_after_compute=config.simulation.apply_after_compute,
                               until_s=until_s, motion=motion)
    finally:
        plant.close()

    rec = loop.recorder
    n_all = rec.count
    n_scored = min(n_all, config.recording.poses)  # the rest: the final pose after the tail
    times = rec.times[:n_all]
    pos_err, rot_err, ee_pos, ref_pos = tracking_errors(plant.kinematics if hardware else robot,
                                                        scoring, times, rec.true_states[:n_all])
    est_pos, est_rot, ee_est, _ = tracking_errors(robot, reference, times[:n_scored],
                                                  rec.measured_states[:n_scored])
    wall = time.perf_counter() - wall0
    noise = plant.estimator.profile.name if plant.estimator is not None else "ideal"
    if hardware:
        noise = f"hardware {plant.profile.name}: {', '.join(plant.profile.sources) or 'ideal'}"
    t_a, t_b, what = reference.window(config.recording.window)
    metrics = {
        "final_pos_m": float(pos_err[-1]) if n_all else float("nan"),
        "final_rot_deg": float(rot_err[-1]) if n_all else float("nan"),
    }
    if trajectory.goal is not None:
        goal = next(s for s in reference.segments if isinstance(s, GoalSegment))
        metrics.update(goal_metrics(robot, goal, times, rec.true_states[:n_all],
                                    trajectory.goal.time_limit, trajectory.goal.tolerance,
                                    contact=monitor.collision_metrics()["collision_steps"] > 0))
    metrics.update({
        "mu_pos_est_m": float(np.mean(est_pos)) if len(est_pos) else float("nan"),
        "mu_rot_est_deg": float(np.mean(est_rot)) if len(est_rot) else float("nan"),
        **monitor.collision_metrics(),
        "realtime_factor": loop.sim_time_s / wall if wall > 0 else float("nan"),
        "max_base_pitch_deg": monitor.max_pitch_deg,
        "noise": noise,
    })
    timing = loop.timings_ms
    status = loop.status
    if status == "ok" and len(timing) and loop.qp_failures / len(timing) > config.gates.degraded_share:
        status = "degraded"  # the MPC kept stale plans too often for the figures to mean much
    spans = []
    if config.hard_constraints:
        stats = loop.qp_stats
        spans = blocked_spans(times[:n_scored], pos_err[:n_scored], loop.update_times_s,
                              stats[:, 7], loop.binding_constraints,
                              tolerance=config.gates.blocked_tolerance_m)
        metrics.update(blocked_metrics(spans, float(np.nanmax(stats[:, 8], initial=0.0))))
        if status == "ok" and spans:
            status = "blocked"  # the constraint held: the clearance kept, the stroke given up
    return TrialResult(
        trajectory=trajectory.name, solver=solver, status=status,
        record_times=times[:n_scored], position_errors=pos_err[:n_scored],
        rotation_errors=rot_err[:n_scored], ee_positions=ee_pos[:n_scored],
        reference_positions=ref_pos[:n_scored], scored_window=f"{what}, {t_a:.3f}-{t_b:.3f} s",
        motion_times=motion.times.copy() if motion is not None else np.zeros(0),
        motion_states=motion.states.copy() if motion is not None else np.zeros((0, robot.nq)),
        update_ms=timing[:, 0], linearize_ms=timing[:, 1], solve_ms=timing[:, 2],
        qp_ms=timing[:, 3], gains_ms=timing[:, 4], transcription_ms=timing[:, 5],
        qp_stats=loop.qp_stats if loop.qp_stats is not None else np.zeros((0, 9)),
        blocked_spans=spans,
        qp_failures=loop.qp_failures, sim_time_s=loop.sim_time_s,
        wall_time_s=wall, heading_frame=heading_frame(robot, loop.x0), ee_positions_est=ee_est,
        extra_metrics=metrics,
    )
