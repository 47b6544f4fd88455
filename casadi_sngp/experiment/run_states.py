"""The states a run works on: its evaluation, held-out and training-stream starts, and the states its
proxies are fitted on (V̂'s grid or samples, or the states the Baseline visits).

Each set comes from a seed stream of its own. ``run_training_set`` is the one place a run's training set
is made (``reproduce``, ``Run.training_set``, the C controller's Hybrid flags); ``--training-from
baseline`` / ``explore`` take its states from :func:`visited_states`, ``--training-states`` subsamples them.
"""

from __future__ import annotations

import numpy as np

from ..plants.plant import Plant
from ..policy.base import Policy
from ..policy.baseline import BaselinePolicy
from ..proxy.training import make_training_set, subsample_training_set
from .config import ReproduceConfig
from .simulate import sample_initial_states, simulate

__all__ = ["evaluation_states", "training_starts", "run_training_set", "visited_states", "VISITED_RUNS", "EXPLORE_RATE"]

# stream tags for the two evaluation sets and the training starts (kept apart from the proxy seeds,
# which use small indices)
_EVAL_STREAM = 1_000_001
_HELDOUT_STREAM = 1_000_002
_TRAINING_STREAM = 1_000_003


def evaluation_states(plant, sims: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation set and the held-out set of a run seeded ``seed``: ``sims`` uniform states each."""
    return tuple(sample_initial_states(plant, sims, seed=[seed, stream]) for stream in (_EVAL_STREAM, _HELDOUT_STREAM))


def training_starts(plant, sims: int, seed: int) -> np.ndarray:
    """The training stream of initial states of a run seeded ``seed`` (never an evaluation state)."""
    return sample_initial_states(plant, sims, seed=[seed, _TRAINING_STREAM])


# the visited runs' starts and their random actions
_VISITED_STREAM = 1_000_004
_EXPLORE_STREAM = 1_000_005
#: initial states of the Baseline runs whose visited states ``--training-from baseline`` fits on
VISITED_RUNS = 100
#: ``--training-from explore``: the share of steps on which those runs take a random action instead
EXPLORE_RATE = 0.2


class _Exploring(Policy):
    """The Baseline, but on a seeded random share of the steps a uniformly drawn action of U."""

    def __init__(self, baseline: BaselinePolicy, rate: float, seed):
        self.plant, self._baseline, self._rate = baseline.plant, baseline, rate
        self._rng = np.random.default_rng(seed)

    def act(self, X: np.ndarray) -> np.ndarray:
        U = self._baseline.act(X)
        explore = self._rng.random(len(X)) < self._rate
        pick = self._rng.integers(len(self.plant.actions), size=len(X))
        return np.where(explore[:, None], self.plant.actions[pick], U)


def visited_states(plant: Plant, value_function, *, explore: float = 0.0) -> np.ndarray:
    """The non-terminal states the Baseline visits in :data:`VISITED_RUNS` runs of the plant's horizon
    from initial states drawn from its initial box (:attr:`~casadi_sngp.plants.Plant.initial_bounds`),
    with the goal added, shape (N, n_x); with ``explore`` > 0 a seeded random action of U replaces the
    Baseline's on that share of the steps (the states around its path, where a formula that strays
    from it needs to be right too). Seeded by streams of their own and no run seed: like the grid, the
    training states are part of the problem, the same for every proxy seed."""
    starts = sample_initial_states(plant, VISITED_RUNS, seed=[0, _VISITED_STREAM])
    policy = BaselinePolicy(plant, value_function)
    if explore > 0:
        policy = _Exploring(policy, float(explore), [0, _EXPLORE_STREAM])
    traj = simulate(plant, policy, starts)
    live = np.arange(traj.states.shape[1])[None, :] < traj.lengths[:, None]
    X = traj.states[live]
    return np.vstack([X, plant.goal[None, :]])


def run_training_set(plant: Plant, value_function, cfg: ReproduceConfig):
    """The training set a run with ``cfg`` fits its proxies on — and takes its Hybrid policies' fitted
    flags and the rate penalty's proxy scale from (proxy inputs, fitted actions, input penalty, weights)."""
    states = None
    if cfg.training_from != "grid":
        states = visited_states(plant, value_function, explore=EXPLORE_RATE if cfg.training_from == "explore" else 0.0)
    training = make_training_set(plant, value_function, states, weighting=cfg.weighting, proxy_inputs=cfg.proxy_inputs,
                                 input_penalty=cfg.input_penalty, **cfg.fit_options(plant))
    # a fixed subsample (seed 0: the training states are part of the problem, like the grid, not of a seed)
    return subsample_training_set(training, cfg.training_states, seed=0)
