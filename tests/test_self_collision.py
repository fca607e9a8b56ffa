"""The self-collision cost: robot-robot signed distances, their gradients, the broad phase, the
config section and its checks, and the cost acting in closed loop."""

import numpy as np
import pinocchio as pin
import pytest
import yaml
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.evaluation.builders import build_robot
from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.evaluation.trial import run_trial
from wbmpc.model.robot import load_robot
from wbmpc.jit import use_implementation
from wbmpc.model.self_distances import SelfDistances
from wbmpc.resources import configs_dir

ROBOTS = ["mabi_mobile", "ur5_diffdrive", "panda_diffdrive"]


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_self_distances_on_both_paths_and_their_gradients_finite_differences(robot_name):
    """The compiled and the reference broad phase find the same pairs at the same distances;
    the horizon's distances are the checks' (one implementation); each gradient equals central
    differences along every tangent direction (1e-6 step): the base's six and every arm
    joint's column, both objects moving."""
    robot = load_robot(robot_name)
    distances = SelfDistances(robot)
    with use_implementation("reference"):
        checker = SelfDistances(robot)
    assert distances.compiled and not checker.compiled
    assert distances.pairs == checker.pairs
    rng = np.random.default_rng(3)
    q0 = robot.initial_configuration()
    errors, eps = [], 1e-6
    for _ in range(4):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.5, robot.nv))
        np.testing.assert_array_equal(distances.distances(q), checker.distances(q))
        node, values, gradients, pair = distances.horizon(q[None])
        reference = checker.horizon(q[None])
        np.testing.assert_array_equal(pair, reference[3])
        np.testing.assert_array_equal(values, distances.distances(q)[pair])
        assert np.abs(gradients - reference[2]).max() < 1e-12
        # the 20 closest pairs that are not touching (there, EPA's tolerance rules)
        chosen = [i for i in np.argsort(values) if values[i] > 0.005][:20]
        steps = np.vstack([np.eye(robot.nv), -np.eye(robot.nv)]) * eps
        Q = np.array([pin.integrate(robot.model, q, step) for step in steps])
        moved_node, moved_values, _, moved_pair = distances.horizon(Q, gradients=False)
        table = np.full((len(Q), len(distances.pairs)), np.nan)
        table[moved_node, moved_pair] = moved_values
        for i in chosen:
            fd = (table[:robot.nv, pair[i]] - table[robot.nv:, pair[i]]) / (2 * eps)
            errors.append(np.abs(fd - gradients[i]).max())
    errors = np.array(errors)
    # GJK on cylinders converges to ~1e-10 m (over a 2e-6 step: 5e-5), and where hull faces lie
    # parallel the witness point is not unique (UR5: 2e-5)
    assert len(errors) >= 40 and errors.max() < 1e-4 and np.median(errors) < 2e-6


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_the_broad_phase_never_drops_a_pair_within_the_cutoff(robot_name):
    robot = load_robot(robot_name)
    distances = SelfDistances(robot)
    rng = np.random.default_rng(5)
    q0 = robot.initial_configuration()
    Q = np.array([pin.integrate(robot.model, q0, rng.normal(0, 0.6, robot.nv)) for _ in range(21)])
    every = np.array([distances.distances(q) for q in Q])
    distances.cutoff = 0.08
    node, values, _, pair = distances.horizon(Q, gradients=False)
    expected = sorted(zip(*np.nonzero(every < 0.08)))
    assert sorted(zip(node, pair)) == expected and len(expected) > 10
    np.testing.assert_allclose(values, every[node, pair], atol=1e-9)


def _hold_config(self_collision: dict | None) -> ExperimentConfig:
    """The MabiMobile holding its end effector, the wrist bent to 31 mm from the forearm."""
    data = yaml.safe_load((configs_dir() / "goal_ocs2.yaml").read_text())
    data.update(name="hold", solvers=["riccati"], end_effector_frame="ENDEFFECTOR",
                initial_arm_configuration=[0.0, -1.5707963268, -1.5707963268, 0.0, -2.19, 0.0],
                recording={"poses": 20, "motion_hz": 10})
    data.pop("gates")
    data["trajectories"] = [{"name": "hold", "frame": "relative", "tail_time": 0.5,
                             "goal": {"position": [0, 0, 0], "time_limit": 3.0}}]
    if self_collision:
        data["self_collision"] = self_collision
    return ExperimentConfig.model_validate(data)


def test_the_self_collision_cost_pushes_a_pair_out_of_its_margin():
    """The forearm and wrist start 31 mm apart; a 45 mm margin: with the cost the MPC bends the
    wrist away past the margin (end effector tracking gives way), without it the pair stays."""
    pair = ("FOREARM_0", "WRIST_2_0")
    start, final = {}, {}
    for name, settings in (("off", None), ("on", {"weight": 1.0, "margin": 0.045, "activation": 0.08})):
        config = _hold_config(settings)
        result = run_trial(config, config.trajectories[0], "riccati")
        assert result.status == "ok"
        distances = SelfDistances(build_robot(config))
        values = [distances.distances(q)[distances.pairs.index(pair)] for q in result.motion_states]
        start[name], final[name] = values[0], values[-1]
    assert start["off"] == start["on"] < 0.045 - 0.01  # the premise: well inside the margin
    assert abs(final["off"] - start["off"]) < 1e-3
    assert final["on"] > 0.045


def test_a_self_collision_margin_the_robot_starts_inside_is_exit_2(tmp_path):
    data = yaml.safe_load((configs_dir() / "goal_ocs2_ur5.yaml").read_text())
    data["self_collision"] = {"margin": 0.02}
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 2, result.output
    assert "self_collision.margin: 0.02 m exceeds the distance of" in result.output
    assert "use a margin below 0.01" in result.output
    data["self_collision"] = {"margin": 0.005, "activation": 0.03}
    path.write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 0, result.output
    data["self_collision"] = {"margin": 0.05, "activation": 0.03}
    path.write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 2 and "activation (0.03 m) must exceed margin (0.05 m)" in result.output
