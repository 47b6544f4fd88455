"""Magnetic manipulation, the paper's second benchmark: a steel ball on a rail above two coils at 0 m and 0.025 m."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import casadi as ca
import numpy as np

from .._checks import check_kwargs
from .plant import Plant, make_plant

__all__ = ["MagmanParams", "magman"]


@dataclass(frozen=True)
class MagmanParams:
    """The magnetic manipulation plant's physical parameters, bounds and reward weights."""

    m: float = 3.2e-2  # ball mass [kg]
    b: float = 1.613e-2  # viscous friction [N s/m]
    c1: float = 5.52e-10  # coil force constant
    c2: float = 1.75e-4  # coil shape constant [m²]
    coil_spacing: float = 0.025  # coil i sits at i * coil_spacing [m]
    ts: float = 0.005  # sampling period [s]
    max_current: float = 0.6  # u_i in [0, max_current] [A]
    target: float = 0.01  # y_d [m]
    y_min: float = 0.0  # rail ends [m] (our default; the paper is silent)
    y_max: float = 0.05
    max_velocity: float = 0.4  # |ẏ| bound [m/s]
    q_position: float = 100.0  # reward weights, r = -(q_position |y_d - y'| + q_velocity |ẏ'|)
    q_velocity: float = 5.0
    substeps: int = 5


def _ode(p: MagmanParams):
    def ode(x, u):
        y, v = x[0], x[1]
        force = 0
        for i in range(2):
            d = y - p.coil_spacing * i
            force += -p.c1 * d / (d**2 + p.c2) ** 3 * u[i]
        return ca.vertcat(v, -(p.b / p.m) * v + force / p.m)

    return ode


def magman(*, actions=None, **overrides) -> Plant:
    """The magnetic-manipulation benchmark; any field of :class:`MagmanParams` can be overridden.

    Parameters
    ----------
    actions : array_like, optional
        The discrete action set U, shape (M, 2) (coil currents); default {(0, 0), (max, 0), (0, max)}.
    **overrides
        Fields of :class:`MagmanParams`.

    Returns
    -------
    Plant
        The plant "magman".
    """
    check_kwargs(overrides, [f.name for f in fields(MagmanParams)], "magman()")
    p = replace(MagmanParams(), **overrides)
    imax = p.max_current
    acts = np.asarray([[0.0, 0.0], [imax, 0.0], [0.0, imax]] if actions is None else actions, dtype=float)

    def reward(x, u, xn):
        return -(p.q_position * ca.fabs(p.target - xn[0]) + p.q_velocity * ca.fabs(xn[1]))

    def smooth_reward(x, u, xn, s):
        # |e| ≈ sqrt(e² + δ²) − δ with δ = s · 2 % of the variable's range: exact at s = 0
        dy, dv = s * 0.02 * (p.y_max - p.y_min), s * 0.02 * 2 * p.max_velocity
        soft_abs = lambda e, d: ca.sqrt(e**2 + d**2) - d  # noqa: E731
        return -(p.q_position * soft_abs(p.target - xn[0], dy) + p.q_velocity * soft_abs(xn[1], dv))

    return make_plant(
        name="magman",
        ode=_ode(p),
        state_names=("y", "v"),
        action_names=("u0", "u1"),
        state_bounds=[(p.y_min, p.y_max), (-p.max_velocity, p.max_velocity)],
        action_bounds=[(0.0, imax), (0.0, imax)],
        actions=acts,
        goal=(p.target, 0.0),
        ts=p.ts,
        reward=reward,
        smooth_reward=smooth_reward,
        boundary=("stop", "clip"),
        stop_velocity={0: 1},
        substeps=p.substeps,
        params=asdict(p),
        defaults={"gamma": 0.999999, "grid": (21, 27), "epsilon": 1e-8, "horizon": 1.0},
    )
