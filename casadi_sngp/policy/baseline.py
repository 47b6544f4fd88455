"""The Baseline policy of SPEC §6: h(x) = argmax_u r(x, u) + γ V̂(f(x, u))."""

from __future__ import annotations

import numpy as np

from ..plants.plant import Plant
from ..value.value_function import ValueFunction
from .base import ArgmaxPolicy, candidate_next_states

__all__ = ["BaselinePolicy", "rhs_values", "baseline_policy"]


def rhs_values(plant: Plant, vf: ValueFunction, X: np.ndarray, actions: np.ndarray, next_states=None) -> np.ndarray:
    """RHS(x, u) = r(x, u, f(x, u)) + γ V̂(f(x, u)) for every state and candidate action, shape (n, M)."""
    n, M = X.shape[0], actions.shape[0]
    Xn = candidate_next_states(plant, X, actions) if next_states is None else next_states
    flat = Xn.reshape(n * M, -1)
    r = plant.reward_unchecked(np.repeat(X, M, axis=0), np.tile(actions, (n, 1)), flat)
    return (r + vf.gamma * vf(flat)).reshape(n, M)


class BaselinePolicy(ArgmaxPolicy):
    """Greedy in the value function: the paper's Baseline."""

    def __init__(self, plant: Plant, value_function: ValueFunction, actions: np.ndarray | None = None):
        super().__init__(plant, actions)
        if value_function.grid.n_dims != plant.n_states:
            raise ValueError(
                f"value function has {value_function.grid.n_dims} state dimensions, plant {plant.name!r} has {plant.n_states}"
            )
        self.value_function = value_function

    def scores(self, X: np.ndarray) -> np.ndarray:
        return rhs_values(self.plant, self.value_function, X, self.actions)

    def __repr__(self) -> str:
        return f"BaselinePolicy({self.plant.name!r}, |U|={len(self.actions)})"


def baseline_policy(plant: Plant, value_function: ValueFunction, actions=None) -> BaselinePolicy:
    return BaselinePolicy(plant, value_function, actions)
