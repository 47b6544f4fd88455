"""A frozen expression graph: what the SNGP engine hands to the export targets.

Nodes are topologically ordered (every operand index is lower than its user) and the root is the last
node. Shared sub-expressions stay shared (it is a DAG, exactly as in the SNGP population).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .primitives import HEAD_LIMIT, PRIMITIVES, get_primitive

__all__ = ["ExprNode", "Expression", "check_variable_names", "affine_feature", "periodic_features"]


def check_variable_names(names) -> None:
    """Variable names must be unique non-empty strings (they become SymPy symbols, JSON fields ...)."""
    names = list(names)
    for k, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ValueError(f"variables[{k}] must be a non-empty string; got {name!r}")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"variable names must be unique; duplicated: {dup}")


@dataclass(frozen=True)
class ExprNode:
    #: 'const', 'var', or a primitive name from ``PRIMITIVES``
    op: str
    #: operand indices into ``Expression.nodes`` (all lower than this node's own index)
    args: tuple[int, ...] = ()
    #: the value of a 'const' node
    value: float | None = None
    #: the variable index of a 'var' node
    var: int | None = None
    #: True for a head (constant-valued) function node: its result is clamped to ±HEAD_LIMIT
    head: bool = False


@dataclass(frozen=True)
class Expression:
    nodes: tuple[ExprNode, ...]
    variables: tuple[str, ...]

    def __post_init__(self):
        if not self.nodes:
            raise ValueError("an Expression needs at least one node")
        for i, node in enumerate(self.nodes):
            if node.op == "const":
                if node.value is None or not np.isfinite(node.value) or node.args:
                    raise ValueError(f"node {i}: a const needs a finite value and no operands")
            elif node.op == "var":
                if node.var is None or not 0 <= node.var < len(self.variables) or node.args:
                    raise ValueError(f"node {i}: var index {node.var} out of range for {len(self.variables)} variables")
            else:
                prim = get_primitive(node.op)
                if len(node.args) != prim.arity:
                    raise ValueError(f"node {i}: {node.op} takes {prim.arity} operands, got {len(node.args)}")
                if any(not 0 <= a < i for a in node.args):
                    raise ValueError(f"node {i}: operands must reference lower nodes, got {node.args}")

    @property
    def root(self) -> int:
        return len(self.nodes) - 1

    def evaluate(self, X) -> np.ndarray:
        """Reference NumPy evaluation on X of shape (n, n_variables); returns shape (n,)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != len(self.variables):
            raise ValueError(f"X must have shape (n, {len(self.variables)}); got {X.shape}")
        n = X.shape[0]
        vals: list[np.ndarray] = []
        with np.errstate(all="ignore"):
            for node in self.nodes:
                if node.op == "const":
                    v = np.full(n, node.value)
                elif node.op == "var":
                    v = X[:, node.var].copy()
                else:
                    v = PRIMITIVES[node.op].numpy(*(vals[a] for a in node.args))
                    if node.head:
                        v = np.clip(v, -HEAD_LIMIT, HEAD_LIMIT)
                vals.append(np.broadcast_to(v, (n,)).astype(float))
        return vals[-1]

    def is_constant(self, index: int | None = None) -> bool:
        """True if the sub-expression rooted at ``index`` (default: root) uses no variable."""
        index = self.root if index is None else index
        const = []
        for node in self.nodes[: index + 1]:
            if node.op == "var":
                const.append(False)
            elif node.op == "const":
                const.append(True)
            else:
                const.append(all(const[a] for a in node.args))
        return const[index]

    def compose(self, features: "Sequence[Expression]") -> "Expression":
        """This expression with variable ``j`` replaced by ``features[j]`` (all over the same variables).

        The feature graphs are placed first (each once, shared by every use of its variable), so the
        result evaluates exactly the operations of ``self.evaluate(column_stack([f.evaluate(X) ...]))``.
        """
        features = list(features)
        if len(features) != len(self.variables):
            raise ValueError(f"compose needs {len(self.variables)} features (one per variable); got {len(features)}")
        if not features:
            return self
        variables = features[0].variables
        if any(f.variables != variables for f in features):
            raise ValueError("all features must be expressions over the same variables")
        nodes: list[ExprNode] = []
        feature_root = [_append_shifted(nodes, f) for f in features]
        where: list[int] = []
        for node in self.nodes:
            if node.op == "var":
                where.append(feature_root[node.var])
                continue
            nodes.append(ExprNode(node.op, tuple(where[a] for a in node.args), node.value, node.var, node.head))
            where.append(len(nodes) - 1)
        if where[-1] != len(nodes) - 1:
            # the root is a bare variable: its feature's graph sits earlier, but the root must be last
            _append_shifted(nodes, features[self.nodes[-1].var])
        return Expression(tuple(nodes), variables)

    def with_affine_inputs(self, offset, scale) -> "Expression":
        """The same function of inputs x where this expression read z = (x − offset) · scale.

        Each variable becomes ``mul(sub(var, offset), scale)``; evaluated with the same IEEE operations
        as ``(X - offset) * scale`` in NumPy, so the result is bit-for-bit the original on z.
        """
        offset = np.broadcast_to(np.asarray(offset, dtype=float), (len(self.variables),))
        scale = np.broadcast_to(np.asarray(scale, dtype=float), (len(self.variables),))
        return self.compose([affine_feature(self.variables, j, offset[j], scale[j]) for j in range(len(self.variables))])


def _append_shifted(nodes: list[ExprNode], expr: Expression) -> int:
    """Append ``expr``'s nodes to ``nodes`` (operand indices shifted); returns the index of its root."""
    base = len(nodes)
    nodes.extend(ExprNode(n.op, tuple(a + base for a in n.args), n.value, n.var, n.head) for n in expr.nodes)
    return len(nodes) - 1


def affine_feature(variables, j: int, offset: float, scale: float) -> Expression:
    """(x_j − offset) · scale as an Expression over ``variables``."""
    return Expression(
        (
            ExprNode("var", var=j),
            ExprNode("const", value=float(offset)),
            ExprNode("sub", (0, 1)),
            ExprNode("const", value=float(scale)),
            ExprNode("mul", (2, 3)),
        ),
        tuple(variables),
    )


def periodic_features(variables, j: int, offset: float, period: float) -> tuple[Expression, Expression]:
    """sin(φ) and cos(φ) = sin(φ + π/2) of the phase φ = (x_j − offset) · 2π / period, as Expressions.

    A function of these two is continuous (and periodic) across the wrap of a wrapped state variable.
    """
    phase = affine_feature(variables, j, offset, 2.0 * np.pi / float(period)).nodes
    sin_nodes = phase + (ExprNode("sin", (4,)),)
    cos_nodes = phase + (ExprNode("const", value=float(np.pi / 2)), ExprNode("add", (4, 5)), ExprNode("sin", (6,)))
    return Expression(sin_nodes, tuple(variables)), Expression(cos_nodes, tuple(variables))
