"""Value functions: fuzzy V-iteration on an equidistant grid with a triangular basis."""

from .basis import Grid, make_grid
from .fuzzy_v_iteration import METHODS, ConvergenceWarning, GridTransitions, fuzzy_v_iteration, grid_transitions
from .value_function import ValueFunction

__all__ = [
    "Grid",
    "make_grid",
    "ValueFunction",
    "fuzzy_v_iteration",
    "grid_transitions",
    "GridTransitions",
    "ConvergenceWarning",
    "METHODS",
]
