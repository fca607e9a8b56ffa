"""YAML task configs: a strict schema (pydantic v2) and a loader that reports every problem.

Every model forbids unknown keys and rejects NaN / infinity. The YAML loader rejects duplicate
keys and reads scientific notation such as ``1e-3`` as a number (plain YAML 1.1 reads it as a
string). Units are in the field descriptions; ``docs/config.md`` documents every key.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import ConfigError

__all__ = [
    "ExperimentConfig",
    "TrajectoryConfig",
    "ConfigFile",
    "load_config",
    "load_config_file",
    "config_hash",
]

PositiveFloat = Annotated[float, Field(gt=0)]
Vector3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class QPConfig(_Strict):
    """Settings of the QP backends (ignored by riccati and slq); translated per backend."""

    form: Literal["auto", "sparse", "condensed"] = Field(
        "auto", description="QP transcription: the backend's natural form, or forced")
    eps_abs: PositiveFloat = Field(1e-9, description="absolute tolerance")
    eps_rel: float = Field(0.0, ge=0, description="relative tolerance")
    max_iter: int | None = Field(None, ge=1, description="iteration limit (None: backend default)")
    time_limit_s: PositiveFloat | None = Field(None, description="wall-time limit per QP [s]")
    options: dict[str, float | int | bool | str] = Field(
        default_factory=dict, description="backend-specific options, passed unchanged")


class LimitsConfig(_Strict):
    """How each limit term is enforced: ``soft`` (the paper's relaxed barrier) or ``hard``
    (QP inequalities: needs an inequality-capable backend)."""

    joint_position: Literal["soft", "hard"] = "soft"
    input: Literal["soft", "hard"] = "soft"

    @property
    def any_hard(self) -> bool:
        return "hard" in (self.joint_position, self.input)


class MPCConfig(_Strict):
    """Horizon, rates and solver iteration control of the MPC."""

    horizon: PositiveFloat = Field(2.0, description="prediction horizon T [s]")
    steps: int = Field(20, ge=1, description="number of shooting stages N over the horizon")
    dt: PositiveFloat | None = Field(None, description="stage length [s]: sets steps = horizon / dt")
    rate_hz: PositiveFloat = Field(100.0, description="MPC replanning rate [Hz]")
    policy_rate_hz: PositiveFloat = Field(250.0, description="affine policy evaluation rate [Hz]")
    twist_frame: Literal["world", "base"] = "world"
    terminal_weight: float = Field(1.0, ge=0, description="weight of the last node's state cost")
    max_iterations: int = Field(1, ge=1, description="solver iterations per MPC update (1 = RTI)")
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
                data = dict(data, steps=int(round(steps)))
        return data

    @model_validator(mode="after")
    def _dt_matches(self):
        if self.dt is not None and abs(self.horizon / self.steps - self.dt) > 1e-9:
            raise ValueError(f"dt = {self.dt} s disagrees with horizon / steps = "
                             f"{self.horizon / self.steps:g} s (give one of steps, dt)")
        return self


class WeightsConfig(_Strict):
    """The paper's lambda_0..3 and R (eq. 4); defaults are the paper's."""

    end_effector: float = Field(10.0, ge=0)
    joint_position: float = Field(1e-3, ge=0)
    joint_velocity: float = Field(1e-3, ge=0)
    base_collision: float = Field(1e-3, ge=0)
    input: tuple[float, ...] = Field((1.0,) * 8, description="diagonal of R")


class BarrierConfig(_Strict):
    delta: PositiveFloat = Field(0.1, description="relaxed-barrier threshold delta")
    joint_margin: float = Field(0.0, ge=0, description="joint position limit margin [rad]")


class BaseCollisionConfig(_Strict):
    margin: float = Field(0.05, ge=0, description="clearance added to the footprint [m]")
    sigma: PositiveFloat = Field(10.0, description="scale of the constraint functions")
    reach: PositiveFloat | None = Field(None, description="override of the robot's reach [m]")


class SimulationConfig(_Strict):
    """The plant of the closed-loop trials and, for PyBullet, its physics and estimation."""

    engine: Literal["kinematic", "pybullet"] = Field(
        "kinematic", description="kinematic: the MPC's own model, exact; pybullet: physics")
    seeds: tuple[int, ...] = Field((0,), min_length=1, description="one trial per seed")
    physics_hz: PositiveFloat = Field(1000.0, description="PyBullet physics rate [Hz]")
    noise: Literal["ideal", "default"] = Field(
        "default", description="state-estimation profile (see wbmpc.estimation)")
    latency_s: float | None = Field(None, ge=0, description="override of the profile's latency [s]")
    apply_after_compute: bool = Field(
        False, description="apply each plan only after its measured compute time (wall clock: "
                           "results then depend on the machine)")
    settle_time: float = Field(1.0, ge=0, description="suspension settling before t = 0 [s]")
    suspension_stiffness: PositiveFloat = Field(50000.0, description="castor spring [N/m]")
    suspension_damping: float = Field(4000.0, ge=0, description="castor damper [N s/m]")
    arm_effort_scale: PositiveFloat = Field(
        2.0, description="peak / rated torque of the arm drives (the URDF's efforts are rated)")

    @model_validator(mode="after")
    def _physics_rate(self):
        if self.physics_hz < 1000.0:
            raise ValueError("physics_hz must be at least 1000 Hz")
        return self


class ValidationConfig(_Strict):
    collision: bool = Field(True, description="coal arm-base / arm-arm distance every policy step")


class LineConfig(_Strict):
    start: Vector3
    end: Vector3
    speed: PositiveFloat = Field(0.1, description="cruise speed [m/s]")
    ramp_time: float = Field(1.5, ge=0, description="speed ramp-up / ramp-down time [s]")
    run_up: bool = Field(True, description="ramp the speed outside the scored line")

    @model_validator(mode="after")
    def _nonzero(self):
        if sum((a - b) ** 2 for a, b in zip(self.start, self.end)) == 0:
            raise ValueError("line start and end coincide (zero-length trajectory)")
        return self


class CircleConfig(_Strict):
    center: Vector3
    radius: PositiveFloat
    axis_1: Vector3 = (0.0, 1.0, 0.0)
    axis_2: Vector3 = (0.0, 0.0, 1.0)
    speed: PositiveFloat = 0.1
    ramp_time: float = Field(1.5, ge=0)
    turns: PositiveFloat = 1.0


class WaypointConfig(_Strict):
    time: float = Field(ge=0, description="[s] from the start of the waypoint segment")
    position: Vector3
    quaternion: tuple[float, float, float, float] | None = Field(
        None, description="(x, y, z, w); default: the initial end-effector orientation")


class TrajectoryConfig(_Strict):
    """One task: an approach from the initial pose, then the recorded path, then a hold.

    Positions are offsets [m] from the initial end-effector position along the initial base
    heading axes (x forward, y left, z up) when ``frame`` is ``relative`` (the paper's
    experiment), or world coordinates when ``world``. Orientation: the initial end-effector
    orientation unless a waypoint gives one.
    """

    name: str = Field(min_length=1)
    frame: Literal["relative", "world"] = "relative"
    approach_time: float = Field(4.0, ge=0, description="minimum-jerk approach to the start [s]")
    settle_time: float = Field(0.5, ge=0, description="hold at the start before recording [s]")
    tail_time: float = Field(1.0, ge=0, description="hold at the end [s]")
    line: LineConfig | None = None
    circle: CircleConfig | None = None
    waypoints: list[WaypointConfig] | None = None

    @model_validator(mode="after")
    def _exactly_one(self):
        given = [k for k in ("line", "circle", "waypoints") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of line, circle, waypoints (got {given or 'none'})")
        if self.waypoints is not None:
            if len(self.waypoints) < 2:
                raise ValueError("waypoints needs at least two entries")
            times = [w.time for w in self.waypoints]
            if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
                raise ValueError("waypoint times must start at 0 and increase strictly")
        return self


class RecordingConfig(_Strict):
    poses: int = Field(200, ge=2, description="end-effector poses recorded per trajectory")


class GatesConfig(_Strict):
    """CI thresholds on every Table I row (None: no gate); a miss makes ``evaluate`` exit 1."""

    mu_pos_m: PositiveFloat | None = Field(None, description="mean position error [m]")
    mu_rot_deg: PositiveFloat | None = Field(None, description="mean rotation error [deg]")
    qp_failures: int | None = Field(None, ge=0, description="failed QP solves per trial")


class ExperimentConfig(_Strict):
    """A whole experiment: robot, controller, trajectories, recording and gates."""

    name: str = Field(min_length=1)
    description: str = ""
    robot: str = "mabi_mobile"
    solvers: tuple[str, ...] = ("riccati",)
    mpc: MPCConfig = MPCConfig()
    weights: WeightsConfig = WeightsConfig()
    barrier: BarrierConfig = BarrierConfig()
    limits: LimitsConfig = LimitsConfig()
    base_collision: BaseCollisionConfig = BaseCollisionConfig()
    simulation: SimulationConfig = SimulationConfig()
    validation: ValidationConfig = ValidationConfig()
    recording: RecordingConfig = RecordingConfig()
    trajectories: list[TrajectoryConfig] = Field(min_length=1)
    gates: GatesConfig = GatesConfig()

    @model_validator(mode="after")
    def _unique_names(self):
        names = [t.name for t in self.trajectories]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"trajectory names must be unique: {dupes}")
        if self.mpc.policy_rate_hz < self.mpc.rate_hz:
            raise ValueError("mpc.policy_rate_hz must be at least mpc.rate_hz")
        return self


# --------------------------------------------------------------------------- YAML loading
class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and reads 1e-3 as a float."""


_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\d+\.\d*|\.\d+|\d+)[eE][-+]?\d+$"),
    list("-+0123456789."),
)


