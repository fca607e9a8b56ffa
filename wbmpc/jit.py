"""Compiled (numba) kernels, and the one place that chooses between them and the reference
implementation.

Every per-stage loop of an MPC update exists twice with the same signature: a numba kernel and
a reference implementation in numpy / pinocchio that the tests hold it to (1e-10). An object
picks one of the two *when it is constructed*, from :func:`implementation`, and keeps it:

- the default is ``"compiled"``;
- the environment variable ``WBMPC_COMPILED=0`` makes ``"reference"`` the default of a process;
- inside ``with use_implementation("reference"):`` objects are built on the reference path;
  ``parts=`` restricts that to named parts (``"ocp_evaluation"``: the OCP's cost and
  linearisation, which the compilation warm-up's helper process runs on the reference path).

Kernel options (:data:`OPTIONS`):

- ``cache=True``: compiled code is kept next to the module (``__pycache__``) and loaded by later
  processes; only the first run on a machine compiles.
- ``error_model="numpy"``: a division by zero gives inf or NaN, as in the numpy reference
  implementation, instead of raising; numba's default inserts a check and an exception path at
  every division.
- ``nogil=True``: kernels release the GIL.

:func:`kernel` is for functions Python calls; :func:`helper` for functions only other kernels
call (no CPython wrapper is compiled for them); :func:`inline_helper` for small ones inlined.

Kernels composed at run time (a cost sum's terms, in :mod:`wbmpc.costs.composition`) are
generated as source files in :func:`kernel_cache_dir` and imported from there
(:func:`generated_module`), so that numba caches them like any other kernel.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import Literal, TypeVar

from numba import njit

__all__ = ["OPTIONS", "kernel", "helper", "inline_helper", "Implementation", "IMPLEMENTATIONS",
           "PARTS", "implementation", "is_compiled", "choose", "use_implementation",
           "kernel_cache_dir", "generated_module", "importable_name", "source_digest"]

OPTIONS = dict(cache=True, nogil=True, error_model="numpy")

Implementation = Literal["compiled", "reference"]
#: The two implementations every kernel has.
IMPLEMENTATIONS: tuple[str, ...] = ("compiled", "reference")
#: Parts that :func:`use_implementation` can switch alone.
PARTS: tuple[str, ...] = ("ocp_evaluation",)
#: The environment variable whose value ``0`` selects the reference implementation.
ENVIRONMENT_VARIABLE = "WBMPC_COMPILED"

_T = TypeVar("_T")
#: The active ``use_implementation`` blocks, innermost last: (implementation, parts or None).
_overrides: list[tuple[str, frozenset[str] | None]] = []


def kernel(function):
    """Compile ``function`` with :data:`OPTIONS` (callable from Python and from kernels)."""
    return njit(**OPTIONS)(function)


def helper(function):
    """Compile ``function`` for use by other kernels only (no CPython wrapper)."""
    return njit(no_cpython_wrapper=True, **OPTIONS)(function)


def inline_helper(function):
    """:func:`helper`, inlined into its callers at numba's IR level (``inline="always"``): for a
    small function called in an inner loop, where the call itself would cost as much as its
    body."""
    return njit(no_cpython_wrapper=True, inline="always", **OPTIONS)(function)


def implementation(part: str | None = None) -> Implementation:
    """The implementation an object constructed now uses: the innermost
    :func:`use_implementation` block that covers ``part``, else ``"reference"`` when
    ``WBMPC_COMPILED=0``, else ``"compiled"``."""
    for name, parts in reversed(_overrides):
        if parts is None or part in parts:
            return name  # type: ignore[return-value]
    if os.environ.get(ENVIRONMENT_VARIABLE, "1").strip() == "0":
        return "reference"
    return "compiled"


def is_compiled(part: str | None = None) -> bool:
    """``implementation(part) == "compiled"``."""
    return implementation(part) == "compiled"


def choose(compiled: _T, reference: _T, part: str | None = None) -> _T:
    """``compiled`` or ``reference``, whichever :func:`implementation` selects for ``part``:
    the one branch by which an object picks its kernels at construction."""
    return compiled if is_compiled(part) else reference


@contextmanager
def use_implementation(name: Implementation, parts: Iterable[str] | None = None) -> Iterator[None]:
    """Build objects on the ``name`` path inside the block (only the named ``parts`` of
    :data:`PARTS` when given). Objects keep the implementation they were built with.

    Raises:
        ValueError: an unknown implementation or part (the message lists the valid ones).
    """
    if name not in IMPLEMENTATIONS:
        raise ValueError(f"unknown implementation {name!r}; valid: {', '.join(IMPLEMENTATIONS)}")
    chosen = None if parts is None else frozenset(parts)
    if chosen is not None and not chosen <= set(PARTS):
        raise ValueError(f"unknown parts {sorted(chosen - set(PARTS))}; valid: {', '.join(PARTS)}")
    _overrides.append((name, chosen))
    try:
        yield
    finally:
        _overrides.pop()


# ----------------------------------------------------------------------------- composed kernels
#: The environment variable naming the folder of generated kernel modules.
CACHE_VARIABLE = "WBMPC_CACHE_DIR"
_generated: dict[str, ModuleType] = {}
_file_digests: dict[tuple[str, float, int], str] = {}


def kernel_cache_dir() -> Path:
    """The folder of generated kernel modules (numba caches their machine code beside them):
    ``$WBMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/wbmpc/kernels``, else
    ``~/.cache/wbmpc/kernels``; a temporary folder of this user when that is not writable."""
    given = os.environ.get(CACHE_VARIABLE)
    if given:
        folder = Path(given)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        folder = base / "wbmpc" / "kernels"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except OSError:
        pass
    folder = Path(tempfile.gettempdir()) / f"wbmpc-kernels-{os.getuid() if hasattr(os, 'getuid') else 0}"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def source_digest(module_name: str) -> str:
    """A digest of the source file of an imported module (changes when the file does), so that
    a generated module that calls the module's kernels is regenerated, and recompiled, when
    they change (numba's cache does not follow the functions a kernel calls)."""
    path = inspect.getsourcefile(sys.modules[module_name]) or ""
    try:
        stat = os.stat(path)
    except OSError:
        return "unknown"
    key = (path, stat.st_mtime, stat.st_size)
    if key not in _file_digests:
        _file_digests[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    return _file_digests[key]


def importable_name(function) -> tuple[str, str] | None:
    """``(module, name)`` by which a generated module can import ``function`` (a numba
    dispatcher defined at the top level of an importable module), or None (a kernel defined in
    ``__main__``, in a function or under another name)."""
    py_func = getattr(function, "py_func", None)
    if py_func is None:
        return None
    module, name = py_func.__module__, py_func.__name__
    if module == "__main__" or py_func.__qualname__ != name or module not in sys.modules:
        return None
    if getattr(sys.modules[module], name, None) is not function:
        return None
    return module, name


def generated_module(stem: str, source: str) -> ModuleType:
    """Import ``source`` as a module written to :func:`kernel_cache_dir`, named after ``stem``
    and a digest of the source; the file is written once (atomically, never rewritten, so that
    numba's cache of the kernels in it stays valid) and imported once per process."""
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    name = f"wbmpc_generated_{stem}_{digest}"
    if name in _generated:
        return _generated[name]
    folder = kernel_cache_dir()
    path = folder / f"{name}.py"
    if not path.is_file():
        fd, partial = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".py")
        with os.fdopen(fd, "w") as handle:
            handle.write(source)
        try:
            os.link(partial, path)  # fails if another process wrote it first: keep theirs
        except FileExistsError:
            pass
        finally:
            os.unlink(partial)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    _generated[name] = module
    return module
