"""Gymnasium's ``Pendulum-v1`` as a plant: the external benchmark with published deep-RL returns.

State (θ, θ̇), θ = 0 upright, wrapped to [-π, π); one period is Gymnasium's update rule, not an ODE:
semi-implicit Euler with the torque clipped to ±max_torque and the new velocity to ±max_speed,

    θ̇' = clip(θ̇ + (3g/(2l) sin θ + 3/(m l²) u) dt, -max_speed, max_speed),    θ' = θ + θ̇' dt,

written with the same operations in the same order as ``gymnasium/envs/classic_control/pendulum.py``
so that ``step`` matches ``env.step`` state for state (``tests/test_gym.py``). The reward is Gymnasium's
on the *current* state and action: -(norm(θ)² + 0.1 θ̇² + 0.001 u²). Gymnasium keeps θ unwrapped
internally; only sin θ and norm(θ) enter, so wrapping it here changes nothing but rounding.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import casadi as ca
import numpy as np

from .._checks import check_kwargs
from .plant import Plant, make_plant

__all__ = ["GymPendulumParams", "gym_pendulum"]


@dataclass(frozen=True)
class GymPendulumParams:
    """The physical parameters and bounds of Gymnasium's ``Pendulum-v1`` (its defaults)."""

    g: float = 10.0  # gravity [m/s²] (Pendulum-v1's default ``g``)
    m: float = 1.0  # mass [kg]
    l: float = 1.0  # length [m]  # noqa: E741
    dt: float = 0.05  # sampling period [s]
    max_speed: float = 8.0  # |θ̇| bound [rad/s]
    max_torque: float = 2.0  # |u| bound [N m]


#: 11 equidistant torques, step 0.4 N m: ±2 for the swing-up (at the bottom gravity gives 15 sin θ
#: against 3u = 6 rad/s², so only full torque pumps energy fast) and 0, ±0.4 for holding the top, where
#: a coarser set would chatter; each extra action costs V-iteration and every policy one transition.
GYM_PENDULUM_ACTIONS = tuple(np.round(np.linspace(-2.0, 2.0, 11), 12).tolist())


def _wrap(theta):
    # Gymnasium's angle_normalize, ((θ + π) mod 2π) - π, with floor so negative angles wrap alike
    return theta - 2 * np.pi * ca.floor((theta + np.pi) / (2 * np.pi))


def gym_pendulum(*, actions=None, **overrides) -> Plant:
    """Gymnasium's ``Pendulum-v1``; any field of :class:`GymPendulumParams` can be overridden (``g`` is
    also an argument of ``gymnasium.make("Pendulum-v1", g=...)``).

    Parameters
    ----------
    actions : array_like, optional
        The discrete action set U (torques), default :data:`GYM_PENDULUM_ACTIONS`.
    **overrides
        Fields of :class:`GymPendulumParams`.

    Returns
    -------
    Plant
        The plant "gym-pendulum".

    Examples
    --------
    >>> gym_pendulum()  # doctest: +ELLIPSIS
    Plant('gym-pendulum', ...)
    """
    check_kwargs(overrides, [f.name for f in fields(GymPendulumParams)], "gym_pendulum()")
    p = replace(GymPendulumParams(), **overrides)
    acts = np.asarray(GYM_PENDULUM_ACTIONS if actions is None else actions, dtype=float).reshape(-1, 1)

    def torque(u):
        return ca.fmin(ca.fmax(u[0], -p.max_torque), p.max_torque)

    def transition(x, u):
        th, thdot = x[0], x[1]
        # the constants are folded in Python floats first, exactly as Gymnasium's expression does
        newthdot = thdot + (3 * p.g / (2 * p.l) * ca.sin(th) + 3.0 / (p.m * p.l**2) * torque(u)) * p.dt
        newthdot = ca.fmin(ca.fmax(newthdot, -p.max_speed), p.max_speed)
        return ca.vertcat(th + newthdot * p.dt, newthdot)

    def reward(x, u, xn):
        return -(_wrap(x[0]) ** 2 + 0.1 * x[1] ** 2 + 0.001 * torque(u) ** 2)

    return make_plant(
        name="gym-pendulum",
        transition=transition,
        state_names=("theta", "theta_dot"),
        action_names=("u",),
        state_bounds=[(-np.pi, np.pi), (-p.max_speed, p.max_speed)],
        action_bounds=[(-p.max_torque, p.max_torque)],
        actions=acts,
        goal=(0.0, 0.0),
        ts=p.dt,
        reward=reward,
        boundary=("wrap", "clip"),
        params=asdict(p),
        # gamma 0.98: a discount horizon 1/(1 - γ) of 50 steps = 2.5 s, about one swing-up, and a fast
        # contraction; 41 x 41 cells of 0.157 rad x 0.4 rad/s, finer than one period's move at speed;
        # horizon 10 s = Gymnasium's 200-step TimeLimit
        defaults={"gamma": 0.98, "grid": (41, 41), "epsilon": 1e-6, "horizon": 10.0},
    )
