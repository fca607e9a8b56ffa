"""The trial monitor's collision checks: the pruned query (sphere bounds, then coal for the
pairs that could matter) keeps every figure the full query gives."""

import numpy as np
import pinocchio as pin
import pytest

from wbmpc.jit import use_implementation
from wbmpc.model.robot import load_robot
from wbmpc.model.self_distances import RunningClearances, SelfDistances
from wbmpc.sim.trial_monitor import TrialMonitor

from helpers import random_configuration

ROBOTS = ["mabi_mobile", "ur5_diffdrive", "panda_diffdrive"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot_and_checkers(request):
    robot = load_robot(request.param)
    with use_implementation("reference"):
        reference = SelfDistances(robot)
    return robot, SelfDistances(robot), reference


def test_the_pair_bounds_kernel_matches_numpy_and_bounds_coals_distances(robot_and_checkers):
    robot, compiled, reference = robot_and_checkers
    rng = np.random.default_rng(11)
    positive = 0
    for _ in range(40):
        q = random_configuration(robot, rng)
        bounds = compiled.pair_bounds(q)
        np.testing.assert_allclose(bounds, reference.pair_bounds(q), rtol=0, atol=1e-12)
        distances = compiled.distances(q)
        separated = bounds > 0  # the spheres bound a distance (not a penetration depth)
        positive += separated.sum()
        assert np.all(distances[separated] >= bounds[separated] - 1e-9)
        assert np.all(distances[distances <= 0] <= 0) and np.all(bounds[distances <= 0] <= 1e-9)
    assert positive > 100


def test_distances_do_not_depend_on_the_queries_before_them(robot_and_checkers):
    """GJK starts from its default guess (pinocchio's warm start would carry the last query's
    error, up to GJK's tolerance, into the next)."""
    robot, checker, _ = robot_and_checkers
    rng = np.random.default_rng(2)
    Q = [random_configuration(robot, rng) for _ in range(6)]
    forward = [checker.distances(q) for q in Q]
    backward = [checker.distances(q) for q in reversed(Q)][::-1]
    for a, b in zip(forward, backward):
        assert np.array_equal(a, b)


def _walk(robot, rng, n, step):
    """A random walk of the arm from a random configuration (slow: the distances hover near
    their minima; large steps: contacts)."""
    q = random_configuration(robot, rng)
    for _ in range(n):
        q = q.copy()
        q[7:] = np.clip(q[7:] + rng.normal(0.0, step, robot.n_arm), robot.arm_q_lower,
                        robot.arm_q_upper)
        yield q


class _FullQueryChecker:
    """The checker as the monitor used it before the pruning: every pair at every check."""

    def __init__(self, checker):
        self.checker = checker

    def scan(self, Q, running):
        for q in Q:
            running.update(self.checker.clearances(q))


@pytest.mark.parametrize("step", [0.01, 0.2])
def test_the_pruned_check_keeps_every_figure_of_the_full_check(robot_and_checkers, step):
    """Same running minima, same closest pairs, same count of checks in contact, and the
    bounds let most checks skip coal."""
    robot, checker, reference = robot_and_checkers
    queries = []
    for candidate in (SelfDistances(robot), reference):  # compiled (motion bounds) and numpy
        pruned = TrialMonitor(robot, candidate)
        full = TrialMonitor(robot, _FullQueryChecker(checker))
        queried = []
        original = pin.computeDistance

        def counting(*args):
            queried.append(1)
            return original(*args)

        pin.computeDistance = counting
        try:
            for q in _walk(robot, np.random.default_rng(int(step * 100)), 300, step):
                pruned.check(q)
                full.check(q)
            pruned.flush()  # the checks run in batches
            full.flush()
        finally:
            pin.computeDistance = original
        assert pruned.collision_metrics() == full.collision_metrics()
        assert len(queried) < 0.5 * 300 * len(checker.pairs)
        queries.append(len(queried) - 300 * len(checker.pairs))  # less the full checks'
    if step < 0.1:  # the motion bounds spare some of the sphere bounds' queries
        assert queries[0] < queries[1]
    if step > 0.1:
        assert full.collision_steps > 0  # the large steps reach contacts


@pytest.mark.parametrize("step", [0.003, 0.05])
def test_the_motion_bounds_stay_below_every_distance(robot_and_checkers, step):
    """Along a walk checked as the monitor checks it, a pair's bound (its sphere bound, or its
    last coal distance less how far its objects can have moved since) is at most its distance,
    and at most 0 in contact; and the motion bound is often the tighter one."""
    robot, _, _ = robot_and_checkers
    checker = SelfDistances(robot)  # its own motion state
    minima = [np.inf, np.inf]
    tighter = 0
    for q in _walk(robot, np.random.default_rng(int(step * 1000)), 150, step):
        bounds = np.array(checker.candidates(q, (np.inf, np.inf), motion=True)[0])
        distances = checker.distances(q)
        apart = distances > 0
        assert np.all(bounds[apart] <= distances[apart])
        assert np.all(bounds[~apart] <= 1e-9)
        tighter += int(np.sum(bounds > checker.pair_bounds(q) + 1e-9))
        closest = checker.clearances_within(q, *minima)  # queries some pairs: new origins
        minima = [min(minima[0], closest.arm_base), min(minima[1], closest.arm_arm)]
    assert tighter > 0


@pytest.mark.parametrize("step", [0.01, 0.2])
def test_a_scan_gives_the_answers_of_checking_each_configuration_in_turn(robot_and_checkers, step):
    """SelfDistances.scan (one kernel call per check that needs coal) against
    clearances_within at each configuration: the same minima, pairs and contacts, and the same
    motion state after."""
    robot, _, _ = robot_and_checkers
    Q = np.array(list(_walk(robot, np.random.default_rng(int(step * 100)), 300, step)))
    scanned, stepped = SelfDistances(robot), SelfDistances(robot)
    batch, one_by_one = RunningClearances(), RunningClearances()
    scanned.scan(Q[:170], batch)
    scanned.scan(Q[170:], batch)  # resumes where the last scan ended
    for q in Q:
        one_by_one.update(stepped.clearances_within(q, one_by_one.arm_base, one_by_one.arm_arm))
    assert vars(batch) == vars(one_by_one)
    assert np.array_equal(scanned._last_distance, stepped._last_distance)
    assert np.array_equal(scanned._travel, stepped._travel)
    assert np.isfinite(batch.arm_base) and (step < 0.1 or batch.contacts > 0)


def test_the_monitor_checks_in_batches_as_it_would_one_by_one():
    """Figures read between checks, a batch size that does not divide the checks: the same
    figures as one batch at the end."""
    robot = load_robot("mabi_mobile")
    Q = list(_walk(robot, np.random.default_rng(8), 60, 0.05))
    whole = TrialMonitor(robot, SelfDistances(robot))
    small = TrialMonitor(robot, SelfDistances(robot))
    small.BATCH = 7
    for k, q in enumerate(Q):
        whole.check(q)
        small.check(q)
        if k % 11 == 0:
            small.collision_metrics()  # a read runs the pending checks
    assert small.collision_metrics() == whole.collision_metrics()
    assert small.max_pitch_deg == whole.max_pitch_deg


def test_the_pitch_skipped_below_the_tilt_bound_is_still_the_maximum():
    """The monitor computes the pitch only where the base's tilt, which bounds it, could raise
    the maximum: the result is the maximum over every check all the same."""
    from wbmpc.model.lie import pitch_deg

    robot = load_robot("mabi_mobile")
    monitor = TrialMonitor(robot)
    rng = np.random.default_rng(8)
    expected = 0.0
    for _ in range(2000):
        rpy = rng.normal(0.0, [0.02, 0.03, 1.0])
        q = robot.initial_configuration().copy()
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs()
        monitor.check(q)
        expected = max(expected, abs(pitch_deg(q)))
    assert monitor.max_pitch_deg == expected > 1.0
