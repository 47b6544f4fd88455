"""Plants: CasADi ODEs with their discrete transition, boundary rules, reward and action set."""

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
    import difflib

    if name not in PLANTS:
        close = difflib.get_close_matches(name, list(PLANTS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown benchmark {name!r}{hint} (available: {', '.join(PLANTS)})")
    return PLANTS[name](**overrides)
