"""Where the controller runs: the Plant protocol, the kinematic, PyBullet and MuJoCo plants, state
estimation, coal collision checks, and the one closed loop over any plant."""

from .closed_loop import ClosedLoopResult, SimulationLog, run_closed_loop, simulate
from .estimator import PROFILES, NoiseProfile, StateEstimator
from .kinematic_plant import KinematicPlant
from .plant import Plant, PlantSample, period_us
from .recorder import MotionLog, Recorder, tracking_errors
from .trial_monitor import TrialMonitor

#: Names of the plants (``simulation.engine``, ``--sim``); the physics plants are imported on use
#: (MuJoCo is an optional extra: ``wbmpc[mujoco]``).
PLANT_NAMES = ("kinematic", "pybullet", "mujoco")

__all__ = ["Plant", "PlantSample", "period_us", "PLANT_NAMES", "KinematicPlant", "NoiseProfile",
           "PROFILES", "StateEstimator", "TrialMonitor", "Recorder", "MotionLog",
           "ClosedLoopResult", "run_closed_loop", "simulate",
           "SimulationLog", "tracking_errors"]
