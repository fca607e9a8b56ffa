"""A sweep's points: dotted paths into a config, and the configs they make.

A path names a config field as the YAML nests it: keys joined by dots, a list item by its
``name`` or its index in brackets (``trajectories[lateral_long].line.speed``,
``weights.input[2]``, ``mpc.qp.options.max_iter``). :func:`check_path` walks the schema
(:class:`~wbmpc.evaluation.config.ExperimentConfig`) and refuses a path that names no field,
listing the fields there are; :func:`set_path` writes a value into a config's data (a copy of
the YAML as read); :func:`expand` makes every point of a ``grid``, ``zip`` or ``random`` sweep
and validates each one, so that a bad value is refused before anything runs.
"""

from __future__ import annotations

import copy
import itertools
import math
import re
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Callable, Union

import numpy as np
from pydantic import BaseModel, ValidationError

from ..errors import ConfigError
from .config import ExperimentConfig
from .sweep_config import ENVIRONMENT_FIGURES, MAX_POINTS, SweepAxis, SweepConfig
from .yaml_loader import ConfigFile, _message, dotted_path

__all__ = ["SweepPoint", "parse_path", "check_path", "set_path", "get_path", "expand", "make_point",
           "sample_value", "point_name", "AxisLocator", "validation_messages"]

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\[\]]+\])*)")
_SELECTOR = re.compile(r"\[([^\[\]]+)\]")

#: Top-level fields a sweep may not vary.
_FIXED = {"name": "a point's name is the config's name and its number",
          "sweep": "a sweep does not sweep itself"}


@dataclass
class SweepPoint:
    """One variant of a config.

    Attributes:
        index: Its number in the sweep (0-based).
        name: ``<config name>.p<index>``: the config name of its Table I rows.
        params: Swept path -> value.
        raw: The config's data with the values written in (what ``best.yaml`` holds).
        config: The validated config.
    """

    index: int
    name: str
    params: dict[str, Any]
    raw: dict
    config: ExperimentConfig = field(repr=False)


def point_name(config_name: str, index: int) -> str:
    return f"{config_name}.p{index:04d}"


def parse_path(text: str) -> list[tuple[str, str | int]]:
    """``"trajectories[lateral_long].line.speed"`` as steps ``[("key", "trajectories"),
    ("item", "lateral_long"), ("key", "line"), ("key", "speed")]`` (an item in brackets is an
    index when it is a whole number, else a name)."""
    steps: list[tuple[str, str | int]] = []
    for part in text.split("."):
        match = _SEGMENT.fullmatch(part)
        if not match:
            raise ValueError(f"{text!r} is not a dotted path (keys joined by '.', a list item as "
                             "[name] or [index], e.g. trajectories[lateral_long].line.speed)")
        steps.append(("key", match.group(1)))
        for selector in _SELECTOR.findall(match.group(2)):
            selector = selector.strip()
            steps.append(("item", int(selector) if re.fullmatch(r"-?\d+", selector) else selector))
    return steps


def _dotted(steps) -> str:
    out = ""
    for kind, value in steps:
        out += (f".{value}" if out else str(value)) if kind == "key" else f"[{value}]"
    return out


