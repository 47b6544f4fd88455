"""Plants, the bottom layer: CasADi ODEs with their discrete transition, boundary rules, reward and
action set. ``Plant.step`` / ``Plant.step_all`` give f(x, u) for rows or for every state under every
candidate action, ``Plant.reward`` / ``Plant.reward_all`` the reward alike; each plant's
:class:`CompiledFunctions` (``plant.compiled``) holds the evaluators, and
:data:`casadi_sngp.plants.compiled.JIT` (a :class:`JitSettings`) says when they are compiled C. Imports no
other layer."""

from .._checks import did_you_mean
from .compiled import CompiledFunctions, JitSettings
from .gym_pendulum import GymPendulumParams, gym_pendulum
from .magman import MagmanParams, magman
from .pendulum import PendulumParams, pendulum
from .plant import BOUNDARY_RULES, Plant, make_plant, rk4_transition

__all__ = [
    "Plant",
    "make_plant",
    "rk4_transition",
    "BOUNDARY_RULES",
    "CompiledFunctions",
    "JitSettings",
    "pendulum",
    "PendulumParams",
    "magman",
    "MagmanParams",
    "gym_pendulum",
    "GymPendulumParams",
    "get_plant",
    "PLANTS",
]

#: the built-in plants by name; "gym-pendulum" is Gymnasium's Pendulum-v1, an external benchmark, not one of the paper's
PLANTS = {"pendulum": pendulum, "magman": magman, "gym-pendulum": gym_pendulum}


def get_plant(name: str, **overrides) -> Plant:
    """A built-in plant by name.

    Parameters
    ----------
    name : str
        A key of :data:`PLANTS`: "pendulum", "magman" or "gym-pendulum".
    **overrides
        Fields of the plant's parameter class (e.g. ``max_current=0.5`` for "magman").

    Returns
    -------
    Plant
    """
    if name not in PLANTS:
        raise ValueError(f"unknown benchmark {name!r}{did_you_mean(name, PLANTS)}")
    return PLANTS[name](**overrides)
