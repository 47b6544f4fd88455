"""The CasADi builders of the SNGP primitives: one table, shared by the CasADi export
(:mod:`casadi_sngp.export.casadi`) and the constant optimisation (:mod:`.constants`), with the reference
semantics of :mod:`.primitives` built from differentiable CasADi primitives only (see the export's
docstring for the protected forms and their derivatives). Imports CasADi: import this module lazily.
"""

from __future__ import annotations

from typing import Callable

import casadi

from .primitives import DIV_EPS, EXP_MAX, HEAD_LIMIT, LN_EPS

__all__ = ["CASADI_OPS", "clamp"]


def _div(a, b):
    if isinstance(b, float):  # folded constant divisor: decide the branch now (same test as NumPy)
        return a / b if abs(b) > DIV_EPS else 1.0
    ok = casadi.fabs(b) > DIV_EPS
    return casadi.if_else(ok, a / casadi.if_else(ok, b, 1.0), 1.0)


def _ln(a):
    absa = casadi.fabs(a)
    ok = absa > LN_EPS
    return casadi.if_else(ok, casadi.log(casadi.if_else(ok, absa, 1.0)), 0.0)


#: op name -> CasADi builder (works on SX, MX, DM and, for binary ops, a float operand)
CASADI_OPS: dict[str, Callable] = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": _div,
    "square": lambda a: a * a,
    "cube": lambda a: a * a * a,
    "sqrt": lambda a: casadi.sqrt(casadi.fabs(a)),
    "exp": lambda a: casadi.exp(casadi.fmin(a, EXP_MAX)),
    "sin": casadi.sin,
    "ln": _ln,
}


def clamp(v):
    """The head clamp to ±HEAD_LIMIT."""
    return casadi.fmin(casadi.fmax(v, -HEAD_LIMIT), HEAD_LIMIT)
