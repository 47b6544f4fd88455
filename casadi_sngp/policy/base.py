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
    """A state-feedback law u = h(x) for a plant (or u = h(x, u_prev): :meth:`act_after`). Call it on a
    batch of states (and, optionally, the previous actions)."""

    plant: Plant

    @abstractmethod
    def act(self, X: np.ndarray) -> np.ndarray:
        """Actions for already-validated states X (n, n_x); returns (n, n_u)."""

    def act_after(self, X: np.ndarray, U_prev: np.ndarray | None) -> np.ndarray:
        """Actions for states X given the previous step's actions U_prev (n, n_u), None at the first
        step. A policy with memory (:class:`~casadi_sngp.policy.RatePenaltyPolicy`) overrides it; by
        default the previous action is ignored."""
        return self.act(X)

    def __call__(self, X, U_prev=None) -> np.ndarray:
        X = self.plant.check_states(X)
        if U_prev is None:
            return self.act(X)
        return self.act_after(X, self.plant.check_actions(U_prev, "U_prev").reshape(X.shape[0], self.plant.n_actions))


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
        """The candidate of the highest score per state (ties to the lowest index), shape (n, n_u)."""
        return self.actions[self.choose(X)]
