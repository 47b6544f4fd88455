"""Gymnasium environments around our plants (optional: ``pip install 'casadi-sngp[gym]'``).

Importing this package registers ``casadi_sngp/Pendulum-v0`` and ``casadi_sngp/Magman-v0``
(``gymnasium.make(id, **plant_overrides)``); :class:`PlantEnv` wraps any :class:`~casadi_sngp.plants.Plant`.
Observation = the state (a Box over the domain), action = a Box over the action bounds, one step =
``plant.step`` and ``plant.reward``, truncation at the plant's evaluation horizon, reset uniform over the
domain from the seeded ``np_random`` (or ``options={"state": x0}``). ``import casadi_sngp`` never imports
gymnasium; only this package does.
"""

try:
    import gymnasium  # noqa: F401  (the optional dependency: fail here with the extra to install)
except ImportError as exc:
    raise ImportError(
        "casadi_sngp.envs needs gymnasium, an optional dependency: pip install 'casadi-sngp[gym]' "
        "(or pip install gymnasium)"
    ) from exc

from .plant_env import ENV_IDS, PlantEnv, magman_env, pendulum_env, register_envs

__all__ = ["PlantEnv", "pendulum_env", "magman_env", "register_envs", "ENV_IDS"]

register_envs()
