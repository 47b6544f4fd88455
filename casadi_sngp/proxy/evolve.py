"""Evolve a proxy P with SNGP on the order-class fitness (SPEC §4–5)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..sngp.engine import SNGP
from .fitness import OrderClassFitness, fitted_flags
from .proxy import Proxy
from .training import ProxyTrainingSet

__all__ = ["EvolvedProxy", "evolve_proxy", "proxy_seed"]


def proxy_seed(seed: int, index: int) -> int:
    """The seed of proxy ``index`` of a run seeded ``seed``: independent streams, stable across versions."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True, eq=False)
class EvolvedProxy:
    proxy: Proxy
    seed: int
    fitness: float
    coverage: float
    #: c^i per training state, shape (N,)
    fitted: np.ndarray
    #: best fitness after each iteration
    history: np.ndarray
    iterations: int
    seconds: float
    stopped_by: str


def evolve_proxy(
    training_set: ProxyTrainingSet,
    *,
    seed: int,
    iterations: int = 5000,
    time_limit: float = 300.0,
    progress: bool = False,
    **sngp_options,
) -> EvolvedProxy:
    """Run SNGP once (a pure function of ``seed`` unless the time limit stops it) and wrap the best node.

    ``sngp_options`` go to :class:`~casadi_sngp.sngp.SNGP` (population_size, selection, constants …).
    """
    fitness = OrderClassFitness(training_set)
    engine = SNGP(max_iterations=iterations, time_limit=time_limit, random_state=seed, progress=progress, **sngp_options)
    plant = training_set.plant
    # SNGP searches on inputs scaled to [-1, 1] so that its constants (order 0.1 … 10) suit every plant;
    # the result is composed back into an expression of the physical next state.
    offset = (plant.state_lower + plant.state_upper) / 2
    scale = 2.0 / plant.span
    t0 = time.perf_counter()
    result = engine.run((training_set.inputs() - offset) * scale, fitness, variable_names=training_set.variable_names)
    seconds = time.perf_counter() - t0
    expression = result.best_expression.with_affine_inputs(offset, scale)
    proxy = Proxy(expression, inputs="next_state", info={"seed": int(seed)})
    P = proxy.scores(training_set.plant, training_set.states, training_set.actions, training_set.next_states)
    fitted = fitted_flags(P, training_set.best)
    return EvolvedProxy(
        proxy=proxy,
        seed=int(seed),
        fitness=float(fitness(P.T.reshape(1, -1))[0]),
        coverage=float(fitted.mean()),
        fitted=fitted,
        history=np.asarray(result.history, dtype=float),
        iterations=int(result.iterations),
        seconds=seconds,
        stopped_by=str(result.stopped_by),
    )
