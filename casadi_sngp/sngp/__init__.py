"""Single Node Genetic Programming: engine, population, variation, fitness plug-ins, regressor, expressions.

Modules: :mod:`.config` (``SNGPConfig``, the search settings), :mod:`.engine` (``SNGP`` and its run loop),
:mod:`.population` (the population and its incremental evaluation; kernels in :mod:`.kernels`),
:mod:`.variation` (selection, smut, move of the best), :mod:`.multigene` (the multi-gene model: a
least-squares combination of nodes), :mod:`.expression` (expression graphs and their NumPy evaluator),
:mod:`.constants` (constant tuning: hill climbing, and Levenberg–Marquardt through CasADi derivatives),
:mod:`.casadi_ops` (the CasADi builders of the primitives, imported lazily), :mod:`.fitness`, :mod:`.primitives`,
:mod:`.regressor` (``SNGPRegressor``). Nothing here imports :mod:`casadi_sngp.export` when it loads (the
fitted regressor's ``sympy()``, ``latex()``, ``casadi()`` and ``c()`` import it on the call); the exports
take an Expression, a fitted regressor or a proxy.
"""

from __future__ import annotations

from .config import DEFAULT_CONSTANTS, SNGPConfig
from .constants import ConstantTuning, optimize_constants, tune_constants
from .engine import SNGP, SNGPResult
from .expression import Evaluator, Expression, ExprNode
from .fitness import Fitness, MSEFitness
from .population import Population
from .primitives import HEAD_FUNCTIONS, HEAD_LIMIT, PRIMITIVES, TAIL_FUNCTIONS, get_primitive
from .regressor import NotFittedError, SNGPRegressor

__all__ = [
    "Expression",
    "ExprNode",
    "Evaluator",
    "SNGP",
    "SNGPConfig",
    "SNGPResult",
    "Population",
    "Fitness",
    "MSEFitness",
    "SNGPRegressor",
    "NotFittedError",
    "DEFAULT_CONSTANTS",
    "PRIMITIVES",
    "HEAD_FUNCTIONS",
    "TAIL_FUNCTIONS",
    "HEAD_LIMIT",
    "get_primitive",
    "tune_constants",
    "optimize_constants",
    "ConstantTuning",
]
