"""The evaluation kernels of the SNGP population, one pair per primitive.

Head kernels work on Python floats (head values, and tail nodes over constants only, are scalars); tail
kernels write one row of the population's output matrix in place. Both reproduce the NumPy reference
semantics of :data:`~casadi_sngp.sngp.primitives.PRIMITIVES` bit for bit (IEEE +, -, *, sqrt are exact in
Python; sin/exp/log go through the same NumPy routines), which the engine's from-scratch tests check
against :meth:`~casadi_sngp.sngp.Expression.evaluate`. A primitive without a hand-written kernel falls
back to its NumPy function.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .primitives import DIV_EPS, EXP_MAX, LN_EPS, PRIMITIVES

__all__ = ["head_kernel", "tail_kernel"]


def _head_div(a, b):
    return a / b if abs(b) > DIV_EPS else 1.0


def _head_ln(a, b):
    return float(np.log(abs(a))) if abs(a) > LN_EPS else 0.0


_HEAD_KERNELS: dict[str, Callable[[float, float], float]] = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": _head_div,
    "square": lambda a, b: a * a,
    "cube": lambda a, b: a * a * a,
    "sqrt": lambda a, b: math.sqrt(abs(a)),
    "exp": lambda a, b: float(np.exp(min(a, EXP_MAX))),
    "sin": lambda a, b: float(np.sin(a)),
    "ln": _head_ln,
}


def _tail_cube(o, a, b):
    np.multiply(a, a, out=o)
    np.multiply(o, a, out=o)


def _tail_sqrt(o, a, b):
    np.abs(a, out=o)
    np.sqrt(o, out=o)


_TAIL_KERNELS: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray], object]] = {
    "add": lambda o, a, b: np.add(a, b, out=o),
    "sub": lambda o, a, b: np.subtract(a, b, out=o),
    "mul": lambda o, a, b: np.multiply(a, b, out=o),
    "square": lambda o, a, b: np.square(a, out=o),
    "cube": _tail_cube,
    "sqrt": _tail_sqrt,
    "sin": lambda o, a, b: np.sin(a, out=o),
}


def head_kernel(name: str) -> Callable[[float, float], float]:
    """The scalar kernel ``f(a, b)`` of function ``name`` (unary kernels ignore ``b``)."""
    if name in _HEAD_KERNELS:
        return _HEAD_KERNELS[name]
    prim = PRIMITIVES[name]
    if prim.arity == 1:
        return lambda a, b: float(prim.numpy(np.float64(a)))
    return lambda a, b: float(prim.numpy(np.float64(a), np.float64(b)))


def tail_kernel(name: str) -> Callable[[np.ndarray, np.ndarray, np.ndarray], object]:
    """The row kernel ``f(out, a, b)`` of function ``name``, writing into ``out`` (unary ones ignore ``b``)."""
    if name in _TAIL_KERNELS:
        return _TAIL_KERNELS[name]
    prim = PRIMITIVES[name]
    if prim.arity == 1:

        def kernel(o, a, b):
            o[...] = prim.numpy(a)

    else:

        def kernel(o, a, b):
            o[...] = prim.numpy(a, b)

    return kernel
