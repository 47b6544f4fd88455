"""LaTeX export of an SNGP :class:`Expression`, fitted regressor or proxy (via :func:`to_sympy` and ``sympy.latex``).

The displayed numbers are *rounded* to ``precision`` significant digits for readability (every
``sympy.Float`` of the expression, including the thresholds inside protected operators); the LaTeX string
is therefore a display format, not an exact one. Use :func:`casadi_sngp.export.to_json`,
:func:`to_c` or :func:`to_sympy` for exact values.

Names: every variable name must match :data:`casadi_sngp._names.NAME_PATTERN` (letters, digits,
underscores) and not be reserved, else ``ValueError``, so no name reaches the LaTeX source raw: SymPy
prints such a name as letters and digits, Greek-letter and accent macros (``alpha`` → ``\\alpha``,
``xdot`` → ``\\dot{x}``) and sub-/superscripts only — never ``\\input``, ``\\write18`` or a stray brace.

Depth: built and printed on a thread with room for the expression's depth, up to
:data:`casadi_sngp.export.sympy.MAX_EXPORT_DEPTH` operations (deeper: a one-line ``ValueError``).

Printing is a tree walk: a heavily shared DAG (a sub-expression used many times, nested) prints with
every use expanded, so the string (and the time to build it) can grow exponentially with the nesting.
"""

from __future__ import annotations

import sympy

from casadi_sngp._checks import check_positive_int
from casadi_sngp._names import check_names
from casadi_sngp.sngp.expression import as_expression

from .sympy import _build, _check_depth, _run_deep, sympy_symbols

__all__ = ["to_latex"]


def to_latex(model, *, fold_constants: bool = True, precision: int = 4) -> str:
    """LaTeX source of ``model`` with constants rounded to ``precision`` significant digits.

    Parameters
    ----------
    model : Expression, SNGPRegressor or Proxy
        An :class:`~casadi_sngp.sngp.Expression`, a fitted :class:`~casadi_sngp.sngp.SNGPRegressor` (its
        ``expression_``) or a :class:`~casadi_sngp.proxy.Proxy` (its ``expression``).
    fold_constants : bool
        Print constant sub-expressions as their values.
    precision : int
        Significant digits of the printed constants.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        For a bad name or precision, or one line for a graph deeper than
        :data:`~casadi_sngp.export.sympy.MAX_EXPORT_DEPTH` (nothing is built then).
    """
    check_positive_int(precision, "precision")
    expr = as_expression(model)
    check_names(expr.variables, "variables")
    symbols = sympy_symbols(expr)
    depth = _check_depth(expr, fold_constants)

    def latex() -> str:
        e = _build(expr, symbols, fold_constants, False)
        rounded = e.xreplace({f: sympy.Float(f, precision) for f in e.atoms(sympy.Float)})
        return sympy.latex(rounded)

    # building, rounding and printing all recurse once per level: all on the deep-export thread
    return _run_deep(latex, depth)
