"""Reading a YAML task config: strict YAML, every problem of a file at once, FILE:LINE:COL.

The YAML loader rejects duplicate keys and reads scientific notation such as ``1e-3`` as a
number (plain YAML 1.1 reads it as a string). Validation errors of the schema
(:mod:`wbmpc.evaluation.config`) are reported as ``FILE:LINE:COL: dotted.path: message``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydantic import ValidationError

from ..errors import ConfigError
from .config import ExperimentConfig, LocatedErrors

__all__ = ["ConfigFile", "load_config_file", "load_config", "dotted_path", "parse_yaml_value"]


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
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # `<<: *anchor`: its keys may be overridden here (SafeLoader merges them)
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
        raw: The file's data as read (relative paths resolved): what a sweep's points vary.
    """

    path: Path
    config: ExperimentConfig
    positions: dict[tuple, tuple[int, int]]
    mappings: frozenset = frozenset()
    raw: dict = field(default_factory=dict)

    def location(self, loc: tuple) -> str:
        """``FILE:LINE:COL: dotted.path`` of the longest known prefix of ``loc``."""
        return _location(self.path, self.positions, loc, self.mappings)


class _RecursiveNode(Exception):
    """A YAML alias inside the node its anchor names (``a: &x [*x]``): a structure without end."""

    def __init__(self, path: tuple, node):
        super().__init__(path)
        self.path, self.node = path, node


#: Values a config's aliases may add beyond the file's own nodes (a "billion laughs" file of
#: 1 kB expands to millions): more is refused before anything walks the expansion.
ALIAS_EXPANSION_BUDGET = 100_000


class _TooLarge(Exception):
    """The aliases expand the document beyond its budget."""


def _distinct_nodes(root) -> int:
    """Nodes of the composed YAML graph, each counted once however many aliases name it."""
    seen, stack = set(), [root]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            stack.extend(v for pair in node.value for v in pair)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
    return len(seen)


def _expanded_values(root, limit: int) -> int | None:
    """How many values the document has with its aliases expanded (each node's count is
    computed once: linear in the distinct nodes), or None for a node that contains itself
    (the positions' walk reports where). Stops counting beyond ``limit``."""
    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            on_path.discard(key)
            children = ([v for pair in node.value for v in pair[1:]]
                        if isinstance(node, yaml.MappingNode) else
                        node.value if isinstance(node, yaml.SequenceNode) else [])
            size[key] = min(limit + 1, 1 + sum(size[id(c)] for c in children))
            continue
        if key in size:
            continue
        if key in on_path:
            return None
        on_path.add(key)
        stack.append((node, True))
        if isinstance(node, yaml.MappingNode):
            stack.extend((pair[1], False) for pair in node.value if id(pair[1]) not in size)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((item, False) for item in node.value if id(item) not in size)
    return size[id(root)]


