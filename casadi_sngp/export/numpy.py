"""NumPy export: a fast vectorised callable ``f(X) -> y`` for an :class:`Expression`.

The callable runs a precompiled program over the DAG: one NumPy kernel per *reachable* node, each node
computed once (shared sub-expressions stay shared), constant-valued sub-expressions folded to scalars up
front, and intermediate arrays released as soon as their last user has run. The per-op kernels are the
reference implementations of :data:`casadi_sngp.sngp.primitives.PRIMITIVES`, so the result is
bit-for-bit the one of :meth:`Expression.evaluate`.

This module also hosts the small graph helpers shared by the other export targets
(:func:`reachable_nodes`, :func:`constant_values`, :func:`build_graph`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from casadi_sngp.sngp.expression import Expression
from casadi_sngp.sngp.primitives import HEAD_LIMIT, PRIMITIVES

__all__ = ["to_numpy", "NUMPY_OPS", "reachable_nodes", "constant_values", "build_graph"]

#: op name -> NumPy kernel (the reference semantics; one table, no branching on names)
NUMPY_OPS: dict[str, Callable[..., np.ndarray]] = {name: prim.numpy for name, prim in PRIMITIVES.items()}


def _check_expression(expr) -> Expression:
    if not isinstance(expr, Expression):
        raise ValueError(f"expected a casadi_sngp Expression, got {type(expr).__name__}")
    return expr


def reachable_nodes(expr: Expression, leaves=()) -> list[int]:
    """Indices of the nodes the root depends on (root included), in increasing (topological) order.

    Nodes in ``leaves`` (e.g. folded constants) are kept but their operands are not followed.
    """
    _check_expression(expr)
    needed = [False] * len(expr.nodes)
    needed[expr.root] = True
    for i in range(expr.root, -1, -1):
        if needed[i] and i not in leaves:
            for a in expr.nodes[i].args:
                needed[a] = True
    return [i for i, flag in enumerate(needed) if flag]


def constant_values(expr: Expression) -> dict[int, float]:
    """Map node index -> value for every reachable constant-valued node (no variable below it).

    Values are computed with the reference NumPy semantics (protected operators, head clamp), so a
    folded constant equals what :meth:`Expression.evaluate` computes for that node.
    """
    vals: dict[int, float] = {}
    with np.errstate(all="ignore"):
        for i in reachable_nodes(expr):
            node = expr.nodes[i]
            if node.op == "const":
                vals[i] = float(node.value)
            elif node.op == "var":
                continue
            elif all(a in vals for a in node.args):
                v = NUMPY_OPS[node.op](*(np.full(1, vals[a]) for a in node.args))
                if node.head:
                    v = np.clip(v, -HEAD_LIMIT, HEAD_LIMIT)
                vals[i] = float(np.asarray(v, dtype=float).reshape(-1)[0])
    return vals


def build_graph(expr: Expression, ops: dict, *, constant, variable, clamp, consts: dict[int, float] | None = None):
    """Build a target's object for ``expr`` bottom-up, each reachable node once (shared nodes stay shared).

    ``ops`` maps op names to builders; ``constant(value)`` and ``variable(index)`` build the leaves;
    ``clamp(v)`` applies the head clamp. Nodes in ``consts`` (folded constants) become ``constant``.
    Returns the object of the root.
    """
    consts = {} if consts is None else consts
    built: dict[int, object] = {}
    for i in reachable_nodes(expr, consts):
        node = expr.nodes[i]
        if i in consts:
            built[i] = constant(consts[i])
        elif node.op == "const":
            built[i] = constant(float(node.value))
        elif node.op == "var":
            built[i] = variable(node.var)
        else:
            v = ops[node.op](*(built[a] for a in node.args))
            built[i] = clamp(v) if node.head else v
    return built[expr.root]


def to_numpy(expr: Expression) -> Callable[[np.ndarray], np.ndarray]:
    """Return ``f`` with ``f(X)`` of shape (n,) for ``X`` of shape (n, len(expr.variables)).

    Vectorised over rows (no per-row Python); agrees bit-for-bit with ``expr.evaluate(X)``.
    """
    _check_expression(expr)
    n_vars = len(expr.variables)
    consts = constant_values(expr)
    order = reachable_nodes(expr, consts)
    root = expr.root

    if root in consts:
        value = consts[root]

        def constant_fn(X) -> np.ndarray:
            X = _as_input(X, n_vars)
            return np.full(X.shape[0], value)

        constant_fn.__doc__ = f"constant expression = {value!r}"
        return constant_fn

    # program: (output slot, kernel, operand slots, head, var column)
    slot_of: dict[int, int] = {}
    scalars: list[float] = []  # folded constants used by the program
    program: list[tuple] = []
    last_use: dict[int, int] = {}
    for i in order:
        node = expr.nodes[i]
        if i in consts:
            continue
        for a in node.args:
            last_use[a] = i
    n_slots = 0
    for i in order:
        node = expr.nodes[i]
        if i in consts:
            # a folded constant is used only if some non-constant node reads it
            if i in last_use:
                scalars.append(consts[i])
                slot_of[i] = -len(scalars)  # negative slot: index into scalars
            continue
        slot_of[i] = n_slots
        n_slots += 1
        if node.op == "var":
            program.append((slot_of[i], None, (), False, node.var, ()))
        else:
            free = tuple(slot_of[a] for a in set(node.args) if last_use.get(a) == i and slot_of[a] >= 0)
            program.append((slot_of[i], NUMPY_OPS[node.op], tuple(slot_of[a] for a in node.args), node.head, None, free))
    out_slot = slot_of[root]
    scalars_t = tuple(scalars)

    def fn(X) -> np.ndarray:
        X = _as_input(X, n_vars)
        values: list = [None] * n_slots
        with np.errstate(all="ignore"):
            for out, kernel, args, head, col, free in program:
                if kernel is None:
                    values[out] = X[:, col]
                    continue
                v = kernel(*(values[a] if a >= 0 else scalars_t[-a - 1] for a in args))
                if head:
                    v = np.clip(v, -HEAD_LIMIT, HEAD_LIMIT)
                values[out] = v
                for a in free:
                    values[a] = None
        result = np.asarray(values[out_slot], dtype=float)
        return np.array(np.broadcast_to(result, (X.shape[0],)), dtype=float)

    fn.__doc__ = f"vectorised NumPy evaluation of an SNGP expression over {expr.variables}"
    return fn


def _as_input(X, n_vars: int) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != n_vars:
        raise ValueError(f"X must have shape (n, {n_vars}); got {X.shape}")
    return X
