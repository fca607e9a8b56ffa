"""Solver registry: built-in solvers, every qpsolvers backend, native backends and plugins.

Names:

- ``riccati``, ``slq``: built-in (no inequalities).
- every backend qpsolvers supports, by its qpsolvers name (``proxqp``, ``piqp``, ``osqp``,
  ``clarabel``, ``daqp``, ``quadprog``, ``highs``, ...): SQP with that backend's QP solve
  through ``qpsolvers.solve_problem``;
- ``proxqp-native``, ``piqp-native``: the same backends through their own update / warm-start
  APIs (set up once, updated in place); ``piqp-multistage``: piqp with its multistage KKT
  solver; ``hpipm``: HPIPM through its own C API on the stage-wise LQ (the libhpipm of the
  casadi wheel; it replaces qpsolvers' ``hpipm``, whose Python interface is not on PyPI);
  ``hpipm-casadi``: HPIPM through CasADi's ``conic`` interface, the OCP structure given;
- third-party QP backends from the entry-point group ``wbmpc.qp_backends``: each entry point
  names a :class:`~wbmpc.solvers.qp.backend.QPBackend` subclass, run inside the SQP as the
  built-in backends are (see docs/plugins.md);
- third-party solvers from the entry-point group ``wbmpc.solvers``: each entry point names an
  :class:`~wbmpc.solvers.ocp_solver.OCPSolver` subclass, constructed as ``cls(ocp, settings)``.

:func:`registered_solvers` lists them all with whether each is usable here; a known but
uninstalled backend names the ``pip install 'wbmpc[EXTRA]'`` that fixes it.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import warnings
from dataclasses import dataclass
from typing import Callable

from ..errors import SolverNotFoundError, SolverUnavailableError
from .ocp_solver import OCPSolver, SolverSettings
from .qp import (BACKEND_INFO, HpipmBackend, HpipmCasadiBackend, PiqpMultistageBackend,
                 PiqpNativeBackend, ProxqpNativeBackend, QPBackend, QpsolversBackend)
from .qp_sqp import QPSQPSolver
from .slq import SLQSolver
from .sqp import SQPSolver

__all__ = ["SolverEntry", "ENTRY_POINT_GROUP", "QP_ENTRY_POINT_GROUP", "registered_solvers",
           "solver_entry", "solver_names", "make_solver", "check_solver"]

ENTRY_POINT_GROUP = "wbmpc.solvers"
#: Entry points naming :class:`~wbmpc.solvers.qp.backend.QPBackend` subclasses.
QP_ENTRY_POINT_GROUP = "wbmpc.qp_backends"

#: Extras of pyproject.toml, by solver name.
EXTRAS = {name: name for name in ("proxqp", "piqp", "osqp", "clarabel", "scs", "qpalm", "highs",
                                  "cvxopt", "kvxopt", "daqp", "quadprog", "ecos", "pyqpmad",
                                  "gurobi", "mosek")}
EXTRAS.update({"proxqp-native": "proxqp", "piqp-native": "piqp", "piqp-multistage": "piqp",
               "hpipm": "hpipm", "hpipm-casadi": "hpipm"})


@dataclass(frozen=True)
class SolverEntry:
    """One registered solver.

    Attributes:
        name: Registry name (what configs and ``--solver`` take).
        kind: ``builtin``, ``qpsolvers``, ``native``, ``qp-plugin`` (a QP backend plugin) or
            ``plugin`` (a whole-solver plugin).
        description: One line.
        usable: Whether it can run here.
        reason: Why not, and what fixes it (empty when usable).
        inequalities: Whether it enforces hard limits.
        form: QP form given to the backend (``sparse``, ``condensed`` or ``stagewise``), or
            ``""``.
        factory: ``factory(ocp, settings) -> OCPSolver`` (None when not usable).
        constraints: Whether it takes hard state constraints (collision clearances with
            slacks, :mod:`wbmpc.control.constraints`).
    """

    name: str
    kind: str
    description: str
    usable: bool
    reason: str
    inequalities: bool
    form: str = ""
    factory: Callable[..., OCPSolver] | None = None
    constraints: bool = False


def _install_hint(name: str, package: str) -> str:
    extra = EXTRAS.get(name)
    if extra:
        return f"not installed: pip install 'wbmpc[{extra}]' (or 'wbmpc[all-solvers]')"
    if package:
        return f"not installed: pip install {package}"
    return "not installed: its Python interface is not on PyPI (build it from source)"


def _qpsolvers_entries() -> list[SolverEntry]:
    try:
        import qpsolvers
        available = set(qpsolvers.available_solvers)
    except ImportError:  # qpsolvers is a dependency; only a broken install lands here
        available = set()
    entries = []
    names = sorted(set(BACKEND_INFO) | available)
    for name in names:
        form, package, kind = BACKEND_INFO.get(name, ("sparse", name, "unknown"))
        if name in available and name not in BACKEND_INFO:
            import qpsolvers
            form = "sparse" if name in qpsolvers.sparse_solvers else "condensed"

        def factory(ocp, settings, _name=name, _form=form):
            chosen = settings.qp.form if settings.qp.form != "auto" else _form
            return QPSQPSolver(ocp, settings, QpsolversBackend(_name, chosen, settings.qp))

        usable = name in available
        entries.append(SolverEntry(
            name=name, kind="qpsolvers", description=f"SQP + {name} via qpsolvers ({kind})",
            usable=usable, reason="" if usable else _install_hint(name, package),
            inequalities=True, form=form, factory=factory if usable else None,
            constraints=True))
    return entries


def _native_entries() -> list[SolverEntry]:
    out = []
    for name, module, cls, text in (
            ("proxqp-native", "proxsuite", ProxqpNativeBackend,
             "SQP + proxsuite sparse ProxQP, set up once, updated and warm-started in place"),
            ("piqp-native", "piqp", PiqpNativeBackend,
             "SQP + piqp sparse interior point, set up once, updated in place"),
            ("piqp-multistage", "piqp", PiqpMultistageBackend,
             "SQP + piqp sparse interior point with its multistage (stage-wise) KKT solver"),
            ("hpipm", "casadi", HpipmBackend, HpipmBackend.description),
            ("hpipm-casadi", "casadi", HpipmCasadiBackend, HpipmCasadiBackend.description)):
        usable = importlib.util.find_spec(module) is not None

        def factory(ocp, settings, _cls=cls):
            return QPSQPSolver(ocp, settings, _cls(settings.qp))

        out.append(SolverEntry(name, "native", text, usable,
                               "" if usable else _install_hint(name, module), True, cls.form,
                               factory if usable else None, bool(cls.state_constraints)))
    return out


def _entry_point_entries(group: str, kind: str, base: type, taken: set[str],
                         check: Callable[[type, str], None], entry: Callable) -> list[SolverEntry]:
    """The plugins of entry-point group ``group``: each must load to a subclass of ``base``
    (and pass ``check(cls, value)``); ``entry(name, cls)`` makes its usable entry. A broken
    plugin is listed as not usable with the error; one whose name is taken is ignored with a
    warning. The names found join ``taken``."""
    out = []
    for ep in importlib.metadata.entry_points(group=group):
        if ep.name in taken:
            warnings.warn(f"{kind} {ep.value!r} ignored: the name {ep.name!r} is taken", stacklevel=3)
            continue
        try:
            cls = ep.load()
            if not (isinstance(cls, type) and issubclass(cls, base)):
                raise TypeError(f"{ep.value} is not a {base.__name__} subclass")
            check(cls, ep.value)
        except Exception as err:  # noqa: BLE001 - a broken plugin is listed, not fatal
            out.append(SolverEntry(ep.name, "qp-plugin" if base is QPBackend else "plugin",
                                   f"{kind} {ep.value}", False,
                                   f"plugin failed to load: {type(err).__name__}: {err}", False))
            continue
        out.append(entry(ep.name, cls))
    taken.update(e.name for e in out)
    return out


def _check_qp_form(cls: type, value: str) -> None:
    if cls.form not in ("sparse", "condensed", "stagewise"):
        raise TypeError(f"{value}.form is {cls.form!r}; valid forms: sparse, condensed, stagewise")


def _qp_plugin_entry(name: str, cls: type) -> SolverEntry:
    """A QP backend plugin, run as the subproblem solver of the SQP
    (:class:`~wbmpc.solvers.qp_sqp.QPSQPSolver`)."""

    def factory(ocp, settings):
        backend = cls(settings.qp)
        backend.name = name
        return QPSQPSolver(ocp, settings, backend)

    return SolverEntry(name, "qp-plugin", f"SQP + {cls.description or cls.__name__} (QP backend plugin)",
                       True, "", True, cls.form, factory, bool(cls.state_constraints))


def _solver_plugin_entry(name: str, cls: type) -> SolverEntry:
    """A whole-solver plugin, constructed as ``cls(ocp, settings)``."""

    def factory(ocp, settings):
        solver = cls(ocp, settings)
        solver.name = name
        return solver

    return SolverEntry(name, "plugin", cls.description or f"plugin {cls.__name__}", True, "",
                       bool(cls.supports_inequalities), "", factory,
                       bool(getattr(cls, "supports_constraints", False)))


@functools.lru_cache(maxsize=1)
def _registry() -> dict[str, SolverEntry]:
    entries = [
        SolverEntry("riccati", "builtin", SQPSolver.description, True, "", False, "",
                    lambda ocp, settings: SQPSolver(ocp, settings)),
        SolverEntry("slq", "builtin", SLQSolver.description, True, "", False, "",
                    lambda ocp, settings: SLQSolver(ocp, settings)),
    ]
    entries += _native_entries()
    native = {e.name for e in entries}
    entries += [e for e in _qpsolvers_entries() if e.name not in native]  # hpipm: CasADi's
    taken = {e.name for e in entries}
    entries += _entry_point_entries(QP_ENTRY_POINT_GROUP, "QP backend plugin", QPBackend, taken,
                                    _check_qp_form, _qp_plugin_entry)
    entries += _entry_point_entries(ENTRY_POINT_GROUP, "solver plugin", OCPSolver, taken,
                                    lambda cls, value: None, _solver_plugin_entry)
    return {e.name: e for e in entries}


def registered_solvers() -> list[SolverEntry]:
    """Every registered solver (built-in, native, qpsolvers, plugins), usable or not."""
    return list(_registry().values())


def solver_names(usable_only: bool = False) -> list[str]:
    return [e.name for e in registered_solvers() if e.usable or not usable_only]


def solver_entry(name: str) -> SolverEntry:
    """The entry registered as ``name``.

    Raises:
        SolverNotFoundError: no solver of that name; the message lists the valid ones.
    """
    try:
        return _registry()[name]
    except KeyError:
        raise SolverNotFoundError(
            f"unknown solver {name!r}; valid solvers: {', '.join(solver_names())}") from None


def check_solver(name: str, needs_inequalities: bool = False,
                 needs_constraints: bool = False) -> SolverEntry:
    """The usable entry ``name``, or an error that says why not and what fixes it.

    Raises:
        SolverNotFoundError: unknown name (lists the valid ones).
        SolverUnavailableError: registered but not installed (names the extra), or it cannot
            enforce hard limits or hard collision constraints while the config asks for them
            (lists the ones that can).
    """
    entry = solver_entry(name)
    if not entry.usable:
        raise SolverUnavailableError(f"solver {name!r} is {entry.reason}")
    if needs_constraints and not entry.constraints:
        valid = [e.name for e in registered_solvers() if e.usable and e.constraints]
        raise SolverUnavailableError(
            f"solver {name!r} cannot enforce hard collision constraints (QP inequalities with "
            f"slacks); for hard collision constraints use one of: {', '.join(valid)}")
    if needs_inequalities and not entry.inequalities:
        valid = [e.name for e in registered_solvers() if e.usable and e.inequalities]
        raise SolverUnavailableError(
            f"solver {name!r} cannot enforce hard limits (QP inequalities); with `hard` limits "
            f"use one of: {', '.join(valid)}")
    return entry


def make_solver(name: str, ocp, settings: SolverSettings = SolverSettings()) -> OCPSolver:
    """Instantiate the solver ``name`` for ``ocp`` (errors as :func:`check_solver`)."""
    constrained = getattr(ocp, "constraints", None) is not None
    entry = check_solver(name, needs_inequalities=ocp.hard_bounds.any or constrained,
                         needs_constraints=constrained)
    return entry.factory(ocp, settings)
