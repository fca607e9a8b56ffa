"""wbmpc from a script: the public constructors, the defaults, and mistakes caught where they
are made (sizes checked when an object is built, a controller or plant used before its reset,
a reference without an end), with messages that say what would work."""

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import wbmpc
from wbmpc.costs import InputRegularization
from wbmpc.errors import SolverNotFoundError
from wbmpc.model import NodeKinematics
from wbmpc.solvers import RiccatiSolver


@pytest.fixture(scope="module")
def robot():
    return wbmpc.load_robot("mabi_mobile", initial_arm_configuration="spray_forward")


@pytest.fixture(scope="module")
def stroke(robot):
    # the bundled experiment's speed and ramps (configs/airbrush.yaml), a shorter stroke
    return wbmpc.tasks.line(robot, end=[0.0, -0.2, 0.0], speed=0.05, ramp_time=3.0,
                            approach_time=1.0, tail_time=0.2)


def test_import_wbmpc_loads_no_batch_tool_or_physics_library():
    code = ("import sys, wbmpc; print(' '.join(m for m in ('pandas', 'pydantic', 'matplotlib', "
            "'click', 'rich', 'pybullet', 'mujoco', 'dask') if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == ""


def test_every_object_defaults_to_the_compiled_kernels(robot):
    assert wbmpc.KinematicModel(robot).implementation == "compiled"
    assert NodeKinematics(robot, 3).compiled
    assert RiccatiSolver(5, robot.nv, robot.nu).compiled
    assert wbmpc.KinematicPlant(robot).model.compiled
    with wbmpc.use_implementation("reference"):
        assert wbmpc.KinematicModel(robot).implementation == "reference"


def test_the_paper_mpc_runs_from_a_script_and_tracks(robot, stroke):
    mpc = wbmpc.paper_mpc(robot, stroke, terminal_weight=50.0)
    assert list(mpc.costs) == ["end_effector", "joint_position", "base_collision", "input",
                               "joint_velocity"]
    assert (mpc.rate_hz, mpc.policy_rate_hz, mpc.ocp.horizon_steps, mpc.ocp.dt) == (100, 250, 20, 0.1)
    log = wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot))
    assert log.status == "ok" and log.times[-1] == pytest.approx(stroke.t_end, abs=0.02)
    start, end, _ = stroke.window()
    scored = (log.times >= start) & (log.times <= end)
    # the constant-speed part (measured: mean 1.2 mm, max 2.8 mm at its start, where the
    # approach's 1 s leaves some lag)
    assert scored.sum() > 50 and log.position_errors[scored].mean() < 1.5e-3
    assert log.position_errors[scored].max() < 3.5e-3


def test_cost_terms_are_found_reweighted_and_removed_by_name(robot, stroke):
    mpc = wbmpc.paper_mpc(robot, stroke)
    mpc.reset(0.0, robot.initial_configuration())
    X, U = mpc.plan.states, mpc.plan.inputs
    before = mpc.ocp.cost(X, U)
    mpc.costs["end_effector"].weight = 20.0
    assert mpc.costs.weights["end_effector"] == 20.0
    assert mpc.ocp.cost(X, U) != before  # the composed kernels use the new weight
    mpc.costs.set_weight("end_effector", 10.0)
    assert mpc.ocp.cost(X, U) == pytest.approx(before, rel=1e-12)
    with pytest.raises(KeyError, match="no cost term 'yaw'; terms: end_effector, joint_position"):
        mpc.costs["yaw"]
    with pytest.raises(ValueError, match="already in the sum"):
        mpc.costs.add("input", InputRegularization(1.0, np.ones(robot.nu)))
    removed = mpc.costs.remove("joint_velocity")
    assert "joint_velocity" not in mpc.costs and removed.name == "input_limits"
    with pytest.raises(ValueError, match="weight must be finite and >= 0"):
        mpc.costs["input"].weight = -1.0


