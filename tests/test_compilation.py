"""The warm-up before the trials: its helper process and the parts it builds on the reference
path (:mod:`wbmpc.evaluation.compilation`)."""

import multiprocessing as mp

from wbmpc.evaluation import ExperimentConfig
from wbmpc.evaluation import compilation
from wbmpc.evaluation.builders import build_controller, build_reference, build_robot
from wbmpc.jit import implementation, use_implementation


def _config():
    return ExperimentConfig.model_validate({
        "name": "warm", "recording": {"poses": 5},
        "trajectories": [{"name": "stroke", "approach_time": 0.5, "settle_time": 0.1,
                          "tail_time": 0.1, "line": {"start": [0, 0.02, 0], "end": [0, -0.02, 0],
                                                     "speed": 0.05}}]})


def test_the_helpers_controller_evaluates_by_reference_and_solves_compiled(monkeypatch):
    """The warm-up's helper builds its controller with the OCP's evaluation (cost and
    linearisation) on the reference path and everything else compiled, which it is there to
    compile; outside the block everything is compiled again."""
    monkeypatch.setenv("WBMPC_COMPILED", "1")
    config = _config()
    robot = build_robot(config)
    reference = build_reference(config.trajectories[0], robot, robot.initial_configuration())
    with use_implementation("reference", parts=["ocp_evaluation"]):
        assert implementation("ocp_evaluation") == "reference" and implementation() == "compiled"
        helper = build_controller(config, robot, reference, "riccati")
    main = build_controller(config, robot, reference, "riccati")
    assert helper.ocp.implementation == "reference" and not helper.ocp.kinematics.compiled
    assert helper.ocp.model.compiled
    assert helper.solver.riccati.compiled  # the kernels the helper is there to compile
    assert main.ocp.implementation == "compiled" and main.ocp.kinematics.compiled


def test_the_warm_up_stops_its_helper(monkeypatch):
    monkeypatch.setenv("WBMPC_COMPILED", "1")
    started = []
    real_start = compilation._start_helper

    def start(pairs):
        helper = real_start(pairs)
        started.append(helper)
        return helper

    monkeypatch.setattr(compilation, "_start_helper", start)
    assert compilation.warm_up([(_config(), "riccati")]) > 0
    if compilation._cores() >= 2:
        assert started[0] is not None and not started[0].is_alive()
    assert not [p for p in mp.active_children() if p in started]
