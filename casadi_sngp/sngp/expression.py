"""A frozen expression graph: what the SNGP engine hands to the export targets.

Nodes are topologically ordered (every operand index is lower than its user) and the root is the last
node. Shared sub-expressions stay shared (it is a DAG, exactly as in the SNGP population).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .primitives import HEAD_LIMIT, PRIMITIVES, get_primitive

__all__ = ["ExprNode", "Expression", "check_variable_names"]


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

    def with_affine_inputs(self, offset, scale) -> "Expression":
        """The same function of inputs x where this expression read z = (x − offset) · scale.

        Each variable node becomes ``mul(sub(var, offset), scale)``; evaluated with the same IEEE
        operations as ``(X - offset) * scale`` in NumPy, so the result is bit-for-bit the original on z.
        """
        offset = np.broadcast_to(np.asarray(offset, dtype=float), (len(self.variables),))
        scale = np.broadcast_to(np.asarray(scale, dtype=float), (len(self.variables),))
        nodes: list[ExprNode] = []
        where: list[int] = []
        for node in self.nodes:
            if node.op == "var":
                j = node.var
                nodes.append(node)
                nodes.append(ExprNode("const", value=float(offset[j])))
                nodes.append(ExprNode("sub", (len(nodes) - 2, len(nodes) - 1)))
                nodes.append(ExprNode("const", value=float(scale[j])))
                nodes.append(ExprNode("mul", (len(nodes) - 2, len(nodes) - 1)))
            else:
                nodes.append(ExprNode(node.op, tuple(where[a] for a in node.args), node.value, node.var, node.head))
            where.append(len(nodes) - 1)
        # the root must stay last: it is, since it was the last node processed
        return Expression(tuple(nodes), self.variables)

