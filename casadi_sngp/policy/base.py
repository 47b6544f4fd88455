"""One interface for every policy: a batch of states (n, n_x) in, a batch of actions (n, n_u) out.

Policies are the layer above plants, value functions and proxies: they rank candidate actions by
scores those layers compute (``ValueFunction.rhs``, ``Proxy.scores``, both over ``Plant.step_all``)
and are imported by nothing below them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..plants.plant import Plant

__all__ = ["Policy", "ArgmaxPolicy"]


class Policy(ABC):
    """A state-feedback law u = h(x) for a plant. Call it on a batch of states."""

    plant: Plant

    @abstractmethod
    def act(self, X: np.ndarray) -> np.ndarray:
        """Actions for already-validated states X (n, n_x); returns (n, n_u)."""

    def __call__(self, X) -> np.ndarray:
        X = self.plant.check_states(X)
        return self.act(X)


class ArgmaxPolicy(Policy):
    """h(x) = argmax over a finite candidate set of a score; ties go to the first (lowest-index) action."""

    def __init__(self, plant: Plant, actions: np.ndarray | None = None):
        self.plant = plant
        acts = plant.actions if actions is None else plant.check_actions(actions, "actions")
        self.actions = np.asarray(acts, dtype=float)

    @abstractmethod
    def scores(self, X: np.ndarray) -> np.ndarray:
        """Score of each candidate action, shape (n, M); larger is better."""

    def choose(self, X: np.ndarray) -> np.ndarray:
        """Index of the chosen candidate per state, shape (n,)."""
        return np.argmax(self.scores(X), axis=1)

    def act(self, X: np.ndarray) -> np.ndarray:
        return self.actions[self.choose(X)]
