"""No input crashes the tool: configs derived from a valid one by random mutations (wrong types,
out-of-range, empty, huge and non-finite numbers, degenerate vectors, unicode and control
characters, deleted and added keys) and raw binary files. ``validate`` and ``evaluate`` exit
with 0, 1, 2 or 3, never with a traceback, and within a time bound.

The search is derandomised (the same examples on every run, so CI is reproducible).
"""

import copy
import json
import time

import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbmpc.cli import main
from wbmpc.evaluation.yaml_loader import load_config_file

BASE = {
    "name": "prop",
    "solvers": ["riccati"],
    "mpc": {"horizon": 1.0, "steps": 10, "rate_hz": 100, "policy_rate_hz": 250, "terminal_weight": 50.0},
    "weights": {"end_effector": 10.0, "input": [1, 1, 1, 1, 1, 1, 1, 1]},
    "barrier": {"delta": 0.1},
    "simulation": {"engine": "kinematic", "seeds": [0]},
    "validation": {"collision": False},
    "recording": {"poses": 5},
    "gates": {"mu_pos_m": 0.01},
    "trajectories": [
        {"name": "dash", "approach_time": 0.3, "settle_time": 0.1, "tail_time": 0.1,
         "line": {"start": [0.0, 0.0, 0.0], "end": [0.0, -0.02, 0.01], "speed": 0.05, "ramp_time": 0.2}},
        {"name": "loop", "approach_time": 0.3, "settle_time": 0.1, "tail_time": 0.1,
         "circle": {"center": [0.0, 0.0, 0.0], "radius": 0.01, "axis_1": [0, 1, 0], "axis_2": [0, 0, 1],
                    "speed": 0.1, "ramp_time": 0.1}},
    ],
}


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for key, value in obj.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(obj, list):
        for i, value in enumerate(obj):
            yield from _paths(value, prefix + (i,))


PATHS = [p for p in _paths(BASE) if p]
ODD = [[], {}, "", "1e3", "no", "010", "ÿ🤖 ünïcode", "\x00\x01", "a" * 300, 1e308, -1e308, 5e-324,
       0, -0.0, 10 ** 30, -1, 2 ** 63, [0, 0, 0], [1e9, 1e9, 1e9], [float("nan")] * 3, True]
LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(-10 ** 15, 10 ** 15),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12), st.sampled_from(ODD),
    st.lists(st.floats(-1e3, 1e3), max_size=4),
)
MUTATIONS = st.lists(st.tuples(st.sampled_from(PATHS), st.sampled_from(["set", "delete", "add"]), LEAVES),
                     min_size=1, max_size=3)


def _mutate(base: dict, mutations) -> dict:
    data = copy.deepcopy(base)
    for path, action, value in mutations:
        parent = data
        try:
            for part in path[:-1]:
                parent = parent[part]
            last = path[-1]
            if action == "set":
                parent[last] = value
            elif action == "delete":
                del parent[last]
            elif isinstance(parent[last], dict):
                parent[last][f"extra_{len(parent[last])}"] = value
            elif isinstance(parent[last], list):
                parent[last].append(value)
            else:
                parent[last] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed the path
    return data


def _run(args, bound_s):
    tic = time.monotonic()
    result = CliRunner().invoke(main, args)
    elapsed = time.monotonic() - tic
    crashed = result.exception is not None and not isinstance(result.exception, SystemExit)
    assert not crashed, f"{args}: {type(result.exception).__name__}: {result.exception}\n{result.output}"
    assert "Traceback" not in result.output, result.output
    assert elapsed < bound_s, f"{args} took {elapsed:.1f} s"
    return result


@settings(max_examples=400, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutations=MUTATIONS)
def test_validate_never_crashes_on_a_mutated_config(tmp_path_factory, mutations):
    folder = tmp_path_factory.mktemp("validate")
    path = folder / "cfg.yaml"
    path.write_text(yaml.safe_dump(_mutate(BASE, mutations), allow_unicode=True), encoding="utf-8")
    result = _run(["validate", str(path)], bound_s=20)
    assert result.exit_code in (0, 2), result.output
    if result.exit_code == 2:
        assert "error: " in result.output and "cfg.yaml" in result.output


def test_a_yaml_alias_inside_its_own_anchor_is_exit_2_not_a_recursion(tmp_path):
    """What the mutation test found: ``name: &a [*a]`` (a list that contains itself)."""
    path = tmp_path / "cfg.yaml"
    path.write_text("name: &a\n- *a\ntrajectories:\n- name: x\n  line: {start: [0, 0, 0], "
                    "end: [0, 1, 0]}\n")
    result = _run(["validate", str(path)], bound_s=20)
    assert result.exit_code == 2
    assert "cfg.yaml:1:7: name[0]:" in result.output and "never ends" in result.output


