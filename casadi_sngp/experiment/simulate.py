"""Closed-loop simulation of many initial states at once, and the seeded initial-state sampler."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_positive_int
from ..plants.plant import Plant
from ..policy.base import Policy

__all__ = ["Trajectories", "simulate", "sample_initial_states", "horizon_steps", "input_total_variation", "input_switches"]


@dataclass(frozen=True, eq=False)
class Trajectories:
    """Closed-loop runs from n initial states over T sampling periods (what :func:`simulate` returns).

    Parameters
    ----------
    states : ndarray, shape (n, T + 1, n_x)
        The states; ``states[:, 0]`` are the initial states.
    actions : ndarray, shape (n, T, n_u)
        The action applied at every step.
    rewards : ndarray, shape (n, T)
        r_k = r(x_k, u_k, x_{k+1}).
    ts : float
        The sampling period in seconds.
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    ts: float

    @property
    def returns(self) -> np.ndarray:
        """Σ_k r_k per run (undiscounted, as in the paper's tables), shape (n,)."""
        return self.rewards.sum(axis=1)

    @property
    def time(self) -> np.ndarray:
        """The time of every state, 0, ts, …, T·ts, shape (T + 1,)."""
        return np.arange(self.states.shape[1]) * self.ts

    @property
    def input_total_variation(self) -> np.ndarray:
        """Input chattering as an actuator feels it: Σ_k |u_{k+1} − u_k| / duration per run and action
        dimension (units of u per second), shape (n, n_u)."""
        return input_total_variation(self.actions, self.ts)

    def scaled_input_tv(self, span) -> float:
        """The input TV the rate penalty and the proxy choice compare: per run, Σ over action dimensions
        of TV/span (``span``: the action box's extent), averaged over the runs."""
        return float(np.mean(np.sum(self.input_total_variation / span, axis=1)))

    @property
    def input_switches(self) -> np.ndarray:
        """Steps at which the input changes (in any dimension), per run, shape (n,)."""
        return input_switches(self.actions)


def input_total_variation(actions: np.ndarray, ts: float) -> np.ndarray:
    """Σ_k |u_{k+1} − u_k| over a run divided by its duration (T·ts), per run and action dimension;
    ``actions`` of shape (n, T, n_u) (or (T, n_u) for one run)."""
    a = np.asarray(actions, dtype=float)
    single = a.ndim == 2
    a = a[None] if single else a
    if a.ndim != 3:
        raise ValueError(f"actions must have shape (n, T, n_u) or (T, n_u); got {np.shape(actions)}")
    tv = np.abs(np.diff(a, axis=1)).sum(axis=1) / (a.shape[1] * ts)
    return tv[0] if single else tv


def input_switches(actions: np.ndarray) -> np.ndarray:
    """How many times the input changes between consecutive steps (any dimension), per run."""
    a = np.asarray(actions, dtype=float)
    single = a.ndim == 2
    a = a[None] if single else a
    if a.ndim != 3:
        raise ValueError(f"actions must have shape (n, T, n_u) or (T, n_u); got {np.shape(actions)}")
    changes = (np.diff(a, axis=1) != 0).any(axis=2).sum(axis=1)
    return changes[0] if single else changes


def horizon_steps(plant: Plant, horizon: float | None = None) -> int:
    """Number of sampling periods in ``horizon`` seconds (default: the plant's evaluation horizon)."""
    horizon = float(plant.defaults.get("horizon", 1.0) if horizon is None else horizon)
    if not horizon > 0:
        raise ValueError(f"horizon must be positive; got {horizon}")
    return int(round(horizon / plant.ts))


def simulate(plant: Plant, policy: Policy, X0, *, steps: int | None = None, horizon: float | None = None) -> Trajectories:
    """Run ``policy`` in closed loop from every row of ``X0``, all runs at once.

    At step k the policy gets the actions of step k − 1 (:meth:`Policy.act_after`; None at k = 0).

    Parameters
    ----------
    plant : Plant
        The plant (its dynamics and reward).
    policy : Policy
        The controller.
    X0 : array_like, shape (n, n_x)
        The initial states.
    steps : int, optional
        Sampling periods to simulate.
    horizon : float, optional
        Seconds to simulate instead (default: the plant's evaluation horizon, :func:`horizon_steps`).

    Returns
    -------
    Trajectories
    """
    X = plant.check_states(X0, "X0")
    T = check_positive_int(steps, "steps") if steps is not None else horizon_steps(plant, horizon)
    n = X.shape[0]
    states = np.empty((n, T + 1, plant.n_states))
    actions = np.empty((n, T, plant.n_actions))
    rewards = np.empty((n, T))
    states[:, 0] = X
    U_prev = None
    for k in range(T):
        U = np.asarray(policy.act_after(X, U_prev), dtype=float).reshape(n, plant.n_actions)
        Xn = plant.step_unchecked(X, U)
        rewards[:, k] = plant.reward_unchecked(X, U, Xn)
        actions[:, k] = U
        states[:, k + 1] = Xn
        X, U_prev = Xn, U
    return Trajectories(states=states, actions=actions, rewards=rewards, ts=plant.ts)


def sample_initial_states(plant: Plant, n: int, seed: int = 0) -> np.ndarray:
    """``n`` states drawn uniformly over the plant's domain with a seeded generator, shape (n, n_x)."""
    n = check_positive_int(n, "n")
    rng = np.random.default_rng(seed)
    return plant.state_lower + rng.random((n, plant.n_states)) * plant.span
