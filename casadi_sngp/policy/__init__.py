"""Policies: a batch of states in, a batch of actions out."""

from .base import ArgmaxPolicy, Policy, candidate_next_states
from .baseline import BaselinePolicy, baseline_policy, rhs_values
from .continuous import ContinuousProxyPolicy, hybrid_continuous_policy, proxy_objective
from .proxy_policies import HybridPolicy, RawPolicy, action_grid, hybrid_grid_policy, hybrid_policy, raw_policy

__all__ = [
    "Policy",
    "ArgmaxPolicy",
    "candidate_next_states",
    "BaselinePolicy",
    "baseline_policy",
    "rhs_values",
    "RawPolicy",
    "HybridPolicy",
    "action_grid",
    "raw_policy",
    "hybrid_policy",
    "hybrid_grid_policy",
    "ContinuousProxyPolicy",
    "hybrid_continuous_policy",
    "proxy_objective",
]
