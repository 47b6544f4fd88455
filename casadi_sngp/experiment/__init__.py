"""Experiments: closed-loop simulation, evaluation and the paper's reproduction."""

from .optimal_control import OptimalControlResult, optimal_control
from .simulate import Trajectories, horizon_steps, sample_initial_states, simulate

__all__ = ["Trajectories", "simulate", "sample_initial_states", "horizon_steps", "optimal_control", "OptimalControlResult"]
