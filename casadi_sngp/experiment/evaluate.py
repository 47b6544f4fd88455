"""Evaluate policies on a set of initial states: returns, P_r against the Baseline, summaries."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plants.plant import Plant
from ..policy.base import Policy
from .simulate import Trajectories, simulate

__all__ = ["MethodEvaluation", "evaluate_policy", "performance_ratio"]


def performance_ratio(baseline_returns: np.ndarray, method_returns: np.ndarray) -> np.ndarray:
    """P_r = return(Baseline) / return(method) per run (returns are negative: > 1 means better)."""
    b = np.asarray(baseline_returns, dtype=float)
    m = np.asarray(method_returns, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        pr = b / m
    # a run that collects no cost at all is as good as it gets: treat 0/0 as a tie
    pr = np.where((b == 0) & (m == 0), 1.0, pr)
    return pr


@dataclass(frozen=True, eq=False)
class MethodEvaluation:
    returns: np.ndarray
    pr: np.ndarray
    trajectories: Trajectories | None = None
    #: Σ|Δu| per second per run and action dimension, shape (n, n_u)
    input_tv: np.ndarray | None = None
    #: input changes per run, shape (n,)
    switches: np.ndarray | None = None

    @property
    def average_return(self) -> float:
        return float(np.mean(self.returns))

    @property
    def average_pr(self) -> float:
        return float(np.mean(self.pr))


def evaluate_policy(
    plant: Plant, policy: Policy, X0: np.ndarray, baseline_returns: np.ndarray | None = None, *, keep: bool = False
) -> MethodEvaluation:
    traj = simulate(plant, policy, X0)
    returns = traj.returns
    pr = performance_ratio(returns if baseline_returns is None else baseline_returns, returns)
    return MethodEvaluation(returns=returns, pr=pr, trajectories=traj if keep else None,
                            input_tv=traj.input_total_variation, switches=traj.input_switches)
