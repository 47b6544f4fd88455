"""Pendulum swing-up driven by a DC motor, the paper's first benchmark: α = 0 upright, angle wrapped to [-π, π)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import casadi as ca
import numpy as np

from .._checks import check_kwargs
from .plant import Plant, make_plant

__all__ = ["PendulumParams", "pendulum"]


@dataclass(frozen=True)
class PendulumParams:
    """The pendulum's physical parameters, bounds and reward weights."""

    J: float = 1.91e-4  # inertia [kg m²]
    m: float = 0.055  # mass [kg]
    g: float = 9.81  # gravity [m/s²]
    l: float = 0.042  # centre of mass distance [m]  # noqa: E741
    b: float = 3e-6  # viscous friction [N m s/rad]
    K: float = 0.0536  # motor constant [N m/A]
    R: float = 9.5  # rotor resistance [Ω]
    ts: float = 0.01  # sampling period [s]
    max_voltage: float = 2.0  # |u| bound [V]
    max_velocity: float = 30.0  # |α̇| bound [rad/s] (our default; the paper is silent)
    q_angle: float = 5.0  # reward weight on α'² (Q = diag(q_angle, q_velocity))
    q_velocity: float = 0.0
    substeps: int = 5


#: the paper's action set U [V]
PENDULUM_ACTIONS = (-2.0, -1.0, -0.05, 0.0, 0.05, 1.0, 2.0)


def _ode(p: PendulumParams):
    def ode(x, u):
        alpha, omega = x[0], x[1]
        acc = (p.m * p.g * p.l * ca.sin(alpha) - p.b * omega - (p.K**2 / p.R) * omega + (p.K / p.R) * u[0]) / p.J
        return ca.vertcat(omega, acc)

    return ode


def pendulum(*, actions=None, **overrides) -> Plant:
    """The pendulum swing-up benchmark; any field of :class:`PendulumParams` can be overridden.

    Parameters
    ----------
    actions : array_like, optional
        The discrete action set U (voltages), default :data:`PENDULUM_ACTIONS`.
    **overrides
        Fields of :class:`PendulumParams`.

    Returns
    -------
    Plant
        The plant "pendulum".

    Examples
    --------
    >>> pendulum(R=10.0, substeps=20)  # doctest: +ELLIPSIS
    Plant('pendulum', ...)
    """
    check_kwargs(overrides, [f.name for f in fields(PendulumParams)], "pendulum()")
    p = replace(PendulumParams(), **overrides)
    acts = np.asarray(PENDULUM_ACTIONS if actions is None else actions, dtype=float).reshape(-1, 1)

    def reward(x, u, xn):
        return -(p.q_angle * xn[0] ** 2 + p.q_velocity * xn[1] ** 2)

    return make_plant(
        name="pendulum",
        ode=_ode(p),
        state_names=("alpha", "omega"),
        action_names=("u",),
        state_bounds=[(-np.pi, np.pi), (-p.max_velocity, p.max_velocity)],
        action_bounds=[(-p.max_voltage, p.max_voltage)],
        actions=acts,
        goal=(0.0, 0.0),
        ts=p.ts,
        reward=reward,
        boundary=("wrap", "clip"),
        substeps=p.substeps,
        params=asdict(p),
        defaults={"gamma": 0.99999, "grid": (21, 21), "epsilon": 1e-5, "horizon": 3.0},
    )
