"""Experiments: closed-loop simulation, evaluation, the paper's reproduction and its typed results.

``config`` (the run's settings) → ``reproduce`` (the pipeline, with ``checkpoint``) → ``results``
(typed results and the results.json schema) → ``report`` (files and figures, a pure view);
``paper`` holds the paper's own numbers for its two benchmarks.
"""

from .optimal_control import OptimalControlResult, optimal_control
from .run import Run, build_policies
from .simulate import Trajectories, horizon_steps, sample_initial_states, simulate

__all__ = ["Trajectories", "simulate", "sample_initial_states", "horizon_steps", "optimal_control", "OptimalControlResult",
           "Run", "build_policies"]
