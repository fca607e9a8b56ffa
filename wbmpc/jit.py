"""Options of the compiled (numba) kernels, in one place.

- ``cache=True``: compiled code is kept next to the module (``__pycache__``) and loaded by later
  processes; only the first run on a machine compiles.
- ``error_model="numpy"``: a division by zero gives inf or NaN, as in the numpy reference
  implementation, instead of raising; numba's default inserts a check and an exception path at
  every division.
- ``nogil=True``: kernels release the GIL.

:func:`kernel` is for functions Python calls; :func:`helper` for functions only other kernels
call (no CPython wrapper is compiled for them); :func:`inline_helper` for small ones inlined.
"""

from __future__ import annotations

from numba import njit

__all__ = ["OPTIONS", "kernel", "helper", "inline_helper"]

OPTIONS = dict(cache=True, nogil=True, error_model="numpy")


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