def _candidates(annotation) -> list:
    """The types a field may hold: Annotated, Optional and unions unwrapped."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _candidates(typing.get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return [t for arg in typing.get_args(annotation) if arg is not type(None)
                for t in _candidates(arg)]
    return [annotation]


def _is_model(t) -> bool:
    return isinstance(t, type) and issubclass(t, BaseModel)


def _type_name(t) -> str:
    return getattr(t, "__name__", None) or str(t).replace("typing.", "")


def check_path(text: str) -> None:
    """Refuse a path that names no field of the config schema (the message lists the fields
    where it goes wrong).

    Raises:
        ValueError: naming the first step that does not exist.
    """
    steps = parse_path(text)
    first = steps[0][1]
    if first in _FIXED:
        raise ValueError(f"{first!r} cannot be swept: {_FIXED[first]}")
    current = [ExperimentConfig]
    for i, (kind, value) in enumerate(steps):
        here = _dotted(steps[:i]) or "the config"
        nxt = []
        for t in current:
            origin = typing.get_origin(t)
            if kind == "key" and _is_model(t):
                if value in t.model_fields:
                    nxt += _candidates(t.model_fields[value].annotation)
            elif kind == "key" and origin is dict:
                nxt += _candidates(typing.get_args(t)[1])
            elif kind == "item" and origin in (list, tuple):
                args = [a for a in typing.get_args(t) if a is not Ellipsis]
                if not args:
                    continue
                element = args[0]
                if isinstance(value, str) and not (_is_model(element) and "name" in element.model_fields):
                    continue
                if origin is tuple and Ellipsis not in typing.get_args(t) and isinstance(value, int) \
                        and not -len(args) <= value < len(args):
                    raise ValueError(f"{_dotted(steps[:i + 1])}: {here} has {len(args)} items")
                nxt += _candidates(element)
        if not nxt:
            models = [t for t in current if _is_model(t)]
            if kind == "key" and models:
                fields = sorted({f for m in models for f in m.model_fields})
                raise ValueError(f"{here} has no field {value!r}; its fields: {', '.join(fields)}")
            if kind == "item":
                lists = [t for t in current if typing.get_origin(t) in (list, tuple)]
                if lists and isinstance(value, str):
                    raise ValueError(f"{here} is a list of numbers: select an item by its index, "
                                     f"not by name ({value!r})")
                raise ValueError(f"{here} is not a list; [{value}] selects nothing")
            kinds = ", ".join(sorted({_type_name(t) for t in current}))
            raise ValueError(f"{here} is a {kinds}: it has no field {value!r}")
        current = nxt


def set_path(raw: dict, text: str, value: Any) -> dict:
    """A copy of the config data ``raw`` with ``value`` at ``text`` (missing mappings on the
    way are created; a list item must exist).

    Raises:
        ValueError: a list item that does not exist, or a step into a value that is no mapping.
    """
    steps = parse_path(text)
    data = copy.deepcopy(raw)
    node: Any = data
    for i, (kind, key) in enumerate(steps):
        last = i == len(steps) - 1
        where = _dotted(steps[:i + 1])
        if kind == "key":
            if not isinstance(node, dict):
                raise ValueError(f"{_dotted(steps[:i])} is not a mapping in the config; cannot set {text}")
            if last:
                node[key] = value
                return data
            if node.get(key) is None:
                if steps[i + 1][0] == "item":
                    raise ValueError(f"{where} is not set in the config: give it there, or sweep "
                                     f"the whole {where}")
                node[key] = {}
            node = node[key]
        else:
            if not isinstance(node, list):
                raise ValueError(f"{_dotted(steps[:i])} is not a list in the config")
            if isinstance(key, str):
                names = [item.get("name") for item in node if isinstance(item, dict)]
                if key not in names:
                    raise ValueError(f"{where}: no item named {key!r}; names: {', '.join(map(str, names))}")
                index = names.index(key)
            else:
                if not -len(node) <= key < len(node):
                    raise ValueError(f"{where}: the list has {len(node)} items")
                index = key
            if last:
                node[index] = value
                return data
            node = node[index]
    return data


def get_path(data: dict, text: str):
    """The value at ``text`` in config data (e.g. ``config.model_dump(mode="json")``).

    Raises:
        KeyError: a step that is not there.
    """
    node: Any = data
    for kind, key in parse_path(text):
        if kind == "key":
            if not isinstance(node, dict) or key not in node:
                raise KeyError(text)
            node = node[key]
        elif isinstance(key, str):
            matches = [item for item in node if isinstance(item, dict) and item.get("name") == key] \
                if isinstance(node, list) else []
            if not matches:
                raise KeyError(text)
            node = matches[0]
        else:
            if not isinstance(node, list) or not -len(node) <= key < len(node):
                raise KeyError(text)
            node = node[key]
    return node


def sample_value(axis: SweepAxis, rng: np.random.Generator):
    """One value of an axis for a random sweep: uniform, log-uniform, integer or a choice."""
    if not axis.is_range:
        return axis.values[int(rng.integers(len(axis.values)))]
    low, high = axis.low, axis.high
    if axis.log:
        value = math.exp(rng.uniform(math.log(low), math.log(high)))
    else:
        value = rng.uniform(low, high)
    if axis.integer:
        return int(min(max(round(value), low), high))
    return float(value)


def _plain(value):
    """Python scalars for YAML and JSON (numpy's are not)."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def validation_messages(err: ValidationError) -> list[str]:
    """``dotted.path: message`` per error of a config the schema refuses."""
    out = []
    for e in err.errors():
        out.append(f"{dotted_path(tuple(e['loc']))}: {_message(e)}")
    return out


def make_point(cf: ConfigFile, index: int, params: dict[str, Any]) -> SweepPoint:
    """The point ``index`` with the swept values ``params`` (path -> value).

    Raises:
        ValueError: a path that cannot be set; ``ValidationError``: a config the schema refuses.
    """
    raw = {k: v for k, v in cf.raw.items() if k != "sweep"}
    params = {path: _plain(value) for path, value in params.items()}
    for path, value in params.items():
        raw = set_path(raw, path, value)
    name = point_name(cf.config.name, index)
    raw["name"] = name
    return SweepPoint(index, name, params, raw, ExperimentConfig.model_validate(raw))


#: Where an axis (and a value of it) is, for error messages: ``(axis index or None for the
#: axes, value index or a key such as "low", or None) -> "FILE:LINE:COL: sweep.axes[i].values[j]"``.
AxisLocator = Callable[[int | None, Any], str]


def file_locator(cf: ConfigFile) -> AxisLocator:
    """Locates the axes of the file's ``sweep:`` section."""
    def where(i: int | None, j=None) -> str:
        if i is None:
            return cf.location(("sweep", "axes"))
        loc = ("sweep", "axes", i) + (() if j is None else (("values", j) if isinstance(j, int) else (j,)))
        return cf.location(loc)
    return where


def _check_values(cf: ConfigFile, sweep: SweepConfig, where: AxisLocator, check_model) -> list:
    """Every path against the schema, every value (or a range's ends) alone against the
    config schema and, with ``check_model``, against the robot (its reach, its sizes)."""
    issues = []
    for i, axis in enumerate(sweep.axes):
        try:
            check_path(axis.path)
            set_path(cf.raw, axis.path, None)  # the list items it names exist
        except ValueError as err:
            issues.append((where(i, "path"), str(err)))
            continue
        tried = list(enumerate(axis.values)) if axis.values is not None else \
            [("low", axis.low), ("high", axis.high)]
        for j, value in tried:
            value = int(value) if axis.integer else value
            try:
                point = make_point(cf, 0, {axis.path: value})
            except ValueError as err:
                if isinstance(err, ValidationError):
                    issues += [(where(i, j), f"{axis.path} = {value!r}: {m}")
                               for m in validation_messages(err)]
                else:
                    issues.append((where(i, j), f"{axis.path} = {value!r}: {err}"))
                continue
            if check_model is not None:
                for message in check_model(point):
                    issues.append((where(i, j), f"{axis.path} = {value!r}: {message}"))
    return issues


def _check_figures(cf: ConfigFile, sweep: SweepConfig) -> list:
    issues = []
    if cf.config.environment is None:
        used = [("objectives", i, o.figure) for i, o in enumerate(sweep.objectives)]
        used += [("constraints", i, c.figure) for i, c in enumerate(sweep.parsed_constraints)]
        for part, i, figure in used:
            if figure in ENVIRONMENT_FIGURES:
                issues.append((cf.location(("sweep", part, i)),
                               f"{figure} needs an environment: section (this config has none)"))
    return issues


def count_points(sweep: SweepConfig) -> int:
    if sweep.kind == "grid":
        return math.prod(len(a.values) for a in sweep.axes)
    if sweep.kind == "zip":
        return len(sweep.axes[0].values)
    if sweep.kind == "random":
        return sweep.samples
    return sweep.trials


def expand(cf: ConfigFile, sweep: SweepConfig | None = None, where: AxisLocator | None = None,
           max_points: int = MAX_POINTS, check_model=None) -> list[SweepPoint]:
    """Every point of a ``grid``, ``zip`` or ``random`` sweep, each validated (a ``tune``
    sweep: its paths and ranges only, and no points: Optuna chooses them as it runs).

    Args:
        cf: The config file (its ``sweep:`` section unless ``sweep`` is given).
        where: Locates an axis for the messages (default: its place in the file).
        max_points: More points than this is an error.
        check_model: ``point -> [messages]``: the robot-dependent checks of one value.

    Raises:
        ConfigError: every problem found, ``FILE:LINE:COL: sweep.axes[i].values[j]: ...``.
    """
    sweep = sweep or cf.config.sweep
    if sweep is None:
        raise ConfigError([(cf.location(("sweep",)), "no sweep: section and no --set axes")])
    where = where or file_locator(cf)
    n = count_points(sweep)
    if n > max_points:
        sizes = " x ".join(str(len(a.values)) for a in sweep.axes) if sweep.kind == "grid" else str(n)
        raise ConfigError([(where(None, None) if sweep.kind == "grid"
                            else cf.location(("sweep", "samples" if sweep.kind == "random" else "trials")),
                            f"{n} points ({sizes}) exceed --max-points {max_points}")])
    issues = _check_values(cf, sweep, where, check_model) + _check_figures(cf, sweep)
    if issues:
        raise ConfigError(issues)
    if sweep.kind == "tune":
        return []
    if sweep.kind == "grid":
        combos = itertools.product(*[a.values for a in sweep.axes])
    elif sweep.kind == "zip":
        combos = zip(*[a.values for a in sweep.axes])
    else:
        rng = np.random.default_rng(sweep.seed)
        combos = ([sample_value(a, rng) for a in sweep.axes] for _ in range(sweep.samples))
    points, issues = [], []
    for index, values in enumerate(combos):
        params = {a.path: v for a, v in zip(sweep.axes, values)}
        try:
            points.append(make_point(cf, index, params))
        except ValueError as err:
            messages = validation_messages(err) if isinstance(err, ValidationError) else [str(err)]
            shown = ", ".join(f"{k} = {v!r}" for k, v in params.items())
            issues += [(where(None, None), f"point {index} ({shown}): {m}")
                       for m in messages]
            if len(issues) >= 20:
                break
    if issues:
        raise ConfigError(issues)
    return points
