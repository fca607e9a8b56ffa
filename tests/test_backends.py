"""QP backends: agreement with the Riccati recursion, hard limits, failure semantics, registry."""

import base64
import hashlib
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.errors import SolverNotFoundError, SolverUnavailableError
from wbmpc.evaluation.builders import build_ocp, build_reference
from wbmpc.solvers import (RiccatiSolver, QPSettings, SolverSettings,
                           check_solver, make_solver, registered_solvers)
from wbmpc.solvers.active_set import active_set_kernels
from wbmpc.solvers.qp.transcription import QPData, SparseTranscription, validate_qp
from wbmpc.evaluation.trial import run_trial
from wbmpc.jit import use_implementation


def built(which, build):
    """``build()`` with the objects it constructs on the ``which`` path."""
    with use_implementation(which):
        return build()

#: The open-source backends of wbmpc[all-solvers]: with WBMPC_REQUIRE_BACKENDS=1 (CI) one that
#: cannot run here fails the suite instead of skipping.
OPEN_SOURCE = {"proxqp", "piqp", "osqp", "clarabel", "scs", "qpalm", "highs", "cvxopt", "kvxopt",
               "daqp", "quadprog", "ecos", "pyqpmad", "proxqp-native", "piqp-native",
               "piqp-multistage", "hpipm", "hpipm-casadi"}
REQUIRE_BACKENDS = os.environ.get("WBMPC_REQUIRE_BACKENDS") == "1"


def _backend_params():
    """Every registered QP backend as a test parameter; one that cannot run here is a skip
    naming why (its install hint), unless CI requires it (then the test runs and fails on the
    SolverUnavailableError that says what is missing)."""
    params = []
    for entry in registered_solvers():
        if entry.kind not in ("qpsolvers", "native"):
            continue
        skip = not entry.usable and not (REQUIRE_BACKENDS and entry.name in OPEN_SOURCE)
        marks = [pytest.mark.skip(reason=f"{entry.name} is {entry.reason}")] if skip else []
        params.append(pytest.param(entry.name, marks=marks, id=entry.name))
    return params


QP_BACKENDS = [e.name for e in registered_solvers() if e.usable and e.inequalities]


class Agreement(NamedTuple):
    """How closely a backend reproduces the exact solution: the LQ's first input step (states:
    10x) against Riccati, the steps of a QP with binding hard bounds against an active-set
    solver's and how far they may cross the bounds, the closed loop's position errors [m] and
    rotation errors [deg] against the Riccati trial's."""

    lq: float = 1e-7
    hard: float = 1e-6
    bound_violation: float = 1e-8
    loop_position_m: float = 1e-7
    loop_rotation_deg: float = 5e-6


#: Backends that converge less far than the others (the default holds the rest; measured on
#: the tests' problems: 1.6e-8 in the LQ step, 4e-8 with hard bounds, 8e-10 across a bound,
#: 9e-9 m and 2.3e-7 deg in the loop at most). ECOS solves the QP as a second-order cone
#: program (3e-6 in the step, 7e-4 with hard bounds, 3e-8 across one); HiGHS's active-set QP
#: on the condensed form stops short (9e-8 in the step, 1e-6 with hard bounds, 1e-5 m and
#: 7e-4 deg in the loop).
AGREEMENT = {"ecos": Agreement(lq=3e-5, hard=3e-3, bound_violation=1e-7),
             "highs": Agreement(lq=1e-6, hard=1e-5, loop_position_m=1e-4, loop_rotation_deg=5e-3)}

#: The nine backends a full install (wbmpc[all-solvers]) must offer.
REQUIRED = ["riccati", "slq", "proxqp", "piqp", "osqp", "clarabel", "daqp", "quadprog", "highs"]


def _config(**extra):
    return ExperimentConfig.model_validate({
        "name": "unit", "mpc": {"horizon": 2.0, "steps": 20},
        "trajectories": [{"name": "line", "approach_time": 0.5, "settle_time": 0.0,
                          "line": {"start": [0.0, 0.1, 0.05], "end": [0.0, -0.3, 0.1],
                                   "speed": 0.2, "ramp_time": 0.5}}],
        **extra,
    })


def _lq(mabi, config, U_scale=0.1, seed=0):
    x0 = mabi.initial_configuration()
    ocp = build_ocp(config, mabi, build_reference(config.trajectories[0], mabi, x0))
    ocp.set_time(0.7)
    rng = np.random.default_rng(seed)
    U = U_scale * rng.standard_normal((ocp.horizon_steps, ocp.nu))
    X = ocp.rollout(x0, U)
    X[1:, 7:] += 0.02 * rng.standard_normal((ocp.horizon_steps, 6))  # non-zero defects
    return ocp, ocp.linearize(X, U, x0), X, U


