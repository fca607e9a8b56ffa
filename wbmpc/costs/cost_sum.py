"""The MPC's running cost as a sum of named, weighted terms (paper eq. 4).

``L(x, u) = sum_i w_i c_i(x) + sum_j w_j c_j(u)``: each entry is a name (the key a config's
``weights:`` uses) and a term that carries its weight ``w_i`` (:class:`~wbmpc.costs.cost.StateCost`
or :class:`~wbmpc.costs.cost.InputCost`). Terms are evaluated in the order they were added.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..model.node_kinematics import NodeKinematics
from .cost import InputCost, StateCost
from .fused import FusedCosts

__all__ = ["CostSum"]


class CostSum:
    """Named state and input cost terms, evaluated over a whole horizon.

    Example::

        costs = CostSum()
        costs.add("end_effector", EndEffectorTracking(10.0, reference))
        costs.add("input", InputRegularization(1.0, np.ones(8)))
    """

    def __init__(self, terms: dict[str, StateCost | InputCost] | None = None):
        self._terms: dict[str, StateCost | InputCost] = {}
        self._state_terms: list[StateCost] = []
        self._input_terms: list[InputCost] = []
        self._fused: dict = {}
        self.version = 0  # counts the terms' changes (add), for callers that cache fused()
        for name, term in (terms or {}).items():
            self.add(name, term)

    def add(self, name: str, term: StateCost | InputCost) -> None:
        """Append ``term`` under ``name``; a name is used once."""
        if name in self._terms:
            raise ValueError(f"cost term {name!r} is already in the sum; terms: {', '.join(self._terms)}")
        if not isinstance(term, (StateCost, InputCost)):
            raise TypeError(f"cost term {name!r} is a {type(term).__name__}, not a StateCost or InputCost")
        self._terms[name] = term
        self._state_terms = [t for t in self._terms.values() if isinstance(t, StateCost)]
        self._input_terms = [t for t in self._terms.values() if isinstance(t, InputCost)]
        self._fused.clear()
        self.version += 1

    def __getitem__(self, name: str) -> StateCost | InputCost:
        try:
            return self._terms[name]
        except KeyError:
            raise KeyError(f"no cost term {name!r}; terms: {', '.join(self._terms)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._terms

    def __iter__(self) -> Iterator[str]:
        return iter(self._terms)

    def __len__(self) -> int:
        return len(self._terms)

    @property
    def weights(self) -> dict[str, float]:
        """``{name: weight}`` of every term."""
        return {name: term.weight for name, term in self._terms.items()}

    @property
    def state_terms(self) -> list[StateCost]:
        return list(self._state_terms)

    @property
    def input_terms(self) -> list[InputCost]:
        return list(self._input_terms)

    def evaluate_state(self, Q: np.ndarray, kin: NodeKinematics, times: np.ndarray,
                       grad: np.ndarray | None = None, hess: np.ndarray | None = None,
                       compiled: bool = False) -> np.ndarray:
        """Per-node sum (K,) of the state terms; adds their derivatives into ``grad``, ``hess``.

        ``compiled``: each term's :meth:`~wbmpc.costs.cost.StateCost.evaluate_compiled`.
        """
        values = np.zeros(len(times))
        for term in self._state_terms:
            evaluate = term.evaluate_compiled if compiled else term.evaluate
            values += evaluate(Q, kin, times, grad, hess)
        return values

    def evaluate_input(self, U: np.ndarray, grad: np.ndarray | None = None,
                       hess: np.ndarray | None = None, compiled: bool = False) -> np.ndarray:
        """Per-stage sum (K,) of the input terms; adds their derivatives into ``grad``, ``hess``."""
        values = np.zeros(len(U))
        for term in self._input_terms:
            evaluate = term.evaluate_compiled if compiled else term.evaluate
            values += evaluate(U, grad, hess)
        return values

    def fused(self, nq: int, nv: int, n_nodes: int) -> FusedCosts:
        """The compiled one-call evaluation of every term with its derivatives over
        ``n_nodes`` nodes of a model with ``nq`` configuration and ``nv`` tangent dimensions
        (:class:`~wbmpc.costs.fused.FusedCosts`, built once per shape)."""
        key = (nq, nv, n_nodes)
        if key not in self._fused:
            self._fused[key] = FusedCosts(self._state_terms, self._input_terms, nq, nv, n_nodes)
        return self._fused[key]
