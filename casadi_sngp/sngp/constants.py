"""Constant tuning: hill climbing on the numeric constants of a finished expression.

SNGP builds its constants from a small terminal set (and the head), so an evolved expression's constants
are only roughly right. Tuning keeps the expression's structure and moves its constants, one at a time, by
random relative steps of log-uniform size; a step is kept iff the fitness does not get worse (the same
acceptance as SNGP's). Each round proposes ``batch`` such steps and evaluates them together in one pass of
the graph's :class:`~.expression.Evaluator` (the constants batched as columns), so a round costs about one
vectorised evaluation. The result is a pure function of the seed, and never worse than the start: :func:`tune_constants` returns the start itself if nothing improved it.

A constant shared by several operations in the DAG stays shared: it is one parameter. Any SNGP fitness
plug-in works (a callable mapping outputs of shape (k, n) to k fitness values, lower is better).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_positive_int
from .expression import Evaluator, Expression, expression_constants, with_constants

__all__ = ["ConstantTuning", "tune_constants", "tuning_seed", "expression_constants", "with_constants"]

#: relative step sizes are drawn log-uniformly from this range (10^-4 … 10^-1)
STEP_RANGE = (-4.0, -1.0)
#: a step also moves a constant by STEP_ABSOLUTE · step in absolute terms, so zero constants can move
STEP_ABSOLUTE = 0.1
#: stream tag of the tuning random numbers, apart from the search's own stream of the same seed
TUNE_STREAM = 7


def tuning_seed(seed: int | None) -> np.random.SeedSequence | None:
    """The tuning stream of a search seeded ``seed`` (None stays None: fresh entropy)."""
    return None if seed is None else np.random.SeedSequence([int(seed), TUNE_STREAM])


@dataclass(frozen=True)
class ConstantTuning:
    expression: Expression
    #: fitness of the start and of the result (≤ start)
    fitness_before: float
    fitness_after: float
    #: rounds run and rounds whose best step was kept
    rounds: int
    accepted: int


def tune_constants(
    expression: Expression,
    X,
    fitness,
    *,
    rounds: int = 250,
    batch: int = 8,
    seed: int | np.random.SeedSequence | None = 0,
) -> ConstantTuning:
    """Hill-climb the constants of ``expression`` on ``fitness`` of its outputs at X (n, n_variables).

    ``rounds`` × ``batch`` candidate steps in all. Returns the tuned expression (the start if no step
    improved it or it has no constants) with both fitness values.
    """
    check_positive_int(rounds, "rounds")
    check_positive_int(batch, "batch")
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != len(expression.variables):
        raise ValueError(f"X must have shape (n, {len(expression.variables)}); got {X.shape}")
    index, current = expression_constants(expression)
    evaluate = Evaluator(expression)  # compiled once for every round's batch
    start = float(np.asarray(fitness(evaluate(X, current[None, :])))[0])
    if index.size == 0:
        return ConstantTuning(expression, start, start, 0, 0)
    rng = np.random.default_rng(seed)
    best, accepted = start, 0
    rows = np.arange(batch)
    for _ in range(rounds):
        which = rng.integers(index.size, size=batch)
        step = 10.0 ** rng.uniform(*STEP_RANGE, size=batch)
        noise = rng.standard_normal((2, batch))
        cand = np.repeat(current[None, :], batch, axis=0)
        cand[rows, which] = cand[rows, which] * (1.0 + step * noise[0]) + STEP_ABSOLUTE * step * noise[1]
        f = np.asarray(fitness(evaluate(X, cand)), dtype=float)
        f = np.where(np.isfinite(f), f, np.inf)
        j = int(np.argmin(f))
        if f[j] <= best:
            best, current = float(f[j]), cand[j]
            accepted += 1
    tuned = with_constants(expression, index, current) if best < start else expression
    return ConstantTuning(tuned, start, min(best, start), rounds, accepted)