@settings(max_examples=50, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(content=st.one_of(st.binary(max_size=300), st.text(max_size=300)))
def test_validate_never_crashes_on_garbage(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("garbage") / "cfg.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    result = _run(["validate", str(path)], bound_s=20)
    assert result.exit_code in (0, 2), result.output


def _small(path) -> bool:
    """Whether a valid config is quick enough to run here (at most ~20 s simulated in all)."""
    config = load_config_file(path).config
    trials = len(config.solvers) * len(config.simulation.seeds)
    simulated = trials * sum(t.duration for t in config.trajectories)
    return (simulated <= 20 and config.mpc.steps <= 40 and config.simulation.engine == "kinematic"
            and config.mpc.max_iterations <= 5)


@settings(max_examples=80, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutations=MUTATIONS)
def test_evaluate_never_crashes_on_a_mutated_config(tmp_path_factory, mutations):
    folder = tmp_path_factory.mktemp("evaluate")
    path = folder / "cfg.yaml"
    path.write_text(yaml.safe_dump(_mutate(BASE, mutations), allow_unicode=True), encoding="utf-8")
    if _run(["validate", str(path)], bound_s=20).exit_code != 0:
        # what validate refuses, evaluate refuses too, before running anything
        result = _run(["evaluate", str(path), "--out", str(folder / "out"), "--no-plots"], bound_s=20)
        assert result.exit_code == 2, result.output
        return
    if not _small(path):
        return  # valid, but too long to run here (the size limits are tested on their own)
    result = _run(["evaluate", str(path), "--out", str(folder / "out"), "--no-plots"], bound_s=120)
    assert result.exit_code in (0, 1, 3), result.output
    table = (folder / "out" / "table1.csv").read_text()
    assert table.count("\n") >= 2
    json.loads((folder / "out" / "provenance.json").read_text())


# --------------------------------------------------------------------------- scenes and sweeps
def _with_scene_and_sweep(cloud: str) -> dict:
    """BASE with one obstacle of each kind that needs no mesh file, a scanned cloud, and a
    sweep section of every kind's keys."""
    data = copy.deepcopy(BASE)
    data["environment"] = {"weight": 0.01, "margin": 0.05, "activation": 0.25, "obstacles": [
        {"name": "pillar", "shape": "cylinder", "size": [0.1, 1.5], "position": [1.5, 0.5, 0.75]},
        {"name": "shelf", "shape": "box", "size": [0.3, 0.8, 0.05], "position": [1.4, -0.6, 1.2],
         "rpy": [0.0, 0.0, 0.3]},
        {"name": "ball", "shape": "sphere", "size": [0.2], "position": [-1.5, 0.0, 0.5]},
        {"name": "scan", "shape": "points", "file": cloud, "voxel": 0.05, "position": [0.0, 2.0, 0.0]},
    ]}
    data["sweep"] = {"kind": "grid", "axes": [
        {"path": "weights.end_effector", "values": [1.0, 10.0]},
        {"path": "environment.margin", "values": [0.02, 0.05]}],
        "objectives": ["mu_pos_m"], "constraints": ["status == ok", "min_env_clearance_m >= 0.01"]}
    return data


def _cloud(folder) -> str:
    import numpy as np
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.3, 0.3, 400), rng.uniform(-0.05, 0.05, 400),
                              rng.uniform(0.0, 1.0, 400)])
    path = folder / "scan.npz"
    np.savez(path, points=points)
    return str(path)


_SCENE_PATHS = [p for p in _paths(_with_scene_and_sweep("scan.npz"))
                if p and p[0] in ("environment", "sweep")]
SCENE_MUTATIONS = st.lists(st.tuples(st.sampled_from(_SCENE_PATHS),
                                     st.sampled_from(["set", "delete", "add"]), LEAVES),
                           min_size=1, max_size=3)


@settings(max_examples=150, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutations=SCENE_MUTATIONS)
def test_validate_never_crashes_on_a_mutated_scene_or_sweep(tmp_path_factory, mutations):
    folder = tmp_path_factory.mktemp("scene")
    data = _mutate(_with_scene_and_sweep(_cloud(folder)), mutations)
    path = folder / "cfg.yaml"
    path.write_text(yaml.safe_dump(data, allow_unicode=True), encoding="utf-8")
    result = _run(["validate", str(path)], bound_s=30)
    assert result.exit_code in (0, 2), result.output
    if result.exit_code == 2:
        assert "error: " in result.output and "cfg.yaml" in result.output
    if result.exit_code == 0:
        from wbmpc.evaluation.sweep_points import count_points
        sweep = load_config_file(path).config.sweep
        if sweep is not None and count_points(sweep) <= 1:
            return  # a one-point sweep would run its trial
    sweep = _run(["sweep", str(path), "--out", str(folder / "out"), "--max-points", "1"], bound_s=30)
    assert sweep.exit_code == 2, sweep.output  # refused (or more points than 1) before running
    assert not (folder / "out").exists()
