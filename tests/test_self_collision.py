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
from wbmpc.model.self_distances import SelfDistances, segment_distances
from wbmpc.resources import configs_dir
from wbmpc.sim.collision_checker import CollisionChecker

ROBOTS = ["mabi_mobile", "ur5_diffdrive", "panda_diffdrive"]


def test_segment_distances_match_a_sampled_oracle():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(120, 4, 3))
    P[:20, 1] = P[:20, 0]  # first segment a point
    P[20:40, 3] = P[20:40, 2]  # second segment a point
    P[40:50, 1], P[40:50, 3] = P[40:50, 0], P[40:50, 2]  # two points
    P[50:60, 3] = P[50:60, 2] + 0.5 * (P[50:60, 1] - P[50:60, 0])  # parallel segments
    distances = segment_distances(P[:, 0], P[:, 1], P[:, 2], P[:, 3])
    u = np.linspace(0, 1, 400)
    for (p1, q1, p2, q2), d in zip(P, distances):
        a, b = p1 + np.outer(u, q1 - p1), p2 + np.outer(u, q2 - p2)
        sampled = np.linalg.norm(a[:, None] - b[None], axis=2).min()
        assert sampled - 1e-4 <= d <= sampled + 1e-12


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_self_distances_match_the_validation_and_their_gradients_finite_differences(robot_name):
    """The pairs are the validation's moving pairs at the same distances; each gradient equals
    central differences along every tangent direction (1e-6 step): the base's six and every
    arm joint's column, both objects moving."""
    robot = load_robot(robot_name)
    distances, checker = SelfDistances(robot), CollisionChecker(robot)
    assert distances.pairs == checker.pairs
    rng = np.random.default_rng(3)
    q0 = robot.initial_configuration()
    errors, eps = [], 1e-6
    for _ in range(4):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.5, robot.nv))
        np.testing.assert_allclose(distances.distances(q), checker.distances(q), atol=5e-6)
        node, values, gradients, pair = distances.horizon(q[None])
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
    final = {}
    for name, settings in (("off", None), ("on", {"weight": 1.0, "margin": 0.045, "activation": 0.08})):
        config = _hold_config(settings)
        result = run_trial(config, config.trajectories[0], "riccati")
        assert result.status == "ok"
        distances = SelfDistances(build_robot(config))
        values = [distances.distances(q)[distances.pairs.index(pair)] for q in result.motion_states]
        assert values[0] == pytest.approx(0.0311, abs=2e-4)
        final[name] = values[-1]
    assert abs(final["off"] - 0.0311) < 1e-3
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