def test_full_install_offers_the_required_solvers():
    usable = {e.name for e in registered_solvers() if e.usable}
    missing = [name for name in REQUIRED if name not in usable]
    assert not missing, f"not usable here: {missing} (install wbmpc[all-solvers])"


@pytest.mark.parametrize("backend", _backend_params())
def test_backend_matches_riccati_on_the_lq_subproblem(mabi, backend):
    ocp, lq, _, _ = _lq(mabi, _config())
    reference = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu).solve(lq.copy())
    dU0, dX_ref = reference.dU[0].copy(), reference.dX.copy()
    solver = make_solver(backend, ocp, SolverSettings())
    solution = solver.solve_lq(lq)
    tol = AGREEMENT.get(backend, Agreement()).lq
    assert np.abs(dU0).max() > 1e-3  # a non-trivial step
    np.testing.assert_allclose(solution.dU[0], dU0, atol=tol, rtol=0)
    np.testing.assert_allclose(solution.dX, dX_ref, atol=10 * tol, rtol=0)
    # the policy's gains come from the same LQ data, whichever backend solved it
    np.testing.assert_allclose(solution.K, reference.K, atol=1e-12)


@pytest.mark.parametrize("form", ["sparse", "condensed"])
def test_forced_qp_form_gives_the_same_step(mabi, form):
    cfg = _config()
    ocp, lq, _, _ = _lq(mabi, cfg)
    reference = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu).solve(lq.copy())
    settings = SolverSettings(qp=QPSettings(form=form))
    solver = make_solver("proxqp", ocp, settings)
    assert solver.transcription.form == form
    np.testing.assert_allclose(solver.solve_lq(lq).dU, reference.dU, atol=1e-6)


def _hard_config():
    return _config(limits={"input": "hard", "joint_position": "hard"})


def _hard_lq(mabi):
    """An OCP with hard limits and an LQ subproblem where they bind: the start far from the
    reference (fast motions wanted: input bounds bind) with the arm displaced so that the
    unconstrained step leaves the joint range."""
    cfg = _hard_config()
    x0 = mabi.initial_configuration()
    ocp = build_ocp(cfg, mabi, build_reference(cfg.trajectories[0], mabi, x0))
    ocp.set_time(0.7)
    xs = x0.copy()
    xs[0] -= 0.8
    xs[1] += 0.3
    xs[7:] += 0.4
    xs[8] = -0.03
    U = np.zeros((ocp.horizon_steps, ocp.nu))
    return ocp, ocp.linearize(ocp.rollout(xs, U), U, xs)


def test_hard_limits_are_active_and_all_inequality_backends_agree(mabi):
    ocp, lq = _hard_lq(mabi)
    hb = ocp.hard_bounds
    unconstrained = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu).solve(lq.copy())
    assert (np.abs(unconstrained.dU) > hb.input_upper).sum() >= 3
    dq = unconstrained.dX[1:, -6:]
    assert ((dq > lq.dq_upper[1:] + 0.05) | (dq < lq.dq_lower[1:] - 0.05)).any()
    solutions = {}
    for backend in QP_BACKENDS:
        solver = make_solver(backend, ocp, SolverSettings())
        sol = solver.solve_lq(lq)
        solutions[backend] = (sol.dU.copy(), sol.dX.copy())
    # the reference: an active-set solver's exact solution (quadprog, or daqp)
    dU_ref, dX_ref = solutions["quadprog" if "quadprog" in solutions else "daqp"]
    active_u = np.isclose(dU_ref, hb.input_upper, atol=1e-6) | np.isclose(dU_ref, hb.input_lower, atol=1e-6)
    active_q = np.isclose(dX_ref[1:, -6:], lq.dq_upper[1:], atol=1e-6) | \
        np.isclose(dX_ref[1:, -6:], lq.dq_lower[1:], atol=1e-6)
    assert active_u.sum() >= 3 and active_q.sum() >= 1, "the bounds must bind"
    for backend, (dU, dX) in solutions.items():
        agreement = AGREEMENT.get(backend, Agreement())
        slack = agreement.bound_violation
        assert np.all(dU <= hb.input_upper + slack) and np.all(dU >= hb.input_lower - slack), backend
        assert np.all(dX[1:, -6:] <= lq.dq_upper[1:] + slack), backend
        assert np.all(dX[1:, -6:] >= lq.dq_lower[1:] - slack), backend
        np.testing.assert_allclose(dU, dU_ref, atol=agreement.hard, rtol=0, err_msg=backend)


