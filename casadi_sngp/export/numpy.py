"""NumPy export: a vectorised callable ``f(X) -> y`` for an SNGP expression.

A thin wrapper of the one NumPy evaluator, :class:`casadi_sngp.sngp.expression.Evaluator` (compiled once
here: each reachable node computed once, constant-valued sub-expressions folded up front, intermediate
arrays released after their last use), so the result is bit-for-bit the one of
:meth:`Expression.evaluate`. The graph helpers the other export targets share (:func:`reachable_nodes`,
:func:`constant_values`, :func:`build_graph`) live in :mod:`casadi_sngp.sngp.expression`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from casadi_sngp.sngp.expression import Evaluator, as_expression

__all__ = ["to_numpy"]


def to_numpy(model) -> Callable[[np.ndarray], np.ndarray]:
    """A vectorised NumPy function of ``model``: ``f(X)`` of shape (n,) for ``X`` of shape (n, n_vars).

    Vectorised over rows (no per-row Python); agrees bit-for-bit with ``expr.evaluate(X)``.

    Parameters
    ----------
    model : Expression, SNGPRegressor or Proxy
        An :class:`~casadi_sngp.sngp.Expression`, a fitted :class:`~casadi_sngp.sngp.SNGPRegressor` (its
        ``expression_``) or a :class:`~casadi_sngp.proxy.Proxy` (its ``expression``).

    Returns
    -------
    callable
        ``f(X) -> numpy.ndarray``.
    """
    expression = as_expression(model)
    evaluator = Evaluator(expression)

    def fn(X) -> np.ndarray:
        return evaluator(X)

    root = evaluator.folded.get(expression.root)
    fn.__doc__ = (
        f"constant expression = {root!r}" if root is not None
        else f"vectorised NumPy evaluation of an SNGP expression over {expression.variables}"
    )
    return fn