def test_sizes_are_checked_when_an_object_is_built(robot, stroke):
    with pytest.raises(ValueError, match="6 values for the 8 inputs"):
        wbmpc.paper_costs(robot, stroke, input_weights=np.ones(6))
    mpc = wbmpc.paper_mpc(robot, stroke)
    with pytest.raises(ValueError, match="cost term 'short': .*R has 6 values for 8 inputs"):
        mpc.costs.add("short", InputRegularization(1.0, np.ones(6)))
    costs = wbmpc.CostSum({"short": InputRegularization(1.0, np.ones(6))})  # not bound yet
    with pytest.raises(ValueError, match="cost term 'short'"):
        wbmpc.make_ocp(robot, costs)
    with pytest.raises(ValueError, match="hard input bounds: 3 values for 8 inputs"):
        wbmpc.make_ocp(robot, wbmpc.paper_costs(robot, stroke),
                       hard_bounds=wbmpc.HardBounds(np.zeros(3) - 1, np.zeros(3) + 1))
    with pytest.raises(SolverNotFoundError, match="valid solvers: riccati, slq"):
        wbmpc.make_mpc(mpc.ocp, "ricatti")


def test_states_that_are_not_configurations_are_refused(robot, stroke):
    mpc = wbmpc.paper_mpc(robot, stroke)
    with pytest.raises(RuntimeError, match="call reset"):
        mpc.update(0.01, robot.initial_configuration())
    with pytest.raises(ValueError, match=r"x0: a configuration has 13 values .* got shape \(7,\)"):
        mpc.reset(0.0, robot.initial_configuration()[:7])
    q = robot.initial_configuration()
    q[3:7] = 0.0
    with pytest.raises(ValueError, match="quaternion .* has norm 0, not 1"):
        mpc.reset(0.0, q)
    q[3:7] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        mpc.reset(0.0, q)


def test_a_plant_used_before_its_reset_says_so(robot):
    plant = wbmpc.KinematicPlant(robot)
    for call in (plant.true_state, plant.measured_state, lambda: plant.advance_to(2000)):
        with pytest.raises(RuntimeError, match="call reset"):
            call()
    plant.reset(robot.initial_configuration())
    with pytest.raises(ValueError, match="a command has 8 values"):
        plant.command(np.zeros(6))


def test_a_reference_function_needs_no_attribute_and_an_end_only_to_simulate_to_it(robot):
    start = robot.end_effector_placement(robot.initial_configuration())

    def hold(t):
        return start

    mpc = wbmpc.paper_mpc(robot, hold)
    assert isinstance(mpc.reference, wbmpc.FunctionReference)
    with pytest.raises(ValueError, match="the reference has no end .* give a duration"):
        wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot))
    log = wbmpc.simulate(mpc, wbmpc.KinematicPlant(robot), duration=0.2)
    assert log.status == "ok" and log.position_errors.max() < 1e-3
    # the pose forms a function may return
    for pose in (start, start.homogeneous, (start.translation, start.rotation),
                 (start.translation, pin.Quaternion(start.rotation).coeffs())):
        reference = wbmpc.FunctionReference(lambda t, pose=pose: pose)
        p, R = reference.sample(np.array([0.0, 1.0]))
        np.testing.assert_allclose(p[1], start.translation, atol=1e-12)
        np.testing.assert_allclose(R[1], start.rotation, atol=1e-12)


def test_a_bad_reference_function_is_refused_when_it_is_given(robot):
    with pytest.raises(ValueError, match="at t = 0: give a pinocchio.SE3"):
        wbmpc.paper_mpc(robot, lambda t: 0.5)
    with pytest.raises(ValueError, match="fails at t = 0: ZeroDivisionError"):
        wbmpc.paper_mpc(robot, lambda t: 1 / t)
    with pytest.raises(ValueError, match="not a rotation matrix"):
        wbmpc.FunctionReference(lambda t: (np.zeros(3), 2 * np.eye(3)))
    with pytest.raises(TypeError, match="a reference is a wbmpc.tasks.Reference or a function"):
        wbmpc.paper_mpc(robot, 3.0)
