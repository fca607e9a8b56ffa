"""The package's layers import one way: each sub-package only from those below it.

Every import of every module is read from its syntax tree (module-level and inside functions,
absolute and relative), so a lazy import cannot hide an upward dependency.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "wbmpc"

#: Bottom to top. A module may import its own layer and the layers below it.
LAYERS = [
    ("base", {"wbmpc.errors", "wbmpc.resources", "wbmpc.strict_model", "wbmpc.jit", "wbmpc.robots",
              "wbmpc.configs"}),
    ("model", {"wbmpc.model"}),
    ("tasks", {"wbmpc.tasks"}),
    ("costs", {"wbmpc.costs"}),
    ("control", {"wbmpc.control"}),
    ("solvers", {"wbmpc.solvers"}),
    ("sim", {"wbmpc.sim"}),
    ("evaluation", {"wbmpc.evaluation"}),
    ("cli", {"wbmpc.cli"}),
]
#: Third-party packages only the batch tool (and the CLI) may import.
TOP_ONLY = {"pandas": "evaluation", "click": "cli", "matplotlib": "evaluation", "rich": "cli",
            "distributed": "evaluation", "dask": "evaluation", "threadpoolctl": "evaluation",
            "meshcat": "evaluation", "umsgpack": "evaluation", "selenium": "evaluation"}


def layer_of(module: str) -> int:
    """Index in LAYERS of a dotted wbmpc module name."""
    parts = module.split(".")
    for depth in (2, 1):
        prefix = ".".join(parts[:depth])
        for index, (_, members) in enumerate(LAYERS):
            if prefix in members:
                return index
    raise KeyError(f"{module} is in no layer; add it to LAYERS")


def module_name(path: Path) -> str:
    relative = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(relative.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(source: str, module: str, is_package: bool):
    """(line, dotted name) of every module that ``source`` imports, relative ones resolved."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            yield node.lineno, target
            for alias in node.names:  # `from . import x` imports the module x, if x is one
                if _is_module(f"{target}.{alias.name}"):
                    yield node.lineno, f"{target}.{alias.name}"


def _is_module(dotted: str) -> bool:
    path = PACKAGE.parent.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def violations(source: str, module: str, is_package: bool = False) -> list[str]:
    """Upward imports and forbidden third-party imports of one module."""
    if module == "wbmpc":
        return []  # the public API re-exports every layer
    own = layer_of(module)
    found = []
    for line, target in imported_modules(source, module, is_package):
        top = target.split(".")[0]
        if top == "wbmpc":
            if target == "wbmpc":
                found.append(f"{module}:{line} imports the package root (the public API)")
                continue
            theirs = layer_of(target)
            if theirs > own:
                found.append(f"{module}:{line} ({LAYERS[own][0]}) imports {target} "
                             f"({LAYERS[theirs][0]}): an upward import")
        elif top in TOP_ONLY:
            allowed = [name for name, _ in LAYERS].index(TOP_ONLY[top])
            if own < allowed:
                found.append(f"{module}:{line} ({LAYERS[own][0]}) imports {top}, "
                             f"which only {TOP_ONLY[top]} and above may use")
    return found


def test_every_module_imports_only_from_its_own_layer_or_below():
    problems = []
    modules = sorted(PACKAGE.rglob("*.py"))
    assert len(modules) > 40
    for path in modules:
        problems += violations(path.read_text(), module_name(path), path.name == "__init__.py")
    assert not problems, "\n".join(problems)


def test_the_tree_shows_the_layers():
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert {"model", "tasks", "costs", "control", "solvers", "sim", "evaluation"} <= packages
    flat = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert flat == {"errors", "resources", "strict_model", "jit", "cli"}


@pytest.mark.parametrize("source, module, expected", [
    ("from ..evaluation.config import ExperimentConfig\n", "wbmpc.model.robot", "upward import"),
    ("def f():\n    from ..sim import Plant\n", "wbmpc.control.mpc", "upward import"),
    ("import wbmpc.solvers\n", "wbmpc.costs.cost", "upward import"),
    ("from ... import evaluation\n", "wbmpc.solvers.qp.backends", "upward import"),
    ("import pandas as pd\n", "wbmpc.sim.closed_loop", "only evaluation and above"),
    ("from wbmpc import Robot\n", "wbmpc.sim.plant", "package root"),
])
def test_an_upward_import_is_caught(source, module, expected):
    problems = violations(source, module)
    assert any(expected in problem for problem in problems), problems


def test_downward_and_sideways_imports_pass():
    source = "from ..model.robot import Robot\nfrom .plan import Plan\nimport numpy\n"
    assert violations(source, "wbmpc.control.mpc") == []


def test_the_wheel_ships_every_sub_package():
    """pyproject.toml lists the packages by hand: a new sub-package must be in the list."""
    import tomllib

    listed = set(tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())
                 ["tool"]["setuptools"]["packages"])
    on_disk = {module_name(p.parent) for p in PACKAGE.rglob("__init__.py")}
    assert on_disk <= listed, f"not in pyproject.toml: {sorted(on_disk - listed)}"
