import numpy as np
import pinocchio as pin
import pytest

from wbmpc.evaluation.config import ExperimentConfig
from wbmpc.errors import SolverNotFoundError
from wbmpc.evaluation.builders import build_ocp, build_reference
from wbmpc.solvers import RiccatiSolver, SolverSettings, make_solver

from helpers import random_configuration


def _config(**mpc):
    return ExperimentConfig.model_validate({
        "name": "unit",
        "mpc": {"horizon": 1.0, "steps": 10, **mpc},
        "trajectories": [{"name": "line", "approach_time": 0.5, "settle_time": 0.0,
                          "line": {"start": [0.0, 0.1, 0.05], "end": [0.0, -0.3, 0.1], "speed": 0.2, "ramp_time": 0.5}}],
    })


@pytest.fixture
def ocp(mabi):
    cfg = _config()
    x0 = mabi.initial_configuration()
    ocp = build_ocp(cfg, mabi, build_reference(cfg.trajectories[0], mabi, x0))
    ocp.set_time(0.7)
    return ocp


def _dense_kkt_solution(lq):
    """Solve the LQ subproblem as one dense KKT system (the oracle for the Riccati recursion)."""
    N, nx, nu = lq.B.shape[0], lq.B.shape[1], lq.B.shape[2]
    nz = (N + 1) * nx + N * nu
    xi = lambda k: slice(k * nx, (k + 1) * nx)  # noqa: E731
    ui = lambda k: slice((N + 1) * nx + k * nu, (N + 1) * nx + (k + 1) * nu)  # noqa: E731
    H = np.zeros((nz, nz))
    g = np.zeros(nz)
    for k in range(N + 1):
        H[xi(k), xi(k)] = lq.Q[k]
        g[xi(k)] = lq.q[k]
    for k in range(N):
        H[ui(k), ui(k)] = lq.R[k]
        H[ui(k), xi(k)] = lq.S[k]
        H[xi(k), ui(k)] = lq.S[k].T
        g[ui(k)] = lq.r[k]
    C = np.zeros(((N + 1) * nx, nz))
    d = np.zeros((N + 1) * nx)
    C[:nx, xi(0)] = np.eye(nx)
    d[:nx] = lq.dx0
    for k in range(N):
        rows = slice((k + 1) * nx, (k + 2) * nx)
        C[rows, xi(k + 1)] = np.eye(nx)
        C[rows, xi(k)] = -lq.A[k]
        C[rows, ui(k)] = -lq.B[k]
        d[rows] = lq.c[k]
    K = np.block([[H, C.T], [C, np.zeros((C.shape[0], C.shape[0]))]])
    z = np.linalg.solve(K, np.concatenate([-g, d]))
    dX = z[: (N + 1) * nx].reshape(N + 1, nx)
    dU = z[(N + 1) * nx: nz].reshape(N, nu)
    return dX, dU


def test_riccati_matches_dense_kkt_on_an_lq_subproblem(mabi, ocp):
    rng = np.random.default_rng(0)
    U = rng.normal(scale=0.2, size=(ocp.horizon_steps, ocp.nu))
    X = ocp.rollout(mabi.initial_configuration(), U)
    X = np.array([pin.integrate(mabi.model, x, rng.normal(scale=0.02, size=ocp.nx)) for x in X])
    x0 = pin.integrate(mabi.model, X[0], rng.normal(scale=0.01, size=ocp.nx))
    lq = ocp.linearize(X, U, x0)
    assert lq.defect_norm > 1e-4  # a genuine multiple-shooting subproblem
    sol = RiccatiSolver(ocp.horizon_steps, ocp.nx, ocp.nu).solve(lq)
    dX, dU = _dense_kkt_solution(lq)
    np.testing.assert_allclose(sol.dU, dU, atol=1e-9 * max(1, np.abs(dU).max()))
    np.testing.assert_allclose(sol.dX, dX, atol=1e-9 * max(1, np.abs(dX).max()))
    # the gains are the sensitivity of the first input to the initial state
    lq2 = lq.copy()
    e = rng.normal(scale=1e-3, size=ocp.nx)
    lq2.dx0 = lq.dx0 + e
    _, dU2 = _dense_kkt_solution(lq2)
    np.testing.assert_allclose(dU2[0] - dU[0], sol.K[0] @ e, atol=1e-9)


