"""Base classes of the MPC cost terms, and the fixed signature of their compiled kernels.

Every term is evaluated over a whole horizon at once. A state term sees the
:class:`~wbmpc.model.NodeKinematics` of the nodes and their times; an input term sees the
stage inputs. Conventions: ``value = weight * c(x)``, ``gradient = dvalue/dx`` with respect to
the tangent state (or the input), ``hessian`` a positive semi-definite (Gauss-Newton)
approximation of ``d2value/dx2``, exact where the term is quadratic in a linear function of x.

A term provides

- :meth:`~StateCost.evaluate` (numpy / pinocchio, required): per-node values; with
  ``grad``, ``hess`` given it *adds* its gradient and Hessian into them. This is the reference
  implementation the tests hold everything else to;
- optionally a compiled kernel: the class attribute ``kernel``, a numba function of the fixed
  signature below, and :meth:`~StateCost.kernel_data`, its parameters packed in one float
  array (and :meth:`~StateCost.update_kernel_data` for what changes with time). A
  :class:`~wbmpc.costs.CostSum` composes the kernels of its terms into one compiled call
  (:mod:`wbmpc.costs.composition`).

State kernel::

    kernel(K, X, ee_position, ee_rotation, J_local, J_position, base_position, base_rotation,
           data, derivatives, grad, hess, values)

with ``X`` (K, nq) the configurations, the :class:`~wbmpc.model.NodeKinematics` arrays,
``data`` the term's 1-D parameter block, ``derivatives`` a bool; it writes ``values[k]`` for
k < K and, with ``derivatives``, adds into ``grad`` (K, nx) and ``hess`` (K, nx, nx).

Input kernel::

    kernel(U, data, derivatives, grad, hess, values)

with ``U`` (N, nu); ``values`` (N,), ``grad`` (N, nu), ``hess`` (N, nu, nu).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from ..model.node_kinematics import NodeKinematics

__all__ = ["CostTerm", "StateCost", "InputCost", "parameter_revision", "kernel_of"]

#: Counts every change of a term's weight (any term): a composed sum repacks its kernels'
#: parameters when it has moved (:func:`parameter_revision`).
_revision = [0]


def parameter_revision() -> int:
    """A number that changes whenever the weight of any cost term changes."""
    return _revision[0]


def kernel_of(term: "CostTerm"):
    """The compiled kernel of ``term`` (its ``kernel``, as a class attribute or set on the
    instance), or None. Read through the class: a numba function stored as a class attribute is
    a descriptor, and ``term.kernel`` would bind it as a method."""
    own = vars(term).get("kernel")
    return own if own is not None else getattr(type(term), "kernel", None)


class CostTerm(ABC):
    """A weighted cost term.

    Attributes:
        name: Short identifier of the term's kind (a :class:`~wbmpc.costs.CostSum` names its
            entries itself).
        weight: Non-negative multiplier (the paper's lambda_i), dimensionless. It can be set
            at any time; a sum uses the new value from its next evaluation on.
        kernel: The compiled kernel (see the module docstring), or None.
    """

    name: str = "cost"
    kernel: ClassVar[object | None] = None

    def __init__(self, weight: float):
        self.weight = weight

    @property
    def weight(self) -> float:
        return self._weight

    @weight.setter
    def weight(self, value: float) -> None:
        value = float(value)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{self.name}: weight must be finite and >= 0, got {value}")
        self._weight = value
        _revision[0] += 1

    def kernel_data(self, size: int) -> np.ndarray:
        """The parameters of :attr:`kernel` as one 1-D float array, for ``size`` nodes (a state
        term) or stages (an input term). Terms with a kernel implement it."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled kernel")


class StateCost(CostTerm):
    """A cost term on the state at each node."""

    name = "state_cost"

    @abstractmethod
    def evaluate(
        self,
        Q: np.ndarray,
        kin: NodeKinematics,
        times: np.ndarray,
        grad: np.ndarray | None = None,
        hess: np.ndarray | None = None,
    ) -> np.ndarray:
        """Per-node values (K,); adds into ``grad`` (K, nx) and ``hess`` (K, nx, nx) if given."""

    def update_kernel_data(self, data: np.ndarray, times: np.ndarray) -> None:
        """Refresh, in ``data`` (the block :meth:`kernel_data` made), what depends on the node
        times [s] (a reference sampled at them); the default changes nothing."""

    def check_dimensions(self, nq: int, nx: int) -> None:
        """Raise ``ValueError`` if the term cannot act on configurations of size ``nq`` with
        tangent size ``nx`` (called when the term joins a sum bound to a robot)."""


class InputCost(CostTerm):
    """A cost term on the input of each stage."""

    name = "input_cost"

    @abstractmethod
    def evaluate(
        self,
        U: np.ndarray,
        grad: np.ndarray | None = None,
        hess: np.ndarray | None = None,
    ) -> np.ndarray:
        """Per-stage values (K,); adds into ``grad`` (K, nu) and ``hess`` (K, nu, nu) if given."""

    def check_dimensions(self, nu: int) -> None:
        """Raise ``ValueError`` if the term cannot act on inputs of size ``nu``."""
