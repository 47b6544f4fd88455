"""Linear scaling (Keijzer) of an evolved shape P into the model ``a + b·P``, as an Expression.

Re-exported by :mod:`casadi_sngp.sngp.regressor`, where :func:`linearly_scaled` is documented.
"""

from __future__ import annotations

import numpy as np

from .expression import Expression, ExprNode
from .fitness import MSEFitness

__all__ = ["linearly_scaled", "scaled"]


def linearly_scaled(shape: Expression, outputs: np.ndarray, fitness: MSEFitness) -> tuple[Expression, float, float]:
    """The linearly scaled model ``a + b·shape``.

    Parameters
    ----------
    shape : Expression
        The evolved shape P.
    outputs : numpy.ndarray of shape (n_samples,)
        P's values on the training inputs.
    fitness : MSEFitness
        The fitness whose closed-form least-squares ``a, b`` are used.

    Returns
    -------
    tuple of (Expression, float, float)
        ``a + b·shape`` (no extra nodes for ``a = 0, b = 1``), ``a`` and ``b``.
    """
    a, b = fitness.scaling(np.asarray(outputs)[None, :])
    a, b = float(a[0]), float(b[0])
    return scaled(shape, a, b), a, b


def scaled(expr: Expression, a: float, b: float) -> Expression:
    """``a + b·expr`` as an Expression (no extra nodes when a = 0 and b = 1)."""
    if a == 0.0 and b == 1.0:
        return expr
    nodes = list(expr.nodes)
    root = len(nodes) - 1
    if b == 0.0:
        return Expression((ExprNode("const", value=a),), expr.variables)
    if b != 1.0:
        nodes.append(ExprNode("const", value=b))
        nodes.append(ExprNode("mul", (len(nodes) - 1, root)))
        root = len(nodes) - 1
    if a != 0.0:
        nodes.append(ExprNode("const", value=a))
        nodes.append(ExprNode("add", (root, len(nodes) - 1)))
    return Expression(tuple(nodes), expr.variables)
