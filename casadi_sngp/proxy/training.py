"""The proxy's training set (SPEC §4): grid states, their candidate next states (``Plant.step_all``),
RHS (``ValueFunction.rhs``), order classes and weights. Imports plants and value functions only."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_choice
from ..plants.plant import Plant
from ..value.value_function import ValueFunction

__all__ = ["ProxyTrainingSet", "make_training_set", "order_classes", "goal_weights", "TIE_RTOL", "WEIGHTINGS"]

#: Two values closer than TIE_RTOL · max(1, |value|) share an order class. RHS values come out of the same
#: floating-point computation, so only genuinely equal outcomes (e.g. two actions that drive the state
#: into the same clipped bound) tie; the tolerance only absorbs round-off.
TIE_RTOL = 1e-9


def order_classes(values: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """Rank classes along the last axis: 0 for the largest value, equal (within ``rtol``) values share a class.

    ``values`` has shape (..., M); the result has the same shape, dtype int.
    """
    values = np.asarray(values, dtype=float)
    order = np.argsort(-values, axis=-1, kind="stable")
    sorted_vals = np.take_along_axis(values, order, axis=-1)
    gaps = -np.diff(sorted_vals, axis=-1)  # ≥ 0
    scale = rtol * np.maximum(1.0, np.abs(sorted_vals[..., :-1]))
    steps = np.concatenate([np.zeros(values.shape[:-1] + (1,), dtype=int), (gaps > scale).astype(int)], axis=-1)
    ranks_sorted = np.cumsum(steps, axis=-1)
    classes = np.empty_like(ranks_sorted)
    np.put_along_axis(classes, order, ranks_sorted, axis=-1)
    return classes


def scaled_goal_distance(plant: Plant, X: np.ndarray) -> np.ndarray:
    """Euclidean distance to the goal after scaling every state variable to [0, 1] (wrapped where the
    dimension wraps)."""
    diff = np.abs(X - plant.goal) / plant.span
    for j, rule in enumerate(plant.boundary):
        if rule == "wrap":
            diff[:, j] = np.minimum(diff[:, j], 1.0 - diff[:, j])
    return np.sqrt(np.sum(diff**2, axis=1))


#: sample weightings of the fitness: w = 1/d^p for p = 2 (SPEC §4, the paper), 1, 0 (all equal)
WEIGHTINGS = {"inverse_square": 2.0, "inverse": 1.0, "uniform": 0.0}


def goal_weights(plant: Plant, X: np.ndarray, weighting: str = "inverse_square") -> np.ndarray:
    """w(x) = 1 / d(x, x*)² (SPEC §4); a sample at the goal gets the weight of the nearest non-goal sample.

    ``weighting="inverse"`` uses 1/d and ``"uniform"`` weighs every sample alike (then the fitness
    counts the unfitted samples, i.e. it targets coverage itself).
    """
    check_choice(weighting, WEIGHTINGS, "weighting")
    power = WEIGHTINGS[weighting]
    d = scaled_goal_distance(plant, X)
    at_goal = d < 1e-12
    if at_goal.all():
        raise ValueError("every training state is the goal state; weights are undefined")
    w = np.empty_like(d)
    w[~at_goal] = 1.0 / d[~at_goal] ** power
    w[at_goal] = 1.0 / np.min(d[~at_goal]) ** power
    return w


@dataclass(frozen=True, eq=False)
class ProxyTrainingSet:
    """For every training state x^i and action u^j: f(x^i, u^j), RHS(x^i, u^j) and its order class."""

    plant: Plant
    #: training states x^i, shape (N, n_x)
    states: np.ndarray
    #: candidate actions u^j, shape (M, n_u)
    actions: np.ndarray
    #: f(x^i, u^j), shape (N, M, n_x) — the proxy's inputs, in physical units
    next_states: np.ndarray
    #: RHS(x^i, u^j) = r + γ V̂(f), shape (N, M)
    rhs: np.ndarray
    #: order classes o^j (0 = best), shape (N, M)
    classes: np.ndarray
    #: w(x^i), shape (N,)
    weights: np.ndarray

    @property
    def n_samples(self) -> int:
        return self.states.shape[0]

    @property
    def n_candidates(self) -> int:
        return self.actions.shape[0]

    @property
    def best(self) -> np.ndarray:
        """True where u^j is in RHS's best class, shape (N, M)."""
        return self.classes == 0

    @property
    def variable_names(self) -> tuple[str, ...]:
        return self.plant.state_names

    def proxy_scores(self, proxy) -> np.ndarray:
        """P(f(x^i, u^j)) of ``proxy`` on the stored next states, shape (N, M)."""
        return proxy.scores(self.plant, self.states, self.actions, self.next_states)

    def inputs(self) -> np.ndarray:
        """The proxy's inputs f(x^i, u^j) flattened *action-major* (all states for u^1, then for u^2 …),
        shape (M·N, n_x): the fitness then reduces over actions with contiguous element-wise maxima."""
        return self.next_states.transpose(1, 0, 2).reshape(-1, self.next_states.shape[-1])


def make_training_set(
    plant: Plant, value_function: ValueFunction, states: np.ndarray | None = None, *, weighting: str = "inverse_square"
) -> ProxyTrainingSet:
    """The training set of SPEC §4 on the value function's grid states (or on given states);
    ``weighting`` chooses the sample weights (:func:`goal_weights`)."""
    check_choice(weighting, WEIGHTINGS, "weighting")  # before the transitions, not after
    value_function.check_plant(plant)
    X = value_function.grid.points if states is None else plant.check_states(states, "states")
    actions = plant.actions
    Xn = plant.step_all_unchecked(X, actions)
    rhs = value_function.rhs_unchecked(plant, X, actions, next_states=Xn)
    return ProxyTrainingSet(
        plant=plant,
        states=X,
        actions=actions,
        next_states=Xn,
        rhs=rhs,
        classes=order_classes(rhs),
        weights=goal_weights(plant, X, weighting),
    )