def _node_positions(node, path=(), out=None, keys=None, mappings=None, ancestors=frozenset(),
                    budget=None):
    """Positions of every value node, of every mapping key (``keys``), and the mapping paths.

    Raises:
        _RecursiveNode: a node contains itself through an alias.
        _TooLarge: more than ``budget[0]`` values once the aliases are expanded.
    """
    out = {} if out is None else out
    keys = {} if keys is None else keys
    mappings = set() if mappings is None else mappings
    if budget is not None:
        budget[0] -= 1
        if budget[0] < 0:
            raise _TooLarge()
    if id(node) in ancestors:
        raise _RecursiveNode(path, node)
    out[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    inside = ancestors | {id(node)}
    if isinstance(node, yaml.MappingNode):
        mappings.add(path)
        for key_node, value_node in node.value:
            sub = path + (key_node.value,)
            keys[sub] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            _node_positions(value_node, sub, out, keys, mappings, inside, budget)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _node_positions(item, path + (i,), out, keys, mappings, inside, budget)
    return out, keys, mappings


def dotted_path(parts) -> str:
    """A key path as the docs and sweep paths write it: ``trajectories[0].line.speed``."""
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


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
    dotted = dotted_path(real)
    prefix = tuple(real)
    while prefix and prefix not in positions:
        prefix = prefix[:-1]
    line, col = positions.get(prefix, (1, 1))
    return f"{path}:{line}:{col}: {dotted}"


def _resolve_paths(raw: dict, folder: Path) -> dict:
    """Relative file paths of the config (a robot given as a path, a trajectory's poses file,
    an obstacle's mesh file) against its folder."""
    robot = raw.get("robot")
    if isinstance(robot, str) and (robot.endswith((".yaml", ".yml")) or "/" in robot):
        candidate = Path(robot)
        if not candidate.is_absolute():
            raw = dict(raw, robot=str((folder / candidate).resolve()))
    trajectories = raw.get("trajectories")
    if isinstance(trajectories, list):
        resolved = []
        for item in trajectories:
            path = item.get("path") if isinstance(item, dict) else None
            if isinstance(path, dict) and isinstance(path.get("file"), str) and path["file"] \
                    and not Path(path["file"]).is_absolute():
                item = dict(item, path=dict(path, file=str((folder / path["file"]).resolve())))
            resolved.append(item)
        raw = dict(raw, trajectories=resolved)
    environment = raw.get("environment")
    if isinstance(environment, dict) and isinstance(environment.get("obstacles"), list):
        obstacles = []
        for item in environment["obstacles"]:
            if isinstance(item, dict) and isinstance(item.get("file"), str) and item["file"] \
                    and not Path(item["file"]).is_absolute():
                item = dict(item, file=str((folder / item["file"]).resolve()))
            obstacles.append(item)
        raw = dict(raw, environment=dict(environment, obstacles=obstacles))
    hardware = raw.get("hardware")
    if isinstance(hardware, dict) and isinstance(hardware.get("profile"), str) \
            and hardware["profile"] not in ("robot", "") and not Path(hardware["profile"]).is_absolute():
        raw = dict(raw, hardware=dict(hardware, profile=str((folder / hardware["profile"]).resolve())))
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
    loader = None
    try:
        loader = _StrictLoader(text)  # its reader refuses control characters right away
        node = loader.get_single_node()
        raw = loader.construct_document(node) if node is not None else None
    except yaml.reader.ReaderError as err:
        line, column = _line_column(text, err.position)
        raise ConfigError([(f"{path}:{line}:{column}: (yaml)",
                            f"malformed YAML: character {err.character!r} is not allowed")]) from err
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        loc = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else f"{path}:1:1"
        problem = getattr(err, "problem", None) or str(err)
        raise ConfigError([(f"{loc}: (yaml)", f"malformed YAML: {problem}")]) from err
    finally:
        if loader is not None:
            loader.dispose()
    if raw is None:
        raise ConfigError([(f"{path}:1:1: (top level)", "empty config file")])
    if not isinstance(raw, dict):
        raise ConfigError([(f"{path}:1:1: (top level)",
                            f"the top level must be a mapping, not {type(raw).__name__}")])
    distinct = _distinct_nodes(node)
    try:
        expanded = _expanded_values(node, distinct + ALIAS_EXPANSION_BUDGET)
        if expanded is not None and expanded > distinct + ALIAS_EXPANSION_BUDGET:
            raise _TooLarge()  # before any walk of the expansion
        values, keys, mappings = _node_positions(node, budget=[distinct + ALIAS_EXPANSION_BUDGET])
    except _TooLarge:
        raise ConfigError([(f"{path}:1:1: (yaml)",
                            f"its aliases (*name of an &name anchor) expand the file's {distinct} "
                            f"values to more than {distinct + ALIAS_EXPANSION_BUDGET}: refused "
                            "(a config needs no such structure)")]) from None
    except _RecursiveNode as err:
        mark = err.node.start_mark
        dotted = dotted_path(err.path)
        raise ConfigError([(f"{path}:{mark.line + 1}:{mark.column + 1}: {dotted}",
                            "a YAML alias inside the node its anchor names: the structure never "
                            "ends")]) from None
    raw = _resolve_paths(raw, path.parent)
    try:
        config = ExperimentConfig.model_validate(raw)
    except ValidationError as err:
        issues = []
        for e in err.errors():
            loc = tuple(e["loc"])
            cause = (e.get("ctx") or {}).get("error")
            if isinstance(cause, LocatedErrors):  # each at its own item (a repeated name's)
                for sub, message in cause.problems:
                    issues.append((_location(path, values, loc + sub, frozenset(mappings)), message))
                continue
            positions = keys if e["type"] == "extra_forbidden" else values
            where = _location(path, {**values, **positions}, loc, frozenset(mappings))
            issues.append((where, _message(e)))
        raise ConfigError(issues) from err
    return ConfigFile(path, config, values, frozenset(mappings), raw)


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


def _line_column(text: str, position: int) -> tuple[int, int]:
    """1-based line and column of a character offset."""
    before = text[:position]
    return before.count("\n") + 1, position - (before.rfind("\n") + 1) + 1


def parse_yaml_value(text: str):
    """One value written as YAML (a command-line value), read as a config file reads it.

    Raises:
        ValueError: malformed YAML.
    """
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as err:
        raise ValueError(f"malformed YAML value {text!r}: {getattr(err, 'problem', err)}") from None


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a task config (see :func:`load_config_file`)."""
    return load_config_file(path).config
