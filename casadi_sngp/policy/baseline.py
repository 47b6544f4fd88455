"""The paper's Baseline policy: h(x) = argmax_u RHS(x, u), RHS = r(x, u) + γ V̂(f(x, u)) from
:meth:`casadi_sngp.value.ValueFunction.rhs`."""

from __future__ import annotations

import numpy as np

from ..plants.plant import Plant
from ..value.value_function import ValueFunction
from .base import ArgmaxPolicy

__all__ = ["BaselinePolicy", "baseline_policy"]


class BaselinePolicy(ArgmaxPolicy):
    """Greedy in the value function: the paper's Baseline."""

    def __init__(self, plant: Plant, value_function: ValueFunction, actions: np.ndarray | None = None):
        super().__init__(plant, actions)
        value_function.check_plant(plant)
        self.value_function = value_function

    def scores(self, X: np.ndarray) -> np.ndarray:
        """RHS(x, u) = r + γ V̂(f(x, u)) of every candidate action, shape (n, M)."""
        return self.value_function.rhs_unchecked(self.plant, X, self.actions)

    def __repr__(self) -> str:
        return f"BaselinePolicy({self.plant.name!r}, |U|={len(self.actions)})"


def baseline_policy(plant: Plant, value_function: ValueFunction, actions=None) -> BaselinePolicy:
    """The Baseline: argmax of RHS with ``value_function`` over ``actions`` (default the plant's U)."""
    return BaselinePolicy(plant, value_function, actions)