def _reduced_gradient(ocp, x0, U, eps=1e-6):
    """dJ(rollout(x0, U))/dU by central differences."""
    g = np.zeros_like(U)
    for k in range(U.shape[0]):
        for i in range(U.shape[1]):
            Up, Um = U.copy(), U.copy()
            Up[k, i] += eps
            Um[k, i] -= eps
            g[k, i] = (ocp.cost(ocp.rollout(x0, Up), Up) - ocp.cost(ocp.rollout(x0, Um), Um)) / (2 * eps)
    return g


@pytest.mark.parametrize("solver_name", ["riccati", "slq"])
def test_solvers_converge_to_a_stationary_point_from_a_random_start(mabi, ocp, solver_name):
    rng = np.random.default_rng(1)
    x0 = random_configuration(mabi, rng, base_tilt=0.0)
    x0[7:] = np.asarray(mabi.spec.initial_arm_configuration) + rng.normal(scale=0.2, size=6)
    U0 = rng.normal(scale=0.3, size=(ocp.horizon_steps, ocp.nu))
    X0 = np.array([pin.integrate(mabi.model, x, rng.normal(scale=0.05, size=ocp.nx)) for x in ocp.rollout(x0, U0)])
    solver = make_solver(solver_name, ocp, SolverSettings(max_iterations=100, tolerance=1e-9, line_search=True))
    plan = solver.solve(x0, X0, U0)
    assert plan.status == "solved", plan
    assert plan.defect_norm < 1e-8
    initial_gradient = np.abs(_reduced_gradient(ocp, x0, U0)).max()
    gradient = np.abs(_reduced_gradient(ocp, x0, plan.inputs)).max()
    assert gradient < 1e-6 * max(1.0, initial_gradient), (gradient, initial_gradient)
    assert ocp.cost(ocp.rollout(x0, plan.inputs), plan.inputs) < ocp.cost(ocp.rollout(x0, U0), U0)


def test_sqp_and_slq_agree_at_convergence(mabi, ocp):
    x0 = mabi.initial_configuration()
    U0 = np.zeros((ocp.horizon_steps, ocp.nu))
    X0 = ocp.rollout(x0, U0)
    settings = SolverSettings(max_iterations=100, tolerance=1e-10, line_search=True)
    a = make_solver("riccati", ocp, settings).solve(x0, X0, U0)
    b = make_solver("slq", ocp, settings).solve(x0, X0, U0)
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-7)
    np.testing.assert_allclose(a.gains[0], b.gains[0], atol=1e-5)


def test_unknown_solver_lists_the_valid_names(ocp):
    with pytest.raises(SolverNotFoundError, match="riccati.*slq"):
        make_solver("fancy", ocp)


def test_the_core_is_not_mabi_specific_ur5_plan_converges(ur5):
    cfg = _config()
    x0 = ur5.initial_configuration()
    ocp = build_ocp(cfg, ur5, build_reference(cfg.trajectories[0], ur5, x0))
    ocp.set_time(1.0)
    U0 = np.zeros((ocp.horizon_steps, ocp.nu))
    plan = make_solver("riccati", ocp, SolverSettings(max_iterations=100, tolerance=1e-9, line_search=True)).solve(
        x0, ocp.rollout(x0, U0), U0)
    assert plan.status == "solved"
    assert np.abs(_reduced_gradient(ocp, x0, plan.inputs)).max() < 1e-6
    assert plan.cost < ocp.cost(ocp.rollout(x0, U0), U0)
