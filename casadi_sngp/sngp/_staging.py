"""The staged smut of :class:`~casadi_sngp.sngp.population.Population`: a changed operand and its
dependents evaluated into the staging buffer, the caches untouched, for ``Population._commit`` or
``Population._discard`` (the hill climber tries a change without an undo record this way).

The hot loop of the search: :func:`stage` reads the population's structure lists and caches directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .primitives import HEAD_LIMIT

__all__ = ["MEMO_SIZE", "Staged", "stage"]

#: most constants whose fitness the population memoises (here and in ``Population.evaluate_all``)
MEMO_SIZE = 1_000_000
_MISSING = object()


@dataclass
class Staged:
    """A smut evaluated into the staging buffer but not yet committed (see ``Population._stage``)."""

    node: int
    slot: int
    old: int
    new: int
    dirty: list
    fitness: np.ndarray
    #: new constant value (float) or None (row node) of every dirty node
    new_values: dict
    #: dirty nodes computed as rows: staging rows [0, len(rows))
    rows: list


def stage(population, node: int, slot: int, operand: int) -> Staged:
    """Change the operand and evaluate ``node`` and its dependents into the staging buffer.

    The caches (``outputs``, ``fitness``, constant values) are untouched: ``Population._commit`` copies
    the staged results in, ``Population._discard`` restores the operand. Cheap paths, none of which
    changes a result: a constant-valued node (head, or tail node over constants only) is computed
    as a scalar and, if its value did not change, does not propagate; constant values reach row
    kernels as scalars (broadcast); the fitness of a constant node comes from the fitness's
    ``constant_fitness`` hook, or is looked up by value when that constant has been seen before.
    """
    if not 0 <= slot < population._arity[node]:
        raise ValueError(f"node {node} has no operand slot {slot}")
    if not population.is_valid_operand(node, operand):
        raise ValueError(f"node {operand} is not a valid operand of {population.region(node)} node {node}")
    old = population._operand0[node] if slot == 0 else population._operand1[node]
    population._set_operand(node, slot, old, operand)
    out, staged = population.outputs, population._staging_rows
    op_code, first, second = population._op_code, population._operand0, population._operand1
    constant_value = population._constant_value
    head_kernels, tail_kernels = population._head_kernels, population._tail_kernels
    memo = population._constant_fitness_memo
    constant_fitness_hook = population._constant_fitness_hook
    tail_start, size = population.tail_start, population.size
    missing = _MISSING
    mark = bytearray(size)
    staged_row: dict[int, int] = {}  # node -> its row in the staging buffer
    new_values: dict[int, float | None] = {}
    dirty: list[int] = []
    constant_slots: list[int] = []  # positions in ``dirty`` of the nodes that came out constant
    constant_results: list[float] = []
    row_slots: list[int] = []  # positions in ``dirty`` of the nodes computed as rows
    k = 0
    with np.errstate(all="ignore"):
        for j in range(node, size):
            p, q = first[j], second[j]
            if j != node and not (mark[p] or mark[q]):
                continue
            a = new_values.get(p, missing)
            if a is missing:
                a = constant_value[p]
            b = new_values.get(q, missing)
            if b is missing:
                b = constant_value[q]
            if a is not None and b is not None:
                v = head_kernels[op_code[j]](a, b)
                if j < tail_start:
                    v = HEAD_LIMIT if v > HEAD_LIMIT else (-HEAD_LIMIT if v < -HEAD_LIMIT else v)
                if v == constant_value[j] and j != node:
                    continue  # unchanged constant: dependents need no re-evaluation
                new_values[j] = v
                constant_slots.append(len(dirty))
                constant_results.append(v)
            else:
                if a is None:
                    r = staged_row.get(p)
                    a = out[p] if r is None else staged[r]
                if b is None:
                    r = staged_row.get(q)
                    b = out[q] if r is None else staged[r]
                tail_kernels[op_code[j]](staged[k], a, b)
                new_values[j] = None
                staged_row[j] = k
                row_slots.append(len(dirty))
                k += 1
            mark[j] = 1
            dirty.append(j)
        n_rows = k
        population.evaluations += len(dirty)
        dirty_fitness = np.empty(len(dirty))
        constant_fitness = None
        # constants whose fitness is not memoised yet: (index in constant_results, staging row, value)
        memo_misses: list[tuple[int, int, float]] = []
        if constant_results:
            if constant_fitness_hook is not None:
                constant_fitness = population._constant_fitness(np.array(constant_results))
            else:
                constant_fitness = np.empty(len(constant_results))
                for t, v in enumerate(constant_results):
                    fv = memo.get(v) if v - v == 0.0 else math.inf  # v - v != 0 for inf/nan
                    if fv is None:
                        staged[k].fill(v)
                        memo_misses.append((t, k, v))
                        k += 1
                    else:
                        constant_fitness[t] = fv
        if k:
            fit = population._fitness_of(staged[:k])
            for t, r, v in memo_misses:
                constant_fitness[t] = fit[r]
                if len(memo) < MEMO_SIZE:
                    memo[v] = float(fit[r])
            if n_rows:
                dirty_fitness[row_slots] = fit[:n_rows]
        if constant_results:
            dirty_fitness[constant_slots] = constant_fitness
    return Staged(node, slot, old, operand, dirty, dirty_fitness, new_values, [dirty[i] for i in row_slots])
