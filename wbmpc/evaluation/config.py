"""The schema of a YAML task config (pydantic v2): every key, its default, units and checks.

Every model forbids unknown keys and rejects NaN / infinity (:class:`~wbmpc.strict_model.StrictModel`).
Units are in the field descriptions; ``docs/config.md`` documents every key. Reading a file (with
line and column positions for errors) is :mod:`wbmpc.evaluation.yaml_loader`'s job.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from ..control.constraints import PENALTY
from .blocked import BLOCKED_TOLERANCE
from .sweep_config import SweepConfig
from ..costs.paper import (BASE_COLLISION_DELTA, BASE_COLLISION_MARGIN, BASE_COLLISION_SIGMA,
                           PAPER_DELTA, PAPER_WEIGHTS)
from ..sim import PLANT_NAMES
from ..sim.hardware import SOURCES, HardwareSections
from ..strict_model import StrictModel
from ..tasks.trajectories import APPROACH_TIME, LINE_SPEED, RAMP_TIME, SETTLE_TIME, TAIL_TIME

__all__ = [
    "ExperimentConfig",
    "TrajectoryConfig",
    "SimulationConfig",
    "MPCConfig",
    "WeightsConfig",
    "config_hash",
    "canonical_dump",
]

PositiveFloat = Annotated[float, Field(gt=0)]
#: The keys of the collision sections that make them hard constraints (docs/config.md).
PairConstraint = Annotated[Literal["soft", "hard"], Field(
    description="soft: the relaxed-barrier cost (weight, delta); hard: every pair within "
                "activation keeps the margin as a QP constraint")]
ConstraintRows = Annotated[int, Field(ge=1, le=200, description="hard: constraint rows per node "
                                                               "(the closest pairs)")]
SlackPenalty = Annotated[float, Field(gt=0, description="hard: L1 penalty of a constraint's "
                                                        "slack [cost per m]")]
Vector3 = tuple[float, float, float]

#: Size limits, checked before anything runs (each names its field in the error).
MAX_STEPS = 400            # shooting stages N
MAX_ITERATIONS = 1000      # solver iterations per update
MAX_POSES = 100_000        # recorded poses per trajectory
MAX_SEEDS = 1000
MAX_TRAJECTORIES = 1000
MAX_DURATION_S = 3600.0    # simulated time of one trajectory [s]
MAX_HORIZON_S = 60.0
MAX_SETTLE_S = 60.0


class LocatedErrors(ValueError):
    """Problems a model validator found, each with the key path below the model it is about
    (``problems``: ``(path, message)``; the YAML loader reports each at its own line)."""

    def __init__(self, problems: list[tuple[tuple, str]]):
        super().__init__("; ".join(message for _, message in problems))
        self.problems = problems


def _repeated_names(names: list[str], path: tuple, kind: str) -> list[tuple[tuple, str]]:
    """A problem at every item whose name an earlier item has."""
    seen: dict[str, int] = {}
    problems = []
    for i, name in enumerate(names):
        if name in seen:
            problems.append((path + (i, "name"), f"{kind} name {name!r} is also {kind} "
                                                 f"{seen[name]}'s: names must be unique"))
        seen.setdefault(name, i)
    return problems


class QPConfig(StrictModel):
    """Settings of the QP backends (ignored by riccati and slq); translated per backend."""

    form: Literal["auto", "sparse", "condensed"] = Field(
        "auto", description="QP transcription: the backend's natural form, or forced")
    eps_abs: PositiveFloat = Field(1e-9, description="absolute tolerance")
    eps_rel: float = Field(0.0, ge=0, description="relative tolerance")
    max_iter: int | None = Field(None, ge=1, description="iteration limit (None: backend default)")
    time_limit_s: PositiveFloat | None = Field(None, description="wall-time limit per QP [s]")
    options: dict[str, float | int | bool | str] = Field(
        default_factory=dict, description="backend-specific options, passed unchanged")


class LimitsConfig(StrictModel):
    """How each limit term is enforced: ``soft`` (the paper's relaxed barrier) or ``hard``
    (QP inequalities: needs an inequality-capable backend); and input limits tighter (or
    looser) than the robot's own, which then hold for the barrier, the QP bounds and the
    policy's clipping alike."""

    joint_position: Literal["soft", "hard"] = "soft"
    input: Literal["soft", "hard"] = "soft"
    base_linear_velocity: PositiveFloat | None = Field(
        None, description="|v| limit of the base [m/s] (default: the robot's)")
    base_angular_velocity: PositiveFloat | None = Field(
        None, description="|omega| limit of the base [rad/s] (default: the robot's)")
    arm_joint_velocity: PositiveFloat | None = Field(
        None, description="|qdot| limit of every arm joint [rad/s] (default: the robot's)")

    @property
    def any_hard(self) -> bool:
        return "hard" in (self.joint_position, self.input)


class MPCConfig(StrictModel):
    """Horizon, rates and solver iteration control of the MPC."""

    horizon: PositiveFloat = Field(2.0, le=MAX_HORIZON_S, description="prediction horizon T [s]")
    steps: int = Field(20, ge=1, le=MAX_STEPS, description="number of shooting stages N over the horizon")
    dt: PositiveFloat | None = Field(None, description="stage length [s]: sets steps = horizon / dt")
    rate_hz: PositiveFloat = Field(100.0, description="MPC replanning rate [Hz]")
    policy_rate_hz: PositiveFloat = Field(250.0, description="affine policy evaluation rate [Hz]")
    twist_frame: Literal["world", "base"] = "world"
    terminal_weight: float = Field(1.0, ge=0, description="weight of the last node's state cost")
    max_iterations: int = Field(1, ge=1, le=MAX_ITERATIONS,
                                description="solver iterations per MPC update (1 = RTI)")
    tolerance: PositiveFloat = 1e-6
    line_search: bool = False
    qp: QPConfig = QPConfig()

    @model_validator(mode="before")
    @classmethod
    def _steps_from_dt(cls, data):
        if isinstance(data, dict) and data.get("dt") is not None and "steps" not in data:
            horizon, dt = data.get("horizon", 2.0), data["dt"]
            if isinstance(horizon, (int, float)) and isinstance(dt, (int, float)) and dt > 0:
                steps = horizon / dt
                if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
                    raise ValueError(f"horizon {horizon} s is not a whole number of dt = {dt} s")
                if steps > MAX_STEPS:
                    raise ValueError(f"horizon / dt = {steps:.0f} stages; at most {MAX_STEPS}")
                data = dict(data, steps=int(round(steps)))
        return data

    @model_validator(mode="after")
    def _dt_matches(self):
        if self.dt is not None and abs(self.horizon / self.steps - self.dt) > 1e-9:
            raise ValueError(f"dt = {self.dt} s disagrees with horizon / steps = "
                             f"{self.horizon / self.steps:g} s (give one of steps, dt)")
        return self


class WeightsConfig(StrictModel):
    """The paper's lambda_0..3 and R (eq. 4); defaults are the paper's."""

    end_effector: float = Field(PAPER_WEIGHTS["end_effector"], ge=0)
    joint_position: float = Field(PAPER_WEIGHTS["joint_position"], ge=0)
    joint_velocity: float = Field(PAPER_WEIGHTS["joint_velocity"], ge=0)
    base_collision: float = Field(PAPER_WEIGHTS["base_collision"], ge=0)
    input: tuple[float, ...] | None = Field(
        None, description="diagonal of R, one value per input [v, omega, qdot_arm...] "
                          "(default: 1 for every input of the robot)")


class BarrierConfig(StrictModel):
    delta: PositiveFloat = Field(PAPER_DELTA, description="relaxed-barrier threshold delta")
    joint_margin: float = Field(0.0, ge=0, description="joint position limit margin [rad]")


class BaseCollisionConfig(StrictModel):
    margin: float = Field(BASE_COLLISION_MARGIN, ge=0,
                          description="clearance added to the footprint [m]")
    sigma: PositiveFloat = Field(BASE_COLLISION_SIGMA, description="scale of the constraint functions")
    reach: PositiveFloat | None = Field(None, description="override of the robot's reach [m]")
    delta: PositiveFloat = Field(
        BASE_COLLISION_DELTA, description="relaxed-barrier threshold of this cost (the paper's "
                                          "delta = 0.1 is for the joint limits and lets the arm "
                                          "about 2 cm into the margin; the authors' code uses "
                                          "1e-4 for base avoidance)")
    constraint: Literal["soft", "hard"] = Field(
        "soft", description="soft: the relaxed-barrier cost; hard: the end effector kept outside "
                            "the footprint (plus margin) and within reach as QP constraints")
    penalty: SlackPenalty = PENALTY


class SimulationConfig(StrictModel):
    """The plant of the closed-loop trials and, for PyBullet, its physics and estimation."""

    engine: str = Field(
        "kinematic", description="kinematic: the MPC's own model, exact; pybullet: physics")
    seeds: tuple[int, ...] = Field((0,), min_length=1, max_length=MAX_SEEDS,
                                   description="one trial per seed")
    physics_hz: PositiveFloat = Field(1000.0, le=100_000.0, description="PyBullet physics rate [Hz]")
    noise: Literal["ideal", "tracking_camera", "default"] = Field(
        "default", description="state-estimation profile (see wbmpc.sim.estimator; default is "
                               "tracking_camera under its older name); a hardware: section's "
                               "localisation takes its place")
    latency_s: float | None = Field(None, ge=0, description="override of the profile's latency [s]")
    apply_after_compute: bool = Field(
        False, description="apply each plan only after its measured compute time (wall clock: "
                           "results then depend on the machine)")
    settle_time: float = Field(1.0, ge=0, le=MAX_SETTLE_S,
                               description="suspension settling before t = 0 [s]")
    suspension_stiffness: PositiveFloat = Field(50000.0, description="castor spring [N/m]")
    suspension_damping: float = Field(4000.0, ge=0, description="castor damper [N s/m]")
    arm_effort_scale: PositiveFloat = Field(
        2.0, description="peak / rated torque of the arm drives (the URDF's efforts are rated)")

    @field_validator("engine")
    @classmethod
    def _known_plant(cls, value: str) -> str:
        if value not in PLANT_NAMES:
            raise ValueError(f"unknown plant {value!r}; valid plants: {', '.join(PLANT_NAMES)}")
        return value

    @field_validator("seeds")
    @classmethod
    def _distinct_seeds(cls, seeds: tuple[int, ...]) -> tuple[int, ...]:
        repeated = sorted({s for s in seeds if seeds.count(s) > 1})
        if repeated:
            raise ValueError(f"seeds {repeated} are listed more than once: a seed is one trial, "
                             "and the same seed gives the same trial")
        return seeds

    @model_validator(mode="after")
    def _physics_rate(self):
        if self.physics_hz < 1000.0:
            raise ValueError("physics_hz must be at least 1000 Hz")
        return self


HardwareSource = Literal[SOURCES]


class HardwareConfig(HardwareSections):
    """The real robot's error sources in the plant (:mod:`wbmpc.sim.hardware`,
    docs/hardware.md): a profile, the sources switched on, and field-wise overrides."""

    profile: str | None = Field(
        "robot", description="where the sources' values come from: 'robot' (the robot's "
                             "hardware.yaml), a profile file, or null (the sections below only)")
    sources: tuple[HardwareSource, ...] | None = Field(
        None, description="the sources switched on (default: every source the profile and the "
                          "sections below give; [] is the ideal plant)")

    @field_validator("sources")
    @classmethod
    def _distinct_sources(cls, sources):
        if sources is not None:
            repeated = sorted({s for s in sources if sources.count(s) > 1})
            if repeated:
                raise ValueError(f"sources {repeated} are listed more than once")
        return sources


class ValidationConfig(StrictModel):
    collision: bool = Field(True, description="coal arm-base / arm-arm distance every policy step")


class LineConfig(StrictModel):
    start: Vector3
    end: Vector3
    speed: PositiveFloat = Field(LINE_SPEED, description="cruise speed [m/s]")
    ramp_time: float = Field(RAMP_TIME, ge=0, description="speed ramp-up / ramp-down time [s]")
    run_up: bool = Field(True, description="ramp the speed outside the scored line")

    @model_validator(mode="after")
    def _nonzero(self):
        if tuple(self.start) == tuple(self.end):
            raise ValueError("line start and end coincide (zero-length trajectory)")
        return self


class CircleConfig(StrictModel):
    center: Vector3
    radius: PositiveFloat
    axis_1: Vector3 = (0.0, 1.0, 0.0)
    axis_2: Vector3 = (0.0, 0.0, 1.0)
    speed: PositiveFloat = LINE_SPEED
    ramp_time: float = Field(RAMP_TIME, ge=0)
    turns: PositiveFloat = 1.0

    @model_validator(mode="after")
    def _axes_span_a_plane(self):
        a, b = self.axis_1, self.axis_2
        cross = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
        norm_a = sum(x * x for x in a) ** 0.5
        norm_b = sum(x * x for x in b) ** 0.5
        if norm_a == 0 or norm_b == 0:
            raise ValueError("circle axes must be non-zero vectors")
        if sum(x * x for x in cross) ** 0.5 <= 1e-9 * norm_a * norm_b:
            raise ValueError(f"circle axes {a} and {b} are parallel: they do not span a plane")
        return self


class WaypointConfig(StrictModel):
    time: float = Field(ge=0, description="[s] from the start of the waypoint segment")
    position: Vector3
    quaternion: tuple[float, float, float, float] | None = Field(
        None, description="(x, y, z, w); default: the initial end-effector orientation")


class GoalToleranceConfig(StrictModel):
    """When a goal counts as reached (OCS2's test: every position axis and every quaternion
    component within 1e-2); also the band of the settling time."""

    position_m: PositiveFloat = Field(0.01, description="per position axis [m]")
    quaternion: PositiveFloat = Field(0.01, description="per quaternion component (sign-aligned)")


class GoalConfig(StrictModel):
    """Reach a pose and hold it: the reference jumps (or ramps) to it at the start."""

    position: Vector3 = Field(description="goal position [m] (frame: the trajectory's)")
    quaternion: tuple[float, float, float, float] | None = Field(
        None, description="(x, y, z, w); default: the initial end-effector orientation")
    time_limit: PositiveFloat = Field(description="when the goal is checked [s]")
    transition: Literal["jump", "ramp"] = Field("jump", description="how the reference gets there")
    ramp_time: float = Field(0.0, ge=0, description="minimum-jerk ramp duration [s] (ramp)")
    turn_axis: Vector3 | None = Field(
        None, description="world-frame axis the ramp turns about in the positive sense (the "
        "short or the long way round); default: the shortest turn, which is ill-defined near a "
        "half turn, where a 1e-3 rad difference in the start flips its direction")
    tolerance: GoalToleranceConfig = GoalToleranceConfig()

    @model_validator(mode="after")
    def _ramp(self):
        if self.transition == "ramp" and not 0 < self.ramp_time <= self.time_limit:
            raise ValueError(f"a ramp needs 0 < ramp_time <= time_limit (got {self.ramp_time} s)")
        if self.quaternion is not None and not sum(q * q for q in self.quaternion) > 0:
            raise ValueError("the goal quaternion is zero")
        if self.turn_axis is not None:
            if self.transition != "ramp":
                raise ValueError("turn_axis shapes a ramp: set transition: ramp")
            if not sum(a * a for a in self.turn_axis) > 0:
                raise ValueError("turn_axis is zero")
        return self


class PathConfig(StrictModel):
    """Timed poses from a file (CSV or NPZ; see :mod:`wbmpc.tasks.path_file`)."""

    file: str = Field(description="the poses file (relative to the config's folder)")

    @model_validator(mode="after")
    def _readable(self):
        from ..tasks.path_file import read_poses

        read_poses(self.file)  # raises PathFileError (a ValueError) naming file:row:column
        return self


class TrajectoryConfig(StrictModel):
    """One task: an approach from the initial pose, then the recorded path, then a hold.

    Positions are offsets [m] from the initial end-effector position along the initial base
    heading axes (x forward, y left, z up) when ``frame`` is ``relative`` (the paper's
    experiment), or world coordinates when ``world``. Orientation: the initial end-effector
    orientation unless a waypoint gives one.
    """

    name: str = Field(min_length=1)
    frame: Literal["relative", "world"] = "relative"
    approach_time: float = Field(APPROACH_TIME, ge=0, description="minimum-jerk approach to the start [s]")
    settle_time: float = Field(SETTLE_TIME, ge=0, description="hold at the start before recording [s]")
    tail_time: float = Field(TAIL_TIME, ge=0, description="hold at the end [s]")
    line: LineConfig | None = None
    circle: CircleConfig | None = None
    waypoints: list[WaypointConfig] | None = Field(None, max_length=10_000)
    goal: GoalConfig | None = None
    path: PathConfig | None = None
    interpolation: Literal["smooth", "linear"] = Field(
        "smooth", description="waypoints and paths: C2 splines resting at both ends (smooth) or "
                              "straight segments with slerp (linear)")

    @model_validator(mode="after")
    def _exactly_one(self):
        kinds = ("line", "circle", "waypoints", "goal", "path")
        given = [k for k in kinds if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of {', '.join(kinds)} (got {given or 'none'})")
        if self.waypoints is not None:
            if len(self.waypoints) < 2:
                raise ValueError("waypoints needs at least two entries")
            times = [w.time for w in self.waypoints]
            if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
                raise ValueError("waypoint times must start at 0 and increase strictly")
        if self.duration > MAX_DURATION_S:
            raise ValueError(f"the trajectory lasts {self.duration:.4g} s of simulated time; "
                             f"at most {MAX_DURATION_S:g} s")
        return self

    @property
    def duration(self) -> float:
        """Simulated time [s] of the whole trajectory: approach, settle, path (with its speed
        ramps and run-up), tail; a goal has no approach or settling (the goal is the task)."""
        if self.goal is not None:
            return self.goal.time_limit + self.tail_time
        holds = self.approach_time + self.settle_time + self.tail_time
        if self.line is not None:
            line = self.line
            length = math.dist(line.start, line.end)  # scaled: no overflow on huge values
            ramps = 2 * line.ramp_time if line.run_up else line.ramp_time
            return holds + length / line.speed + ramps
        if self.circle is not None:
            c = self.circle
            return holds + 2 * 3.141592653589793 * c.radius * c.turns / c.speed + c.ramp_time
        if self.path is not None:
            from ..tasks.path_file import read_poses

            return holds + float(read_poses(self.path.file).times[-1])
        return holds + self.waypoints[-1].time


class RecordingConfig(StrictModel):
    poses: int = Field(200, ge=2, le=MAX_POSES, description="end-effector poses recorded per trajectory")
    window: Literal["scored", "path", "all"] = Field(
        "scored", description="the scored part: 'scored' (a line's constant-speed part, a whole "
                              "circle / waypoint path / file path, a goal's time limit), 'path' "
                              "(the whole path with its ramps and run-up), 'all' (from t = 0)")
    motion_hz: float = Field(25.0, ge=0, le=1000, description="rate of the true configuration "
                             "kept for replays, over the whole trial [Hz] (0: none)")


class RegressionConfig(StrictModel):
    """How much a Table I figure may get worse against a baseline before it is a regression:
    a change beyond both the absolute tolerance and ``relative`` times the baseline value."""

    position_m: float = Field(2e-4, ge=0, description="absolute tolerance of the position columns [m]")
    rotation_deg: float = Field(0.02, ge=0, description="absolute tolerance of the rotation columns [deg]")
    relative: float = Field(0.10, ge=0, description="relative tolerance (share of the baseline value)")


#: Size values per obstacle shape (what ``size`` holds, in metres).
OBSTACLE_SIZES = {"box": ("x", "y", "z"), "sphere": ("radius",), "cylinder": ("radius", "length"),
                  "capsule": ("radius", "length"), "plane": (), "mesh": (), "points": ()}


class ObstacleConfig(StrictModel):
    """A static obstacle: a shape at a pose.

    A ``mesh`` (a file coal reads, ``scale`` per axis) is used as its convex hull everywhere —
    in the cost, the checks and the engines (coal gives raw meshes no penetration depth, so a
    barrier on one would have no gradient in contact; a concave mesh is thus a conservative
    obstacle). ``frame: world``: x, y in the world frame, z above the floor the wheels stand on;
    ``relative``: offsets from the initial end-effector position along the initial base heading
    axes (x forward, y left, z up), as for trajectories. A ``plane`` is the half-space below its
    local x-y plane (its local z axis is the outward normal): ``rpy: [0, -1.5708, 0]`` makes a
    wall facing the robot at ``position``.
    """

    name: str = Field(min_length=1)
    shape: Literal["box", "sphere", "cylinder", "capsule", "plane", "mesh", "points"]
    file: str | None = Field(None, description="mesh: the mesh file (STL, OBJ, DAE, PLY); points: "
                                               "the point cloud (.npz, .npy, .xyz, .txt, .csv, "
                                               ".ply); relative to the config's folder")
    voxel: PositiveFloat | None = Field(
        None, description="points: edge of the distance grid's voxels [m]")
    scale: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        (1.0, 1.0, 1.0), description="mesh: scale per axis (e.g. 0.001 for a CAD file in mm)")
    convex: Literal["hull", "decomposition"] = Field(
        "hull", description="mesh: used as its convex hull, or as the convex parts of a CoACD "
                            "decomposition (a concave mesh: a shelf, an arch)")
    decomposition_threshold: PositiveFloat = Field(
        0.05, le=1.0, description="mesh with convex: decomposition: CoACD's concavity threshold "
                                  "(smaller: more, tighter parts)")
    size: tuple[PositiveFloat, ...] = Field(
        (), max_length=3, description="box: x y z edges; sphere: radius; cylinder, capsule: "
                                      "radius, length (local z); plane: none [m]")
    position: Vector3
    rpy: Vector3 = Field((0.0, 0.0, 0.0), description="roll, pitch, yaw [rad] (R = Rz Ry Rx)")
    frame: Literal["world", "relative"] = "world"

    @model_validator(mode="after")
    def _size_fits_shape(self):
        names = OBSTACLE_SIZES[self.shape]
        if len(self.size) != len(names):
            want = f"[{', '.join(names)}]" if names else "no size"
            raise ValueError(f"a {self.shape} takes size {want}, got {list(self.size)}")
        if self.shape == "points":
            if not self.file or self.voxel is None:
                raise ValueError("a points obstacle needs a file (the cloud) and a voxel size")
            from ..model.distance_field import load_point_cloud

            try:
                load_point_cloud(self.file, self.scale)  # raises ValueError naming the file
            except ImportError as err:
                raise ValueError(str(err)) from None
        elif self.voxel is not None:
            raise ValueError(f"voxel is for points obstacles; a {self.shape} has none")
        if self.shape == "mesh":
            if not self.file:
                raise ValueError("a mesh obstacle needs a file")
            from ..model.obstacles import load_mesh_hull

            load_mesh_hull(self.file, self.scale)  # raises ValueError naming the file
        elif self.file is not None and self.shape != "points":
            raise ValueError(f"file is for mesh and points obstacles; a {self.shape} has none")
        elif self.convex != "hull":
            raise ValueError(f"convex is for mesh obstacles; a {self.shape} has none")
        return self


class EnvironmentConfig(StrictModel):
    """The obstacles of the task and the collision cost that keeps the robot off them."""

    obstacles: list[ObstacleConfig] = Field(min_length=1, max_length=100)
    cost: bool = Field(True, description="the environment-collision cost in the MPC (false: "
                                         "the obstacles are only in the plant and the checks)")
    weight: float = Field(1e-2, ge=0, description="weight of the environment-collision cost")
    margin: float = Field(0.05, ge=0, description="clearance the barrier keeps [m]")
    activation: PositiveFloat = Field(
        0.25, description="a robot-obstacle pair enters the cost closer than this [m]")
    delta: PositiveFloat = Field(0.01, description="relaxed-barrier threshold of the cost [m]")
    constraint: PairConstraint = "soft"
    rows: ConstraintRows = 12
    penalty: SlackPenalty = PENALTY

    @model_validator(mode="after")
    def _consistent(self):
        problems = _repeated_names([o.name for o in self.obstacles], ("obstacles",), "obstacle")
        if not self.activation > self.margin:
            problems.append(((), f"activation ({self.activation} m) must exceed margin ({self.margin} m)"))
        if self.constraint == "hard" and not self.cost:
            problems.append(((), "constraint: hard needs cost: true (cost: false leaves the obstacles "
                                 "out of the MPC, so there is nothing to constrain)"))
        if problems:
            raise LocatedErrors(problems)
        return self


class SelfCollisionConfig(StrictModel):
    """The self-collision cost: arm links against the base parts and against each other."""

    weight: float = Field(1e-2, ge=0, description="weight of the self-collision cost")
    margin: float = Field(0.02, ge=0, description="clearance the barrier keeps [m]")
    activation: PositiveFloat = Field(
        0.06, description="a pair enters the cost closer than this [m]")
    delta: PositiveFloat = Field(0.01, description="relaxed-barrier threshold of the cost [m]")
    constraint: PairConstraint = "soft"
    rows: ConstraintRows = 8
    penalty: SlackPenalty = PENALTY

    @model_validator(mode="after")
    def _consistent(self):
        if not self.activation > self.margin:
            raise ValueError(f"activation ({self.activation} m) must exceed margin ({self.margin} m)")
        return self


class GatesConfig(StrictModel):
    """CI thresholds on every Table I row (None: no gate); a miss makes ``evaluate`` exit 1."""

    mu_pos_m: PositiveFloat | None = Field(None, description="mean position error [m]")
    mu_rot_deg: PositiveFloat | None = Field(None, description="mean rotation error [deg]")
    qp_failures: int | None = Field(None, ge=0, description="failed QP solves per trial")
    goal_success: bool = Field(False, description="a goal row that does not reach its goal "
                                                  "(within its tolerance, no contact) fails")
    degraded_share: float = Field(
        0.05, ge=0, le=1, description="a trial with more than this share of failed MPC updates "
                                      "is degraded (and fails the run unless allowed)")
    allow_degraded: bool = Field(False, description="degraded trials do not fail the run")
    blocked_tolerance_m: PositiveFloat = Field(
        BLOCKED_TOLERANCE, description="with hard collision constraints: a pose farther than "
                                       "this from its reference while a constraint is active "
                                       "is blocked [m]")
    allow_blocked: bool = Field(False, description="blocked trials (a stroke given up to keep a "
                                                   "clearance) do not fail the run")
    regression: RegressionConfig = Field(
        RegressionConfig(), description="tolerances against a baseline (--baseline, wbmpc diff)")


class ExperimentConfig(StrictModel):
    """A whole experiment: robot, controller, trajectories, recording and gates."""

    name: str = Field(min_length=1)
    description: str = ""
    robot: str = "mabi_mobile"
    end_effector_frame: str | None = Field(
        None, min_length=1,
        description="the frame that tracks the task (default: the robot spec's end_effector_frame)")
    initial_arm_configuration: str | tuple[float, ...] | None = Field(
        None, description="where the arm starts: joint angles [rad], or the name of one of the "
                          "robot's named_arm_configurations (default: the robot's "
                          "initial_arm_configuration)")
    solvers: tuple[str, ...] = Field(("riccati",), min_length=1, max_length=100)
    mpc: MPCConfig = MPCConfig()
    weights: WeightsConfig = WeightsConfig()
    barrier: BarrierConfig = BarrierConfig()
    limits: LimitsConfig = LimitsConfig()
    base_collision: BaseCollisionConfig = BaseCollisionConfig()
    simulation: SimulationConfig = SimulationConfig()
    validation: ValidationConfig = ValidationConfig()
    recording: RecordingConfig = RecordingConfig()
    trajectories: list[TrajectoryConfig] = Field(min_length=1, max_length=MAX_TRAJECTORIES)
    environment: EnvironmentConfig | None = None
    self_collision: SelfCollisionConfig | None = Field(
        SelfCollisionConfig(), description="arm-base and arm-arm collision avoidance, a cost "
                                           "or a constraint (on by default; null turns it off; "
                                           "the validation checks the same pairs either way)")
    gates: GatesConfig = GatesConfig()
    hardware: HardwareConfig | None = Field(
        None, description="error sources of the real robot (servos, calibration, compliance, "
                          "base, localisation) in the plant; null: the ideal robot with "
                          "simulation.noise")
    sweep: SweepConfig | None = Field(
        None, description="many variants of this config (wbmpc sweep; see docs/config.md)")

    @model_validator(mode="after")
    def _unique_names(self):
        repeated = _repeated_names([t.name for t in self.trajectories], ("trajectories",), "trajectory")
        if repeated:
            raise LocatedErrors(repeated)
        if self.mpc.policy_rate_hz < self.mpc.rate_hz:
            raise ValueError("mpc.policy_rate_hz must be at least mpc.rate_hz")
        return self


    @property
    def hard_constraints(self) -> list[str]:
        """The sections whose collisions are hard QP constraints (``constraint: hard``)."""
        out = []
        if self.environment is not None and self.environment.cost and \
                self.environment.constraint == "hard":
            out.append("environment")
        if self.self_collision is not None and self.self_collision.constraint == "hard":
            out.append("self_collision")
        if self.base_collision.constraint == "hard":
            out.append("base_collision")
        return out

    def softened(self, limits: bool = True) -> "ExperimentConfig":
        """This config with every hard collision constraint made soft, and with ``limits``
        every hard limit too (what the built-in solvers can run: the warm-up;
        ``term_cost.py --soften`` keeps the limits)."""
        update = {"base_collision": self.base_collision.model_copy(update={"constraint": "soft"})}
        if limits:
            update["limits"] = self.limits.model_copy(update={"joint_position": "soft", "input": "soft"})
        if self.environment is not None:
            update["environment"] = self.environment.model_copy(update={"constraint": "soft"})
        if self.self_collision is not None:
            update["self_collision"] = self.self_collision.model_copy(update={"constraint": "soft"})
        return self.model_copy(update=update)

    @property
    def needs_inequalities(self) -> bool:
        """Whether the MPC's QP has inequalities (hard limits or hard constraints)."""
        return self.limits.any_hard or bool(self.hard_constraints)


def config_hash(config: ExperimentConfig) -> str:
    """Stable short hash of a validated config (its canonical JSON)."""
    blob = json.dumps(canonical_dump(config), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def canonical_dump(config: ExperimentConfig) -> dict:
    """The config as JSON data for hashing: optional keys that are not set (``environment``,
    ``initial_arm_configuration``, ``self_collision``, ``base_collision.delta`` where it is the
    joint barrier's, the ``limits`` velocity overrides, the collision sections' ``constraint``,
    ``rows`` and ``penalty`` at their defaults) are left out, so that a config
    without them hashes as it did before they existed."""
    data = config.model_dump(mode="json")
    for key in ("environment", "initial_arm_configuration", "self_collision", "sweep", "hardware"):
        if data.get(key) is None:
            data.pop(key, None)
    for obstacle in (data.get("environment") or {}).get("obstacles", []):
        if obstacle.get("convex") == "hull" and obstacle.get("decomposition_threshold") == 0.05:
            obstacle.pop("convex")  # the defaults of keys added later: the hash as before
            obstacle.pop("decomposition_threshold")
        if obstacle.get("voxel") is None:
            obstacle.pop("voxel", None)
    base = data["base_collision"]
    if base.get("delta") is None or base.get("delta") == data["barrier"]["delta"]:
        base.pop("delta", None)  # the old default (the joint barrier's): the hash as before
    for section, rows in (("base_collision", None), ("environment", 12), ("self_collision", 8)):
        part = data.get(section)
        if part is None:
            continue
        if part.get("constraint") == "soft":
            part.pop("constraint", None)  # keys added later, at their defaults: hash as before
        if part.get("penalty") == PENALTY:
            part.pop("penalty", None)
        if rows is not None and part.get("rows") == rows:
            part.pop("rows", None)
    gates = data["gates"]
    if gates.get("blocked_tolerance_m") == BLOCKED_TOLERANCE:
        gates.pop("blocked_tolerance_m")
    if gates.get("allow_blocked") is False:
        gates.pop("allow_blocked")
    for key in ("base_linear_velocity", "base_angular_velocity", "arm_joint_velocity"):
        if data["limits"].get(key) is None:
            data["limits"].pop(key, None)
    return data
