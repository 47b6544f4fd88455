"""Plants, the bottom layer: CasADi ODEs with their discrete transition, boundary rules, reward and
action set. ``Plant.step`` / ``Plant.step_all`` give f(x, u) for rows or for every state under every
candidate action, ``Plant.reward`` / ``Plant.reward_all`` the reward alike. Imports no other layer."""

from .._checks import did_you_mean
from .magman import MagmanParams, magman
from .pendulum import PendulumParams, pendulum
from .plant import BOUNDARY_RULES, Plant, make_plant, rk4_transition

__all__ = [
    "Plant",
    "make_plant",
    "rk4_transition",
    "BOUNDARY_RULES",
    "pendulum",
    "PendulumParams",
    "magman",
    "MagmanParams",
    "get_plant",
    "PLANTS",
]

PLANTS = {"pendulum": pendulum, "magman": magman}


def get_plant(name: str, **overrides) -> Plant:
    """A benchmark plant by name ("pendulum" or "magman")."""
    if name not in PLANTS:
        raise ValueError(f"unknown benchmark {name!r}{did_you_mean(name, PLANTS)}")
    return PLANTS[name](**overrides)
