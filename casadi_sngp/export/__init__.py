"""Export targets for SNGP expressions: SymPy, CasADi (SX/MX), LaTeX, C, NumPy and JSON.

Each export function takes an :class:`~casadi_sngp.sngp.Expression`, a fitted
:class:`~casadi_sngp.sngp.SNGPRegressor` (its ``expression_``) or a :class:`~casadi_sngp.proxy.Proxy` (its
``expression``). Each symbolic target module holds one table from op name to its builder (``SYMPY_OPS``,
``CASADI_OPS``, ``C_OPS``); all follow the reference semantics of :mod:`casadi_sngp.sngp.primitives`, and
:func:`to_numpy` wraps the engine's own NumPy evaluator (:class:`casadi_sngp.sngp.expression.Evaluator`).
"""

from __future__ import annotations

from .c import to_c
from .casadi import casadi_expression, to_casadi
from .json import from_json, load_json, save_json, to_json
from .latex import to_latex
from .numpy import to_numpy
from .sympy import to_sympy

__all__ = [
    "to_sympy",
    "to_casadi",
    "casadi_expression",
    "to_latex",
    "to_c",
    "to_numpy",
    "to_json",
    "from_json",
    "save_json",
    "load_json",
]