def test_hard_limits_refuse_solvers_without_inequalities(mabi):
    cfg = _hard_config()
    ocp, _, _, _ = _lq(mabi, cfg)
    with pytest.raises(SolverUnavailableError, match="cannot enforce hard limits.*piqp"):
        make_solver("riccati", ocp, SolverSettings())


def test_validation_catches_bad_qps_before_the_backend():
    n = 3
    good = dict(P=np.eye(n), q=np.zeros(n), lb=-np.ones(n), ub=np.ones(n))
    validate_qp(QPData(**good))
    cases = {
        "lower bound > upper bound": dict(good, lb=np.array([0.0, 2.0, 0.0])),
        "P has shape": dict(good, P=np.eye(n + 1)),
        "cost is not finite": dict(good, q=np.array([0.0, np.nan, 0.0])),
        "G has shape": dict(good, G=np.ones((2, n + 1)), h=np.ones(2)),
        "not finite": dict(good, A=np.ones((1, n)), b=np.array([np.inf])),
    }
    from wbmpc.errors import NoSolutionError
    for message, data in cases.items():
        with pytest.raises(NoSolutionError, match=message) as info:
            validate_qp(QPData(**data))
        assert info.value.status == "qp_invalid"


def test_sparse_pattern_is_fixed_across_updates(mabi):
    cfg = _hard_config()
    ocp, lq, X, U = _lq(mabi, cfg)
    tr = SparseTranscription(ocp.horizon_steps, ocp.nx, ocp.nu, True, 6)
    qp = tr.update(lq)
    P, A = qp.P, qp.A
    indices = (P.indices.copy(), P.indptr.copy(), A.indices.copy(), A.indptr.copy())
    lq2 = ocp.linearize(X, 0.5 * U, ocp.robot.initial_configuration())
    qp2 = tr.update(lq2)
    assert qp2.P is P and qp2.A is A  # refreshed in place
    for before, after in zip(indices, (P.indices, P.indptr, A.indices, A.indptr)):
        np.testing.assert_array_equal(before, after)
    # dense check of the refreshed values against the LQ data
    nx, nu = ocp.nx, ocp.nu
    Pd = P.toarray()
    np.testing.assert_allclose(Pd[:nx, :nx], lq2.Q[0])
    np.testing.assert_allclose(Pd[nx:nx + nu, :nx], lq2.S[0])
    np.testing.assert_allclose(A.toarray()[nx:2 * nx, :nx], -lq2.A[0])


STROKE = {
    "name": "stroke", "mpc": {"terminal_weight": 50.0}, "recording": {"poses": 30},
    "trajectories": [{"name": "stroke", "approach_time": 1.0, "settle_time": 0.5, "tail_time": 0.2,
                      "line": {"start": [0.0, 0.05, 0.0], "end": [0.0, -0.05, 0.0],
                               "speed": 0.05, "ramp_time": 1.0}}],
}


@pytest.fixture(scope="module")
def riccati_stroke(mabi):
    cfg = ExperimentConfig.model_validate(STROKE)
    return run_trial(cfg, cfg.trajectories[0], "riccati", robot=mabi)


@pytest.mark.parametrize("backend", _backend_params())
def test_closed_loop_with_every_backend_matches_riccati(mabi, backend, riccati_stroke):
    """Same QPs, same closed loop: every backend reproduces the Riccati trial's errors."""
    cfg = ExperimentConfig.model_validate(STROKE)
    trial = run_trial(cfg, cfg.trajectories[0], backend, robot=mabi)
    assert trial.status == "ok"
    assert trial.qp_failures == 0
    agreement = AGREEMENT.get(backend, Agreement())
    np.testing.assert_allclose(trial.position_errors, riccati_stroke.position_errors, rtol=0,
                               atol=agreement.loop_position_m)
    np.testing.assert_allclose(trial.rotation_errors, riccati_stroke.rotation_errors, rtol=0,
                               atol=agreement.loop_rotation_deg)


def test_failed_qps_are_counted_and_the_trial_goes_on_degraded(mabi):
    # a time limit no solve can meet: every QP is discarded, the MPC keeps its previous plan;
    # the trial runs to its end, and its status says the figures are not the controller's
    cfg = ExperimentConfig.model_validate({**STROKE, "mpc": {"qp": {"time_limit_s": 1e-9}}})
    trial = run_trial(cfg, cfg.trajectories[0], "daqp", robot=mabi)
    assert trial.status == "degraded"
    assert trial.qp_failures == len(trial.update_ms) > 100
    lenient = ExperimentConfig.model_validate({**STROKE, "mpc": {"qp": {"time_limit_s": 1e-9}},
                                               "gates": {"degraded_share": 1.0}})
    assert run_trial(lenient, lenient.trajectories[0], "daqp", robot=mabi).status == "ok"


