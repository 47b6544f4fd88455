"""Single Node Genetic Programming: engine, fitness plug-ins, regressor, expression graphs."""

from __future__ import annotations

from .constants import ConstantTuning, tune_constants
from .engine import DEFAULT_CONSTANTS, SNGP, Population, SNGPResult
from .expression import Expression, ExprNode
from .fitness import Fitness, MSEFitness
from .primitives import HEAD_FUNCTIONS, HEAD_LIMIT, PRIMITIVES, TAIL_FUNCTIONS, get_primitive
from .regressor import SNGPRegressor

__all__ = [
    "Expression",
    "ExprNode",
    "SNGP",
    "SNGPResult",
    "Population",
    "Fitness",
    "MSEFitness",
    "SNGPRegressor",
    "DEFAULT_CONSTANTS",
    "PRIMITIVES",
    "HEAD_FUNCTIONS",
    "TAIL_FUNCTIONS",
    "HEAD_LIMIT",
    "get_primitive",
    "tune_constants",
    "ConstantTuning",
]
