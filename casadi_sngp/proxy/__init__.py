"""The symbolic proxy P of SPEC §4: its training set, the order-class fitness and the evolved proxy."""

from .fitness import OrderClassFitness, coverage, fitted_flags, proxy_best, sample_penalties
from .training import ProxyTrainingSet, goal_weights, make_training_set, order_classes

__all__ = [
    "ProxyTrainingSet",
    "make_training_set",
    "order_classes",
    "goal_weights",
    "OrderClassFitness",
    "sample_penalties",
    "fitted_flags",
    "coverage",
    "proxy_best",
]
