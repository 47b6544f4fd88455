"""Policies: a batch of states in, a batch of actions out."""

from .base import ArgmaxPolicy, Policy, candidate_next_states
from .baseline import BaselinePolicy, baseline_policy, rhs_values

__all__ = ["Policy", "ArgmaxPolicy", "candidate_next_states", "BaselinePolicy", "baseline_policy", "rhs_values"]