def test_registry_errors_name_the_fix(monkeypatch):
    with pytest.raises(SolverNotFoundError, match="valid solvers: .*riccati"):
        check_solver("no-such-solver")
    # a known backend that is not installed names its extra
    import wbmpc.solvers.registry as registry
    entries = {e.name: e for e in registered_solvers()}
    gone = [e for e in entries.values() if e.kind == "qpsolvers" and not e.usable and "wbmpc[" in e.reason]
    if not gone:  # everything installed: fake a missing one
        import dataclasses
        fake = dataclasses.replace(entries["osqp"], usable=False, factory=None,
                                   reason=registry._install_hint("osqp", "osqp"))
        monkeypatch.setitem(registry._registry(), "osqp", fake)
        gone = [fake]
    with pytest.raises(SolverUnavailableError, match=r"pip install 'wbmpc\[\w+\]'"):
        check_solver(gone[0].name)


def test_solvers_command_lists_backends():
    result = CliRunner().invoke(main, ["solvers", "--format", "json"])
    assert result.exit_code == 0, result.output
    listed = {e["name"]: e for e in json.loads(result.output)}
    for name in REQUIRED:
        assert listed[name]["usable"], name
    assert listed["riccati"]["inequalities"] is False
    assert listed["piqp-native"]["inequalities"] is True


# ------------------------------------------------------------------ plugins
PLUGIN_MODULE = '''
from wbmpc.solvers import SQPSolver


class DemoSolver(SQPSolver):
    """A third-party solver: the built-in SQP under another name."""

    description = "demo plugin solver"
'''


def _wheel(tmp_path, module=PLUGIN_MODULE, name="wbmpc_demo_plugin",
           entry="demo = wbmpc_demo_plugin:DemoSolver"):
    """A minimal wheel (a zip with a dist-info) declaring a `wbmpc.solvers` entry point."""
    version = "0.1"
    dist = f"{name}-{version}.dist-info"
    files = {
        f"{name}.py": module,
        f"{dist}/METADATA": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n",
        f"{dist}/WHEEL": "Wheel-Version: 1.0\nGenerator: wbmpc-tests\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
        f"{dist}/entry_points.txt": f"[wbmpc.solvers]\n{entry}\n",
    }
    record = []
    for path, text in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(text.encode()).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(text.encode())}")
    record.append(f"{dist}/RECORD,,")
    files[f"{dist}/RECORD"] = "\n".join(record) + "\n"
    path = tmp_path / f"{name}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(path, "w") as zf:
        for p, text in files.items():
            zf.writestr(p, text)
    return path