def _construct_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first at line {seen[key] + 1})", mark)
        seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


@dataclass
class ConfigFile:
    """A validated config with where it came from.

    Attributes:
        path: The YAML file.
        config: The validated config (relative paths resolved against the file's folder).
        positions: ``(line, column)`` (1-based) of each value, by its path of keys / indices.
        mappings: The paths whose values are mappings.
    """

    path: Path
    config: ExperimentConfig
    positions: dict[tuple, tuple[int, int]]
    mappings: frozenset = frozenset()

    def location(self, loc: tuple) -> str:
        """``FILE:LINE:COL: dotted.path`` of the longest known prefix of ``loc``."""
        return _location(self.path, self.positions, loc, self.mappings)


def _node_positions(node, path=(), out=None, keys=None, mappings=None):
    """Positions of every value node, of every mapping key (``keys``), and the mapping paths."""
    out = {} if out is None else out
    keys = {} if keys is None else keys
    mappings = set() if mappings is None else mappings
    out[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode):
        mappings.add(path)
        for key_node, value_node in node.value:
            sub = path + (key_node.value,)
            keys[sub] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            _node_positions(value_node, sub, out, keys, mappings)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _node_positions(item, path + (i,), out, keys, mappings)
    return out, keys, mappings


def _location(path: Path, positions: dict, loc: tuple, mappings: frozenset = frozenset()) -> str:
    """``FILE:LINE:COL: dotted.path`` for a pydantic error location (or any key path).

    The dotted path keeps the elements of ``loc`` that exist in the file, plus one missing
    key of a mapping (a required field that is absent); pydantic's union tags (``int``,
    ``function-after[...]``) after a scalar are dropped.
    """
    real: list = []
    for part in loc:
        candidate = tuple(real) + (part,)
        if candidate in positions:
            real.append(part)
            continue
        if isinstance(part, str) and (tuple(real) in mappings or not real):
            real.append(part)  # a key absent from a mapping of the file
        break
    dotted = ".".join(str(p) for p in real) or "(top level)"
    prefix = tuple(real)
    while prefix and prefix not in positions:
        prefix = prefix[:-1]
    line, col = positions.get(prefix, (1, 1))
    return f"{path}:{line}:{col}: {dotted}"


