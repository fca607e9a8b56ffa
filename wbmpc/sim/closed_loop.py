"""The closed loop, once for every plant: MPC, affine policy, physics and recorder at their rates.

Simulated time is integer microseconds and ticks at the plant's physics period ``step_us``; the
MPC replans every ``1/mpc_rate_hz`` s and the affine policy is evaluated every
``1/policy_rate_hz`` s of *simulated* time, whatever the wall-clock cost of a solve (that cost is
measured and reported, not slept), so a trial is a deterministic function of what it is given.

At each tick ``t``, in order:

1. the true state is read (a non-finite state ends the trial as ``diverged``);
2. if the MPC, the policy or the recorder needs it, **one** measurement is taken and shared by
   all three (a real estimator publishes one state per instant);
3. MPC tick: replan from the measurement (the plan is used at once, or, with
   ``apply_after_compute``, after its measured compute time rounded up to whole ticks);
4. policy tick: the affine policy's input is commanded and the monitor checks the true state
   (it keeps it, and runs its checks in order in batches, the last at the end of the loop);
5. every requested record time up to ``t`` is sampled from the plant (the last step's motion);
6. the plant advances one physics step.

The loop takes built objects (controller, plant, recorder, monitor); :func:`simulate` is the
short form a script uses, and :mod:`wbmpc.evaluation.trial` builds them from a config.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..control.mpc import ModelPredictiveController
from .plant import Plant, period_us
from .recorder import MotionLog, Recorder, tracking_errors
from .trial_monitor import TrialMonitor

__all__ = ["ClosedLoopResult", "run_closed_loop", "simulate", "SimulationLog", "QP_STATS"]


@dataclass
class ClosedLoopResult:
    """What one closed-loop run produced (unscored).

    Attributes:
        status: ``ok``; ``collision`` (the monitor saw contact); ``diverged`` (a non-finite
            state, or the run ended before its last record); ``truncated`` (stopped by
            ``until_s`` before the last record).
        x0: True state at time 0 (nq,).
        recorder: The recorded samples.
        timings_ms: (updates, 6) wall time [ms] of each MPC update: the whole update, its
            linearisation, its solve, the LQ solve itself (a QP backend: its call alone), the
            policy's gains and the QP's refresh (:class:`~wbmpc.control.Plan`).
        qp_stats: (updates, 9) per update (:data:`QP_STATS`): solved (1/0), the QP backend's
            iterations (-1: not reported), primal residual, duality gap, bound violation of
            the plan, active input bounds, active joint bounds, active hard-constraint rows and
            their largest slack [m] (nan / 0 for solvers without a QP).
        update_times_s: (updates,) the simulated time of each MPC update [s].
        binding_constraints: Per update, what its binding hard-constraint row kept apart
            ('' where none was active).
        qp_failures: Updates whose solve failed (the previous plan was kept).
        sim_time_s: Simulated duration [s]; wall_time_s: wall-clock duration of the loop [s].
    """

    status: str
    x0: np.ndarray
    recorder: Recorder
    timings_ms: np.ndarray
    qp_failures: int
    sim_time_s: float
    wall_time_s: float
    qp_stats: np.ndarray | None = None
    update_times_s: np.ndarray | None = None
    binding_constraints: list | None = None


#: Columns of :attr:`ClosedLoopResult.qp_stats`.
QP_STATS = ("solved", "qp_iterations", "primal_residual", "duality_gap", "bound_violation",
            "active_inputs", "active_joints", "active_constraints", "max_slack")


def run_closed_loop(controller: ModelPredictiveController, plant: Plant, duration: float, *,
                    recorder: Recorder | None = None, monitor: TrialMonitor | None = None,
                    apply_after_compute: bool = False, until_s: float | None = None,
                    motion: MotionLog | None = None) -> ClosedLoopResult:
    """Run ``controller`` against ``plant`` from time 0 for ``duration`` [s] of simulated time,
    the MPC at ``controller.rate_hz`` and the affine policy at ``controller.policy_rate_hz``.

    The plant must be reset (its state at time 0 is where the loop starts). ``recorder``: the
    poses to log at their requested times (None: none); ``monitor``: checks of the true state
    at every policy step (None: none). ``until_s``: stop after this much simulated time [s]
    (benchmarks; the run is then ``truncated``). ``motion``: a log of the true configuration
    over the whole run (replays), fed at the physics step where each sample is due.

    Raises:
        ValueError: a duration that is not positive and finite, a rate without a
            whole-microsecond period, or one whose period is not a multiple of the plant's
            physics step.
        RuntimeError: the plant was not reset.
    """
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive, finite time [s], got {duration!r}")
    wall0 = time.perf_counter()
    recorder = recorder if recorder is not None else Recorder(np.zeros(0), controller.ocp.robot.nq)
    step_us = plant.step_us
    mpc_us = period_us(controller.rate_hz, "mpc.rate_hz")
    policy_us = period_us(controller.policy_rate_hz, "mpc.policy_rate_hz")
    if mpc_us % step_us or policy_us % step_us:
        raise ValueError(f"the MPC and policy periods ({mpc_us}, {policy_us} µs) must be multiples "
                         f"of the {plant.name} plant's physics step ({step_us} µs)")
    t_end = duration if until_s is None else min(duration, until_s)
    n_ticks = int(math.ceil(t_end * 1e6 / step_us))

    x0 = plant.true_state().copy()
    plan = controller.reset(0.0, plant.measured_state())
    policy = controller.affine_policy(plan)
    updates: list[tuple[float, ...]] = []
    qp_stats: list[tuple[float, ...]] = []
    update_times: list[float] = []
    binding: list[str] = []
    pending: list[tuple[int, object]] = []  # (tick it applies at, plan) with apply_after_compute
    status = "ok"
    for tick in range(n_ticks + 1):
        t_us = tick * step_us
        t = t_us * 1e-6
        x_true = plant.true_state()
        if not all(map(math.isfinite, x_true.tolist())):  # floats: cheaper than a ufunc here
            status = "diverged"
            break
        mpc_tick = t_us % mpc_us == 0 and tick > 0
        policy_tick = t_us % policy_us == 0
        if mpc_tick or policy_tick or recorder.due(t):
            x_measured = plant.measured_state()
        if mpc_tick:
            tic = time.perf_counter()
            new_plan = controller.update(t, x_measured)
            elapsed = time.perf_counter() - tic
            updates.append((elapsed, new_plan.linearize_s, new_plan.solve_s, new_plan.qp_s,
                            new_plan.gains_s, new_plan.transcription_s))
            qp_stats.append((float(new_plan.ok), new_plan.qp_iterations, new_plan.primal_residual,
                             new_plan.duality_gap, new_plan.bound_violation, new_plan.active_inputs,
                             new_plan.active_joints, new_plan.active_constraints,
                             new_plan.max_slack))
            update_times.append(t)
            binding.append(new_plan.binding_constraint)
            if apply_after_compute:
                pending.append((tick + int(math.ceil(elapsed * 1e6 / step_us)), controller.plan))
            else:
                policy.plan = controller.plan
        while pending and pending[0][0] <= tick:
            policy.plan = pending.pop(0)[1]
        if policy_tick:
            plant.command(policy(t, x_measured))
            if monitor is not None:
                monitor.check(x_true)
        while recorder.due(t):
            recorder.record(plant.sample(recorder.next_target))
        while motion is not None and motion.due(t):
            motion.record(t, x_true)  # the state at this step (nothing advanced it yet)
        plant.advance_to(t_us + step_us)
    if monitor is not None:
        monitor.flush()  # the checks still pending, inside the loop's wall time
    if status == "ok" and not (recorder.finite and np.all(np.isfinite(plant.true_state()))):
        status = "diverged"
    if status == "ok" and not recorder.complete:
        status = "truncated" if t_end < duration else "diverged"
    if status == "ok" and monitor is not None and monitor.collided:
        status = "collision"
    timings = np.array(updates) * 1e3 if updates else np.zeros((0, 6))
    return ClosedLoopResult(status=status, x0=x0, recorder=recorder, timings_ms=timings,
                            qp_stats=np.array(qp_stats, dtype=float).reshape(-1, len(QP_STATS)),
                            update_times_s=np.array(update_times), binding_constraints=binding,
                            qp_failures=controller.failures, sim_time_s=n_ticks * step_us * 1e-6,
                            wall_time_s=time.perf_counter() - wall0)


def simulate(controller: ModelPredictiveController, plant: Plant, duration: float | None = None,
             *, x0: np.ndarray | None = None, record_hz: float = 50.0,
             monitor: TrialMonitor | None = None, apply_after_compute: bool = False) -> SimulationLog:
    """Reset ``plant`` at ``x0`` (default: the robot's initial configuration), run the closed
    loop for ``duration`` [s] (default: the end of the controller's reference) and record the
    true and measured states at ``record_hz`` [Hz] from 0 to the end.

    Raises:
        ValueError: no duration and a reference without an end (a function of time), or a
            bad x0 (the message says why).
    """
    robot = controller.ocp.robot
    reference = controller.reference
    if duration is None:
        duration = reference.t_end if reference is not None else math.inf
        if not math.isfinite(duration):
            raise ValueError("simulate: the reference has no end (t_end is inf): give a duration [s]")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"simulate: duration must be a positive, finite time [s], got {duration!r}")
    if not record_hz > 0:
        raise ValueError(f"simulate: record_hz must be positive, got {record_hz}")
    plant.reset(robot.initial_configuration() if x0 is None else x0)
    targets = np.arange(int(math.floor(duration * record_hz + 1e-9)) + 1) / record_hz
    recorder = Recorder(targets, robot.nq)
    result = run_closed_loop(controller, plant, duration, recorder=recorder, monitor=monitor,
                             apply_after_compute=apply_after_compute)
    return SimulationLog(result, robot, reference)


class SimulationLog:
    """What :func:`simulate` recorded, with the tracking errors against the reference.

    Attributes:
        result: The :class:`ClosedLoopResult` (status, timings, the recorder).
        times: (M,) record times [s]; true_states, measured_states: (M, nq).
        ee_positions: (M, 3) end-effector positions of the true states [m].
        position_errors: (M,) [m] and rotation_errors (M,) [deg] against the reference (empty
            without one).
    """

    def __init__(self, result: ClosedLoopResult, robot, reference):
        self.result, self.robot, self.reference = result, robot, reference
        rec = result.recorder
        self.times = rec.times[:rec.count].copy()
        self.true_states = rec.true_states[:rec.count].copy()
        self.measured_states = rec.measured_states[:rec.count].copy()
        if reference is not None and len(self.times):
            self.position_errors, self.rotation_errors, self.ee_positions, _ = tracking_errors(
                robot, reference, self.times, self.true_states)
        else:
            self.position_errors = self.rotation_errors = np.zeros(0)
            self.ee_positions = np.array([robot.end_effector_placement(q).translation
                                          for q in self.true_states]).reshape(-1, 3)

    @property
    def status(self) -> str:
        return self.result.status

    def __repr__(self) -> str:
        errors = (f", mean position error {self.position_errors.mean() * 1e3:.2f} mm"
                  if len(self.position_errors) else "")
        return (f"SimulationLog({self.status}, {self.result.sim_time_s:g} s simulated in "
                f"{self.result.wall_time_s:.2f} s{errors})")
