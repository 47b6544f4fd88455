"""The symbolic proxy P of the paper, the layer above value functions: its training set (next states
from ``Plant.step_all``, RHS from ``ValueFunction.rhs``), the order-class fitness and the evolved proxy.
Imports plants, value functions, SNGP and export; never policy or experiment code."""

from .calibration import proxy_scale
from .fitness import OrderClassFitness, coverage, fitted_flags, proxy_best, sample_penalties
from .proxy import PROXY_INPUTS, Proxy
from .training import ProxyTrainingSet, action_penalty, goal_weights, make_training_set, order_classes, sample_actions

__all__ = [
    "Proxy",
    "PROXY_INPUTS",
    "ProxyTrainingSet",
    "make_training_set",
    "sample_actions",
    "order_classes",
    "goal_weights",
    "action_penalty",
    "OrderClassFitness",
    "sample_penalties",
    "fitted_flags",
    "coverage",
    "proxy_best",
    "proxy_scale",
]