def _resolve_paths(raw: dict, folder: Path) -> dict:
    """Relative file paths of the config (a robot given as a path) against its folder."""
    robot = raw.get("robot")
    if isinstance(robot, str) and (robot.endswith((".yaml", ".yml")) or "/" in robot):
        candidate = Path(robot)
        if not candidate.is_absolute():
            raw = dict(raw, robot=str((folder / candidate).resolve()))
    return raw


def load_config_file(path: str | Path) -> ConfigFile:
    """Read and validate a task config, keeping the position of every value.

    Raises:
        ConfigError: listing every problem of the file as ``FILE:LINE:COL: dotted.path: message``.
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError([(str(path), "config file not found")])
    if not path.is_file():
        raise ConfigError([(str(path), "not a file")])
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError([(str(path), f"cannot read: {err}")]) from err
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        raw = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        loc = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else f"{path}:1:1"
        problem = getattr(err, "problem", None) or str(err)
        raise ConfigError([(f"{loc}: (yaml)", f"malformed YAML: {problem}")]) from err
    finally:
        loader.dispose()
    if raw is None:
        raise ConfigError([(f"{path}:1:1: (top level)", "empty config file")])
    if not isinstance(raw, dict):
        raise ConfigError([(f"{path}:1:1: (top level)",
                            f"the top level must be a mapping, not {type(raw).__name__}")])
    values, keys, mappings = _node_positions(node)
    raw = _resolve_paths(raw, path.parent)
    try:
        config = ExperimentConfig.model_validate(raw)
    except ValidationError as err:
        issues = []
        for e in err.errors():
            loc = tuple(e["loc"])
            positions = keys if e["type"] == "extra_forbidden" else values
            where = _location(path, {**values, **positions}, loc, frozenset(mappings))
            issues.append((where, _message(e)))
        raise ConfigError(issues) from err
    return ConfigFile(path, config, values, frozenset(mappings))


def _message(error: dict) -> str:
    kind, msg = error["type"], error["msg"]
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        if error["loc"] and isinstance(error["loc"][-1], int):
            return f"too few items (item {error['loc'][-1]} is missing)"
        return "required key missing"
    if kind in ("finite_number",):
        return "must be a finite number (NaN and infinities are rejected)"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    value = error.get("input")
    if kind not in ("missing",) and not isinstance(value, (dict, list)):
        return f"{msg} (got {value!r})"
    return msg


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a task config (see :func:`load_config_file`)."""
    return load_config_file(path).config


def config_hash(config: ExperimentConfig) -> str:
    """Stable short hash of a validated config (its canonical JSON)."""
    blob = json.dumps(config.model_dump(mode="json"), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:12]
