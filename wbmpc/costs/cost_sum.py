"""The MPC's running cost as a sum of named, weighted terms (paper eq. 4).

``L(x, u) = sum_i w_i c_i(x) + sum_j w_j c_j(u)``: each entry is a name (the key a config's
``weights:`` uses) and a term that carries its weight ``w_i`` (:class:`~wbmpc.costs.cost.StateCost`
or :class:`~wbmpc.costs.cost.InputCost`). Terms are evaluated in the order they were added.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..model.node_kinematics import NodeKinematics
from .composition import ComposedCosts
from .cost import CostTerm, InputCost, StateCost

__all__ = ["CostSum"]


class CostSum:
    """Named state and input cost terms, evaluated over a whole horizon.

    Like crocoddyl's cost model sum: terms are added under a name with a weight, found by name
    afterwards (``costs["end_effector"]``), reweighted (``costs["end_effector"].weight = 20``
    or :meth:`set_weight`) and removed. A sum bound to a robot (:meth:`bind`, which the OCP
    does) checks every term's dimensions when it is added.

    Example::

        costs = CostSum()
        costs.add("end_effector", EndEffectorTracking(1.0, reference), weight=10.0)
        costs.add("input", InputRegularization(1.0, np.ones(8)))
        costs["end_effector"].weight = 20.0

    Attributes:
        version: Counts the changes of the set of terms (add, remove), for callers that keep
            a composition (:meth:`compose`).
        dimensions: ``(nq, nx, nu)`` of the robot the sum is bound to, or None.
    """

    def __init__(self, terms: dict[str, StateCost | InputCost] | None = None):
        self._terms: dict[str, StateCost | InputCost] = {}
        self._composed: dict[tuple[int, int], ComposedCosts] = {}
        self.version = 0
        self.dimensions: tuple[int, int, int] | None = None
        for name, term in (terms or {}).items():
            self.add(name, term)

    # ------------------------------------------------------------------ the terms
    def add(self, name: str, term: StateCost | InputCost, weight: float | None = None) -> None:
        """Append ``term`` under ``name`` (a name is used once), with ``weight`` in place of
        its own when given.

        Raises:
            ValueError: the name is taken or empty, or the term does not fit the robot the sum
                is bound to (the message says how).
            TypeError: ``term`` is not a cost term.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"a cost term needs a non-empty name, got {name!r}")
        if name in self._terms:
            raise ValueError(f"cost term {name!r} is already in the sum; terms: {', '.join(self._terms)}")
        if not isinstance(term, (StateCost, InputCost)):
            raise TypeError(f"cost term {name!r} is a {type(term).__name__}, not a StateCost or "
                            "InputCost")
        if self.dimensions is not None:
            self._check(name, term)
        if weight is not None:
            term.weight = weight
        self._terms[name] = term
        self._changed()

    def remove(self, name: str) -> StateCost | InputCost:
        """Take the term ``name`` out of the sum and return it."""
        term = self[name]
        del self._terms[name]
        self._changed()
        return term

    def set_weight(self, name: str, weight: float) -> None:
        """Set the weight of the term ``name``."""
        self[name].weight = weight

    def bind(self, nq: int, nx: int, nu: int) -> None:
        """Check every term against a robot's configuration, tangent and input sizes, and every
        term added from now on.

        Raises:
            ValueError: a term does not fit (the message names it and says how).
        """
        for name, term in self._terms.items():
            self._check(name, term, (nq, nx, nu))
        self.dimensions = (nq, nx, nu)

    def _check(self, name: str, term: CostTerm, dimensions=None) -> None:
        nq, nx, nu = dimensions or self.dimensions
        try:
            if isinstance(term, StateCost):
                term.check_dimensions(nq, nx)
            else:
                term.check_dimensions(nu)
        except ValueError as err:
            raise ValueError(f"cost term {name!r}: {err}") from None

    def _changed(self) -> None:
        self._composed.clear()
        self.version += 1

    def __getitem__(self, name: str) -> StateCost | InputCost:
        try:
            return self._terms[name]
        except KeyError:
            raise KeyError(f"no cost term {name!r}; terms: {', '.join(self._terms) or 'none'}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._terms

    def __iter__(self) -> Iterator[str]:
        return iter(self._terms)

    def __len__(self) -> int:
        return len(self._terms)

    def items(self):
        """``(name, term)`` of every term, in order."""
        return self._terms.items()

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}: {type(t).__name__}(weight={t.weight:g})" for n, t in self._terms.items())
        return f"CostSum({inner})"

    @property
    def weights(self) -> dict[str, float]:
        """``{name: weight}`` of every term."""
        return {name: term.weight for name, term in self._terms.items()}

    @property
    def state_terms(self) -> list[StateCost]:
        """The state terms, in order."""
        return [t for t in self._terms.values() if isinstance(t, StateCost)]

    @property
    def input_terms(self) -> list[InputCost]:
        """The input terms, in order."""
        return [t for t in self._terms.values() if isinstance(t, InputCost)]

    # ------------------------------------------------------------------ evaluation
    def evaluate_state(self, Q: np.ndarray, kin: NodeKinematics, times: np.ndarray,
                       grad: np.ndarray | None = None, hess: np.ndarray | None = None) -> np.ndarray:
        """Per-node sum (K,) of the state terms, each by its own
        :meth:`~wbmpc.costs.cost.StateCost.evaluate` (the reference implementation); adds their
        derivatives into ``grad``, ``hess``."""
        values = np.zeros(len(times))
        for term in self.state_terms:
            values += term.evaluate(Q, kin, times, grad, hess)
        return values

    def evaluate_input(self, U: np.ndarray, grad: np.ndarray | None = None,
                       hess: np.ndarray | None = None) -> np.ndarray:
        """Per-stage sum (K,) of the input terms; adds their derivatives into ``grad``, ``hess``."""
        values = np.zeros(len(U))
        for term in self.input_terms:
            values += term.evaluate(U, grad, hess)
        return values

    def compose(self, n_nodes: int, n_stages: int) -> ComposedCosts:
        """The compiled evaluation of every term over ``n_nodes`` nodes and ``n_stages``
        stages (:class:`~wbmpc.costs.composition.ComposedCosts`), built once per shape and
        set of terms."""
        key = (n_nodes, n_stages)
        if key not in self._composed:
            self._composed[key] = ComposedCosts(self.state_terms, self.input_terms, n_nodes, n_stages)
        return self._composed[key]
