"""Base classes of the MPC cost terms.

Every term is evaluated over a whole horizon at once. A state term sees the
:class:`~wbmpc.model.NodeKinematics` of the nodes and their times; an input term sees the
stage inputs. With ``derivatives=True`` a term *adds* its gradient and Gauss-Newton Hessian
(with respect to the tangent state or the input) into the accumulators it is given, and
returns its per-node values either way. Conventions: ``value = weight * c(x)``,
``gradient = dvalue/dx``, ``hessian`` a positive semi-definite approximation of
``d2value/dx2`` (exact where the term is quadratic in a linear function of x).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..model.node_kinematics import NodeKinematics

__all__ = ["CostTerm", "StateCost", "InputCost"]


class CostTerm(ABC):
    """A weighted cost term.

    Attributes:
        name: Short identifier of the term's kind (a :class:`~wbmpc.costs.CostSum` names its
            entries itself).
        weight: Non-negative multiplier (the paper's lambda_i), dimensionless.
    """

    name: str = "cost"

    def __init__(self, weight: float):
        if not weight >= 0:
            raise ValueError(f"{self.name}: weight must be >= 0, got {weight}")
        self.weight = float(weight)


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

    def evaluate_compiled(self, Q: np.ndarray, kin: NodeKinematics, times: np.ndarray,
                          grad: np.ndarray | None = None, hess: np.ndarray | None = None) -> np.ndarray:
        """The same as :meth:`evaluate`, by a compiled kernel where the term has one (the
        default falls back to :meth:`evaluate`, so a new term works before it is compiled)."""
        return self.evaluate(Q, kin, times, grad, hess)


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

    def evaluate_compiled(self, U: np.ndarray, grad: np.ndarray | None = None,
                          hess: np.ndarray | None = None) -> np.ndarray:
        """The same as :meth:`evaluate`, by a compiled kernel where the term has one."""
        return self.evaluate(U, grad, hess)
