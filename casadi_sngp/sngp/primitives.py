"""The primitive functions of SNGP: one table, read by the engine and by every export target.

Each primitive has a NumPy implementation (the engine's reference semantics). Export targets
(``casadi_sngp.export.*``) hold their own tables keyed by the same names; nothing branches on names.

Protection: the head holds constant-valued expressions and uses the *protected* operators
``div``, ``exp``, ``ln``; every head result is also clamped to ``[-HEAD_LIMIT, HEAD_LIMIT]`` so a
constant is always finite. The tail uses only operators that are finite for every finite input; ``sqrt``
is made total as ``sqrt(|x|)`` (the same definition is used in the head and in every export).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .._checks import did_you_mean

__all__ = [
    "Primitive",
    "PRIMITIVES",
    "HEAD_FUNCTIONS",
    "TAIL_FUNCTIONS",
    "HEAD_LIMIT",
    "DIV_EPS",
    "LN_EPS",
    "EXP_MAX",
    "get_primitive",
]

#: |b| below this makes protected division return 1.
DIV_EPS = 1e-10
#: |x| below this makes protected ln return 0.
LN_EPS = 1e-10
#: protected exp evaluates exp(min(x, EXP_MAX)).
EXP_MAX = 20.0
#: every head (constant) value is clamped to [-HEAD_LIMIT, HEAD_LIMIT].
HEAD_LIMIT = 1e6


def _pdiv(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(b) > DIV_EPS, a / np.where(np.abs(b) > DIV_EPS, b, 1.0), 1.0)


def _pexp(a):
    return np.exp(np.minimum(a, EXP_MAX))


def _pln(a):
    absa = np.abs(a)
    return np.where(absa > LN_EPS, np.log(np.where(absa > LN_EPS, absa, 1.0)), 0.0)


@dataclass(frozen=True)
class Primitive:
    """A function of the SNGP function sets, with its NumPy reference semantics.

    Attributes
    ----------
    name : str
        The name the configuration, the expressions and every export table use.
    arity : int
        Number of operands, 1 or 2.
    numpy : callable
        The NumPy implementation (elementwise on arrays).
    protected : bool
        True for the protected operators (``div``, ``exp``, ``ln``), by default in the head only.
    """

    name: str
    arity: int
    numpy: Callable[..., np.ndarray]
    #: True when the operator is one of the protected versions (allowed in the head only by default)
    protected: bool = False


#: every primitive by name
PRIMITIVES: dict[str, Primitive] = {
    p.name: p
    for p in (
        Primitive("add", 2, np.add),
        Primitive("sub", 2, np.subtract),
        Primitive("mul", 2, np.multiply),
        Primitive("div", 2, _pdiv, protected=True),
        Primitive("square", 1, np.square),
        Primitive("cube", 1, lambda a: a * a * a),
        Primitive("sqrt", 1, lambda a: np.sqrt(np.abs(a))),
        Primitive("exp", 1, _pexp, protected=True),
        Primitive("sin", 1, np.sin),
        Primitive("ln", 1, _pln, protected=True),
    )
}

#: The paper's F_e (head: constant-valued expressions).
HEAD_FUNCTIONS: tuple[str, ...] = ("add", "sub", "mul", "div", "square", "cube", "sqrt", "exp", "sin", "ln")
#: The paper's F_s (tail: no protected functions).
TAIL_FUNCTIONS: tuple[str, ...] = ("add", "sub", "mul", "square", "cube", "sqrt", "sin")


def get_primitive(name: str) -> Primitive:
    """The primitive called ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`PRIMITIVES`.

    Returns
    -------
    Primitive

    Raises
    ------
    ValueError
        With a "did you mean" hint, for an unknown name.
    """
    try:
        return PRIMITIVES[name]
    except KeyError:
        raise ValueError(f"unknown function {name!r}{did_you_mean(name, PRIMITIVES)}") from None