def test_plugin_distribution_is_listed_and_used(tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                    "--target", str(target), str(_wheel(tmp_path))], check=True)
    import os
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")]))
    listed = subprocess.run([sys.executable, "-m", "wbmpc.cli", "solvers", "--format", "json"],
                            env=env, capture_output=True, text=True, check=True)
    entries = {e["name"]: e for e in json.loads(listed.stdout)}
    assert entries["demo"]["kind"] == "plugin" and entries["demo"]["usable"]
    import yaml
    cfg = tmp_path / "stroke.yaml"
    cfg.write_text(yaml.safe_dump({**STROKE, "solvers": ["demo"]}))
    run = subprocess.run([sys.executable, "-m", "wbmpc.cli", "evaluate", str(cfg), "--out",
                          str(tmp_path / "out")], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    import pandas as pd
    table = pd.read_csv(tmp_path / "out" / "table1.csv")
    assert list(table["solver"]) == ["demo"] and list(table["status"]) == ["ok"]


def test_compare_writes_one_row_per_solver(tmp_path):
    import pandas as pd
    import yaml
    cfg = tmp_path / "stroke.yaml"
    cfg.write_text(yaml.safe_dump(STROKE))
    result = CliRunner().invoke(main, ["compare", str(cfg), "--solvers", "riccati,daqp,piqp-native",
                                       "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(tmp_path / "solvers.csv")
    assert list(table["solver"]) == ["riccati", "daqp", "piqp-native"]
    assert (table["usable"]).all() and (table["trials"] == 1).all() and (table["failures"] == 0).all()
    assert (table["worst_mu_pos_m"] < 1e-2).all()
    assert (table["qp_ms_median"] > 0).all()
    # the three solve the same QPs: the same closed loop to well below the error itself
    assert table["worst_mu_pos_m"].max() - table["worst_mu_pos_m"].min() < 1e-5


# ----------------------------------------------------------------------------- active-set gains
@pytest.mark.parametrize("backend", ["clarabel", "piqp-native", "hpipm"])
def test_active_set_gains_are_the_qp_solutions_sensitivity(mabi, backend):
    """With hard bounds active, the policy's gains are the derivative of the QP's solution
    with respect to the initial state: central finite differences of the QP solution in each
    tangent direction of dx_0 satisfy d dU_k = K_k d dX_k at every stage (the active set does
    not change under the 1e-6 perturbation), and they differ from the unconstrained Riccati
    gains where bounds are active. Without active bounds the gains are Riccati's (above)."""
    ocp, lq = _hard_lq(mabi)
    solver = make_solver(backend, ocp, SolverSettings(qp=QPSettings(eps_abs=1e-11)))
    solution = solver.solve_lq(lq.copy())
    K = solution.K.copy()
    assert solver.diagnostics.active_inputs + solver.diagnostics.active_joints >= 4
    unconstrained = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu).solve(lq.copy()).K.copy()
    assert np.abs(K - unconstrained).max() > 1e-2  # the active set changes the feedback
    eps = 1e-6
    dU_dx, dX_dx = [], []
    for i in range(ocp.nx):
        steps = []
        for sign in (1.0, -1.0):
            perturbed = lq.copy()
            perturbed.dx0 = lq.dx0 + sign * eps * np.eye(ocp.nx)[i]
            s = solver.solve_lq(perturbed)
            steps.append((s.dU.copy(), s.dX.copy()))
        dU_dx.append((steps[0][0] - steps[1][0]) / (2 * eps))
        dX_dx.append((steps[0][1] - steps[1][1]) / (2 * eps))
    dU_dx = np.stack(dU_dx, axis=-1)  # (N, nu, nx): d dU_k / d dx_0
    dX_dx = np.stack(dX_dx, axis=-1)  # (N+1, nx, nx)
    predicted = np.einsum("kij,kjl->kil", K, dX_dx[:-1])
    np.testing.assert_allclose(dU_dx, predicted, atol=1e-4 * max(1.0, np.abs(dU_dx).max()))
    np.testing.assert_allclose(dX_dx[0], np.eye(ocp.nx), atol=1e-6)
    # the unconstrained gains predict a different response
    assert np.abs(np.einsum("kij,kjl->kil", unconstrained, dX_dx[:-1]) - dU_dx).max() > 1e-2


def test_compiled_active_set_gains_equal_the_reference(mabi):
    """The compiled active-set gains (separable rows: per-column pseudo-inverse and a
    principal submatrix of Quu; otherwise SVD) against the numpy reference (SVD at every
    stage) on the hard-limit LQ at clarabel's active set, and on the same LQ with the joint
    rows of B made dense, which takes the kernel's SVD path."""
    from wbmpc.solvers.active_set import active_bounds

    ocp, lq = _hard_lq(mabi)
    solution = make_solver("clarabel", ocp, SolverSettings()).solve_lq(lq.copy())
    inputs, joints = active_bounds(lq, solution.dX, solution.dU, 6)
    assert inputs.sum() >= 3 and joints.sum() >= 1
    joints[4, :2] = True  # two joints held together with an input bound at one stage
    inputs[4, 6] = True
    for label, problem in (("separable", lq), ("dense rows", lq.copy())):
        if label == "dense rows":
            problem.B[:, -6:, :] += 0.01 * np.arange(1, 9)  # every joint row drives every input
        riccati = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu)
        riccati.backward(problem)
        fast = built("compiled", active_set_kernels).gains(problem, riccati.P, riccati.K, inputs, joints)
        reference = built("reference", active_set_kernels).gains(problem, riccati.P, riccati.K,
                                                                 inputs, joints)
        np.testing.assert_allclose(fast, reference, atol=1e-9 * np.abs(reference).max(), err_msg=label)
        assert np.abs(fast - riccati.K).max() > 1e-2, label


# ----------------------------------------------------------------------- QP backend plugins
EXAMPLE_PLUGIN = Path(__file__).resolve().parents[1] / "examples" / "wbmpc-osqp-native"

#: A quick lateral stroke (0.2 m/s) under OCS2-like hard limits (0.05 m/s base, 0.3 rad/s
#: joints): the input bounds bind.
HARD_STROKE = {
    **STROKE, "solvers": ["piqp-multistage"],
    "limits": {"input": "hard", "joint_position": "hard", "base_linear_velocity": 0.05,
               "arm_joint_velocity": 0.3},
    "trajectories": [{"name": "quick", "approach_time": 1.0, "settle_time": 0.3, "tail_time": 0.2,
                      "line": {"start": [0.0, 0.15, 0.0], "end": [0.0, -0.15, 0.0],
                               "speed": 0.2, "ramp_time": 0.5}}],
}


def test_the_example_qp_plugin_installs_lists_and_runs_in_compare(tmp_path):
    """examples/wbmpc-osqp-native, installed as a user would (pip, into a target, without
    build isolation), registers a QP backend through the `wbmpc.qp_backends` entry point:
    `wbmpc solvers` lists it as a usable qp-plugin with hard limits, and `wbmpc compare` runs
    it on a hard-limit stroke next to a built-in backend, with the same closed loop (both
    solve the QPs to 1e-9), its QP iterations and residuals reported."""
    import os
    import pandas as pd
    import yaml
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--target", str(target), str(EXAMPLE_PLUGIN)],
                   check=True, capture_output=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")]))
    listed = subprocess.run([sys.executable, "-m", "wbmpc.cli", "solvers", "--format", "json"],
                            env=env, capture_output=True, text=True, check=True)
    entry = {e["name"]: e for e in json.loads(listed.stdout)}["osqp-native"]
    assert entry["kind"] == "qp-plugin" and entry["usable"] and entry["inequalities"], entry
    cfg = tmp_path / "stroke.yaml"
    cfg.write_text(yaml.safe_dump(HARD_STROKE))
    run = subprocess.run([sys.executable, "-m", "wbmpc.cli", "compare", str(cfg), "--solvers",
                          "osqp-native,piqp-multistage", "--sim", "kinematic", "--out",
                          str(tmp_path / "out")], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    table = pd.read_csv(tmp_path / "out" / "solvers.csv").set_index("solver")
    assert list(table.index) == ["osqp-native", "piqp-multistage"]
    assert (table["success_rate"] == 1.0).all() and (table["failures"] == 0).all()
    assert (table["qp_iterations_median"] >= 1).all()
    assert (table["primal_residual_max"] < 1e-6).all() and (table["bound_violation_max"] < 1e-6).all()
    assert (table["active_share"] > 0).all()  # the limits bind
    assert abs(table["worst_mu_pos_m"].diff().iloc[-1]) < 1e-5
    assert (tmp_path / "out" / "plots" / "performance_profile.png").stat().st_size > 5000


def test_hard_limit_trials_keep_their_bounds_and_report_the_qp(tmp_path):
    """The hard-limit stroke in the kinematic plant with two kinds of backend (interior
    point, HPIPM): inputs within their bounds (the policy clips), joints within 1e-4 rad of
    theirs, and per backend the figures that tell backends apart. The config's own
    `solvers:` names one that cannot take hard limits: --solvers replaces it, so compare does
    not refuse the config for it (evaluate would)."""
    import pandas as pd
    import yaml
    cfg = tmp_path / "stroke.yaml"
    cfg.write_text(yaml.safe_dump({**HARD_STROKE, "solvers": ["riccati"]}))
    refused = CliRunner().invoke(main, ["evaluate", str(cfg), "--sim", "kinematic",
                                        "--out", str(tmp_path / "refused")])
    assert refused.exit_code == 2 and "cannot enforce hard limits" in refused.output
    result = CliRunner().invoke(main, ["compare", str(cfg), "--solvers", "piqp-multistage,hpipm",
                                       "--sim", "kinematic", "--out", str(tmp_path), "--no-plots"])
    assert result.exit_code == 0, result.output
    trials = pd.read_csv(tmp_path / "table1.csv")
    assert (trials["max_joint_limit_violation_rad"] <= 1e-4).all()
    table = pd.read_csv(tmp_path / "solvers.csv").set_index("solver")
    assert (table["input_active_share"] > 0).all()
    assert (table["qp_ms_sgm"] > 0).all() and (table["qp_ms_sgm"] <= table["mpc_step_ms_median"]).all()
    assert (table["duality_gap_max"] < 1e-5).all()
    records = [json.loads(line) for line in (tmp_path / "trials.jsonl").read_text().splitlines()]
    for record in records:
        assert record["qp"]["solved"] == record["qp"]["updates"] > 100


def test_shifted_geometric_mean_and_performance_profile_on_known_times():
    """The qpbenchmark measures on hand-made records: the shifted geometric mean of (1, 2, 4)
    ms is 2 ms without shift and exp(mean(log(t + s))) - s with one; the profile of a solver
    twice as slow as the other on every update reaches 1 at tau = 2, and a solver failing
    half its updates never rises above 0.5."""
    from wbmpc.evaluation.evaluate import performance_profile, shifted_geometric_mean
    assert shifted_geometric_mean([1.0, 2.0, 4.0], shift=0.0) == pytest.approx(2.0)
    expected = np.exp(np.mean(np.log(np.array([1.0, 2.0, 4.0]) + 0.1))) - 0.1
    assert shifted_geometric_mean([1.0, 2.0, 4.0, np.nan]) == pytest.approx(expected)
    times = np.linspace(1.0, 2.0, 10)

    def record(solver, factor, solved):
        return {"solver": solver, "config": "c", "trajectory": "t", "seed": 0, "sim": "kinematic",
                "series": {"qp_ms": (factor * times).tolist(), "qp_solved": solved}}

    records = [record("fast", 1.0, [1] * 10), record("slow", 2.0, [1] * 10),
               record("flaky", 1.5, [1, 0] * 5)]
    tau, profile = performance_profile(records, ["fast", "slow", "flaky"])
    at = {t: int(np.argmin(np.abs(tau - t))) for t in (1.0, 1.9, 2.0, 100.0)}
    assert profile["fast"][at[1.0]] == 1.0
    assert profile["slow"][at[1.9]] == 0.0 and profile["slow"][np.searchsorted(tau, 2.0)] == 1.0
    assert np.nanmax(profile["flaky"]) == 0.5


def _usable(name):
    return any(e.name == name and e.usable for e in registered_solvers())


@pytest.mark.skipif(not _usable("hpipm"), reason="needs casadi's libhpipm (wbmpc[hpipm])")
def test_hpipm_c_api_multipliers_solve_the_sparse_qps_kkt_system(mabi):
    """HPIPM on the stage-wise LQ, its multipliers mapped to the sparse form: stationarity
    ``P z + q + A^T y + z_box = 0`` and complementarity hold on the sparse QP built from the
    same LQ, and the stage-wise residual and duality gap equal the sparse form's."""
    from wbmpc.solvers.qp import duality_gap, primal_residual

    ocp, lq = _hard_lq(mabi)
    solver = make_solver("hpipm", ocp, SolverSettings())
    assert solver.transcription.form == "stagewise"
    solution = solver.solve_lq(lq)
    result = solver.last_result
    sparse = SparseTranscription(ocp.horizon_steps, ocp.nx, ocp.nu, True, 6, bounds_as_box=True)
    qp = sparse.update(lq)
    stationarity = qp.P @ result.x + qp.q + qp.A.T @ result.y + result.z_box
    assert np.abs(stationarity).max() < 1e-7
    assert np.abs(qp.A @ result.x - qp.b).max() < 1e-10
    lower, upper = result.x - qp.lb, qp.ub - result.x
    assert np.all(result.z_box[lower > 1e-5] >= -1e-7) and np.all(result.z_box[upper > 1e-5] <= 1e-7)
    assert np.abs(result.z_box).max() > 1e-3  # some bound binds, with a real multiplier
    diag = solver.diagnostics
    assert diag.active_inputs >= 3 and diag.active_joints >= 1
    assert diag.primal_residual == pytest.approx(primal_residual(qp, result.x), abs=1e-12)
    assert diag.duality_gap == pytest.approx(duality_gap(qp, result), abs=1e-9)
    assert diag.duality_gap < 1e-6
    # the compiled checks and diagnostics against their numpy reference
    from wbmpc.solvers.qp.transcription import StagewiseTranscription
    reference = built("reference", lambda: StagewiseTranscription(ocp.horizon_steps, ocp.nx,
                                                                  ocp.nu, True, 6))
    reference.update(lq)
    assert solver.transcription.implementation == "compiled"
    assert diag.primal_residual == pytest.approx(reference.primal_residual(result.x), rel=1e-9, abs=1e-15)
    # (the gap is a sum of O(100) terms cancelling to ~1e-12: equal to the sums' rounding)
    assert diag.duality_gap == pytest.approx(reference.duality_gap(result.x, result.y, result.z_box),
                                             abs=1e-10)
    # the compiled active set and bound violation against the reference
    from wbmpc.solvers.active_set import active_bounds
    inputs, joints = active_bounds(lq, solution.dX, solution.dU, 6)
    assert (diag.active_inputs, diag.active_joints) == (inputs.sum(), joints.sum())
    np.testing.assert_array_equal(solver._active_inputs, inputs)
    np.testing.assert_array_equal(solver._active_joints, joints)
    from wbmpc.solvers.active_set import bound_violation
    assert diag.bound_violation == bound_violation(lq, solution.dX, solution.dU, 6)
    # the same solution as HPIPM through CasADi (same engine, different interface)
    other = make_solver("hpipm-casadi", ocp, SolverSettings()).solve_lq(lq)
    np.testing.assert_allclose(solution.dU, other.dU, atol=1e-6)


@pytest.mark.skipif(not _usable("hpipm"), reason="needs casadi's libhpipm (wbmpc[hpipm])")
def test_hpipm_c_api_errors_name_the_library_and_the_argument(mabi, monkeypatch, tmp_path):
    from wbmpc.solvers.qp.hpipm_c import HpipmUnavailable

    ocp, lq = _hard_lq(mabi)
    with pytest.raises(ValueError, match="no solver argument 'no_such_arg'"):
        make_solver("hpipm", ocp, SolverSettings(qp=QPSettings(options={"no_such_arg": 1})))
    with pytest.raises(ValueError, match="unknown mode 'fast'.*speed_abs, speed, balance, robust"):
        make_solver("hpipm", ocp, SolverSettings(qp=QPSettings(options={"mode": "fast"})))
    tuned = make_solver("hpipm", ocp, SolverSettings(qp=QPSettings(options={"pred_corr": 1, "mode": "robust"})))
    assert tuned.solve_lq(lq).dU.shape == (ocp.horizon_steps, ocp.nu)
    missing = tmp_path / "libhpipm.so"
    monkeypatch.setenv("WBMPC_HPIPM_LIB", str(missing))
    with pytest.raises(HpipmUnavailable, match=str(missing)) as info:
        make_solver("hpipm", ocp, SolverSettings())
    assert isinstance(info.value, SolverUnavailableError)


def test_stagewise_validation_names_the_field():
    from wbmpc.control.lq_problem import LQProblem
    from wbmpc.errors import NoSolutionError
    from wbmpc.solvers.qp.transcription import _compiled_validate_lq, validate_lq

    N, nx, nu = 3, 2, 1
    good = dict(A=np.zeros((N, nx, nx)), B=np.zeros((N, nx, nu)), c=np.zeros((N, nx)),
                Q=np.zeros((N + 1, nx, nx)), q=np.zeros((N + 1, nx)), R=np.ones((N, nu, nu)),
                r=np.zeros((N, nu)), S=np.zeros((N, nu, nx)), dx0=np.zeros(nx),
                du_lower=-np.ones((N, nu)), du_upper=np.ones((N, nu)))
    validate_lq(LQProblem(**good))
    A = good["A"].copy()
    A[1, 0, 1] = np.nan
    upper = good["du_upper"].copy()
    upper[2, 0] = -2.0
    for message, data in {"LQ field A is not finite": dict(good, A=A),
                          r"du_lower > du_upper at stage 2, entry 0": dict(good, du_upper=upper)}.items():
        for check in (validate_lq, _compiled_validate_lq):
            with pytest.raises(NoSolutionError, match=message) as info:
                check(LQProblem(**data))
            assert info.value.status == "qp_invalid"
    _compiled_validate_lq(LQProblem(**dict(good, du_upper=np.full((N, nu), np.inf))))


@pytest.mark.skipif(not _usable("hpipm"), reason="needs casadi's libhpipm (wbmpc[hpipm])")
def test_hpipm_hot_start_keeps_the_closed_loop_and_saves_iterations():
    """The hard-limit stroke with HPIPM hot-started from the last QP's multipliers and with
    every QP started cold: the same closed loop (both solve to 1e-9), every QP solved, and
    the hot start needs fewer iterations per QP (on average: where no bound binds, one cold
    iteration already does)."""
    config = ExperimentConfig.model_validate(HARD_STROKE)
    results = {}
    for hot in (True, False):
        cfg = config.model_copy(update={"mpc": config.mpc.model_copy(update={
            "qp": config.mpc.qp.model_copy(update={"options": {"hot_start": hot}})})})
        results[hot] = run_trial(cfg, cfg.trajectories[0], "hpipm", sim="kinematic")
    hot, cold = results[True], results[False]
    for result in (hot, cold):
        assert result.status == "ok" and result.qp_failures == 0
    np.testing.assert_allclose(hot.position_errors, cold.position_errors, atol=1e-6)
    iterations = {key: r.qp_stats[:, 1].mean() for key, r in results.items()}
    assert iterations[True] < 0.8 * iterations[False], iterations


@pytest.mark.skipif(not _usable("hpipm"), reason="needs casadi's libhpipm (wbmpc[hpipm])")
def test_a_trial_that_errors_says_why_on_the_console(tmp_path):
    """A bad backend option fails the trial before its first MPC update; `wbmpc evaluate`
    exits 3 and names the reason next to the trial, not only in trials.jsonl."""
    import yaml
    bad = {**HARD_STROKE, "solvers": ["hpipm"], "mpc": {**HARD_STROKE.get("mpc", {}),
                                                        "qp": {"options": {"mode": "fast"}}}}
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(bad))
    result = CliRunner().invoke(main, ["evaluate", str(cfg), "--sim", "kinematic", "--out",
                                       str(tmp_path / "out"), "--no-plots"])
    assert result.exit_code == 3, result.output
    assert "trial error:" in result.output and "unknown mode 'fast'" in result.output
