"""A run-time input-rate penalty for the argmax policies (issue #11): hysteresis on the input.

:class:`RatePenaltyPolicy` wraps an argmax policy (:class:`~casadi_sngp.policy.RawPolicy`, a
:class:`~casadi_sngp.policy.BaselinePolicy`, any :class:`~casadi_sngp.policy.ArgmaxPolicy`) or a
:class:`~casadi_sngp.policy.HybridPolicy` and chooses, given the previous step's action u_prev, ::

    u_k = argmax_u  S(x_k, u) − λ ‖(u − u_prev) / span‖²        (span = action_upper − action_lower)

with S in RHS units: RHS(x, u) = r + γ V̂(f(x, u)) for a Baseline (and a Hybrid's fallback), a·P for
a proxy P scaled by a > 0 (:func:`casadi_sngp.proxy.calibration.proxy_scale`). At the first step
(u_prev None) there is no penalty: the wrapped policy's own action. λ = 0 gives the wrapped policy's
actions bit for bit; ties go to the lowest index, as everywhere. A fixed action dimension (zero span)
costs nothing (:func:`~casadi_sngp.proxy.training.action_penalty`).

Why at run time, not in the fitting RHS. The one-step rate-penalised RHS is
RHS_λ(x, u_prev, u) = RHS(x, u) − λ‖(u − u_prev)/span‖², and the penalty is a known function. Fitting a
proxy P(x, u_prev, u) to RHS_λ would make SNGP rediscover a quadratic in u_prev that we can write
down; adding the known term to the proxy instead is exact: for a least-squares (value-fitness) proxy,
fitting P(x, u_prev, u) to RHS_λ with the penalty as a known offset is the same problem as fitting
P(x, u) to RHS. An order-class proxy is scale-free, so before a known term can be added it must be put
in RHS units: a is the least-squares slope of RHS on P after centring both within each training state
(only within-state differences matter to an argmax). A value-fitness proxy, already linearly scaled
to RHS, gets a ≈ 1 from the same formula. Only the reward used to CHOOSE actions carries the penalty:
V̂ and every reported return keep the plant's own reward.

:class:`~casadi_sngp.policy.ContinuousProxyPolicy` (the continuous climb) takes no rate penalty.

Choosing λ (``--rate-penalty auto``). λ acts on a·P, and a differs between proxies by orders of
magnitude, so a λ chosen on one run does not carry over to another. :func:`choose_rate` picks one per
policy from the closed loop itself: among :func:`rate_candidates` (multiples of the run's RHS scale,
:func:`casadi_sngp.proxy.calibration.rate_scale`, so the grid follows the plant's reward units), the λ
with the least input total variation whose average return on a training stream of initial states is
within ``tolerance`` of the best candidate's (tolerance 0: the best-returning λ). The same rule
one level up (:func:`smoothest_within`) then chooses the run's best proxy: the least input TV at its
chosen λ among the proxies whose return there is within ``tolerance`` of the best return any proxy
reached at any candidate λ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_choice, check_number
from ..proxy.training import action_penalty, action_span
from .base import ArgmaxPolicy, Policy
from .baseline import BaselinePolicy
from .proxy_policies import HybridPolicy

__all__ = ["RatePenaltyPolicy", "rate_penalised", "rate_cost", "RATE_NORMS", "RATE_AUTO", "AUTO_RATE_FACTORS",
           "AUTO_RATE_SMALLEST", "AUTO_RATE_LARGEST", "auto_rate_factors",
           "RateChoice", "rate_candidates", "choose_rate", "smoothest_within", "smoothest_of"]

#: how a change of the input is charged: λ‖Δu/span‖² (l2, smooth: many small steps are cheap) or
#: λ‖Δu/span‖₁ (l1: exactly what input total variation adds up, so a step costs its size whether it is
#: taken at once or in pieces)
RATE_NORMS = ("l2", "l1")
#: ``rate_penalty="auto"``: choose λ per policy on training starts (:func:`choose_rate`)
RATE_AUTO = "auto"
#: the smallest nonzero λ that ``auto`` tries, as a multiple of the run's RHS scale
AUTO_RATE_SMALLEST = 1 / 64
#: the largest one by default: at 1/2 a full-span step costs half of what separates a typical state's
#: best and worst action (``--rate-max`` moves it)
AUTO_RATE_LARGEST = 1 / 2


def auto_rate_factors(largest: float = AUTO_RATE_LARGEST) -> tuple[float, ...]:
    """The λ that ``auto`` tries, as multiples of the run's RHS scale (the median over training states of
    the range of RHS over a state's actions): 0, then ``largest`` halved down to the last value not below
    :data:`AUTO_RATE_SMALLEST`, in increasing order (``largest`` < that smallest: 0 and ``largest``)."""
    largest = check_number(largest, "rate_max", minimum=0.0, strict_minimum=True)
    factors = [largest]
    while factors[-1] / 2 >= AUTO_RATE_SMALLEST:
        factors.append(factors[-1] / 2)
    return (0.0, *reversed(factors))


#: the default candidates: 0, 1/64, 1/32, …, 1/2
AUTO_RATE_FACTORS = auto_rate_factors()


def rate_cost(plant, delta: np.ndarray, weight: float, norm: str = "l2") -> np.ndarray:
    """The penalty of input changes ``delta`` (…, n_u): λ‖Δu/span‖² or λ‖Δu/span‖₁ (a zero span costs
    nothing, as in :func:`~casadi_sngp.proxy.training.action_penalty`)."""
    check_choice(norm, RATE_NORMS, "rate_norm")
    if norm == "l2":
        return action_penalty(plant, delta, weight)
    return float(weight) * np.sum(np.abs(np.asarray(delta, dtype=float) / action_span(plant)), axis=-1)


class RatePenaltyPolicy(Policy):
    """``policy``'s choice with −``weight``·‖(u − u_prev)/span‖² added to its scores in RHS units
    (``scale`` · the proxy's score; a Baseline's or a Hybrid fallback's RHS as it is)."""

    def __init__(self, policy: ArgmaxPolicy | HybridPolicy, weight: float, scale: float = 1.0, norm: str = "l2"):
        if not isinstance(policy, (ArgmaxPolicy, HybridPolicy)):
            raise TypeError(f"a rate penalty needs an ArgmaxPolicy or a HybridPolicy (scores over candidate "
                            f"actions); got {type(policy).__name__}")
        self.weight = check_number(weight, "rate_penalty", minimum=0.0)
        check_choice(norm, RATE_NORMS, "rate_norm")
        self.norm = norm
        self.scale = check_number(scale, "scale", minimum=0.0, strict_minimum=True)
        if isinstance(policy, BaselinePolicy) and self.scale != 1.0:
            raise ValueError(f"a BaselinePolicy scores in RHS units already: scale must be 1; got {scale!r}")
        self.policy = policy
        self.plant = policy.plant
        self.actions = policy.actions

    def scores(self, X: np.ndarray) -> np.ndarray:
        """The unpenalised scores in RHS units, shape (n, M)."""
        p = self.policy
        if isinstance(p, HybridPolicy):
            return p.scores(X, proxy_scale=self.scale)
        return p.scores(X) if isinstance(p, BaselinePolicy) else self.scale * p.scores(X)

    def act(self, X: np.ndarray) -> np.ndarray:
        """No previous action: the wrapped policy's own."""
        return self.policy.act(X)

    def act_after(self, X: np.ndarray, U_prev: np.ndarray | None) -> np.ndarray:
        if U_prev is None or self.weight == 0.0:
            return self.policy.act(X)
        U_prev = np.asarray(U_prev, dtype=float)
        if U_prev.shape != (X.shape[0], self.plant.n_actions):
            raise ValueError(f"U_prev must have shape ({X.shape[0]}, {self.plant.n_actions}); got {U_prev.shape}")
        cost = rate_cost(self.plant, self.actions[None, :, :] - U_prev[:, None, :], self.weight, self.norm)
        return self.actions[np.argmax(self.scores(X) - cost, axis=1)]

    def __repr__(self) -> str:
        return f"RatePenaltyPolicy({self.policy!r}, rate_penalty={self.weight:g}, scale={self.scale:.4g})"


def rate_penalised(policy, weight: float, scale: float = 1.0, norm: str = "l2"):
    """``policy`` with the rate penalty ``weight`` (:class:`RatePenaltyPolicy`); ``policy`` itself when
    ``weight`` is 0 (after validating both numbers)."""
    wrapped = RatePenaltyPolicy(policy, weight, scale, norm)
    return policy if wrapped.weight == 0.0 else wrapped


def rate_candidates(scale: float, factors=AUTO_RATE_FACTORS) -> tuple[float, ...]:
    """The λ that ``--rate-penalty auto`` tries: ``factors`` × ``scale`` (the run's RHS scale, > 0)."""
    scale = check_number(scale, "RHS scale", minimum=0.0, strict_minimum=True)
    return tuple(float(f) * scale for f in factors)


@dataclass(frozen=True)
class RateChoice:
    """How one policy's λ was chosen (``--rate-penalty auto``): every candidate's average return and
    input total variation on the training starts, and the index of the chosen one."""

    lambdas: tuple[float, ...]
    #: average return on the training starts, per candidate
    returns: tuple[float, ...]
    #: input total variation per second on the training starts (mean over runs, Σ over action dimensions
    #: of TV / span, so that dimensions of other units add up), per candidate
    input_tv: tuple[float, ...]
    tolerance: float
    chosen: int

    @property
    def weight(self) -> float:
        """The chosen λ."""
        return self.lambdas[self.chosen]

    def to_dict(self) -> dict:
        return {"lambdas": list(self.lambdas), "returns": list(self.returns), "input_tv": list(self.input_tv),
                "tolerance": self.tolerance, "chosen": self.chosen}

    @classmethod
    def from_dict(cls, data: dict) -> "RateChoice":
        if not isinstance(data, dict):
            raise ValueError(f"a rate choice must be a JSON object; got {type(data).__name__}")
        return choose_rate(data["lambdas"], data["returns"], data["input_tv"], data["tolerance"], chosen=data["chosen"])


def choose_rate(lambdas, returns, input_tv, tolerance: float, *, chosen: int | None = None) -> RateChoice:
    """The candidate (of ``lambdas``, with average returns ``returns`` and input TV ``input_tv`` on
    training starts) with the least input TV among those whose return is at least
    R* − ``tolerance``·|R*|, R* the best return; ties go to the smaller λ. ``chosen`` (when reading a
    stored choice) must be the index this rule gives."""
    lam = tuple(check_number(v, "rate penalty candidate", minimum=0.0) for v in lambdas)
    ret = tuple(float(v) for v in returns)
    tv = tuple(float(v) for v in input_tv)
    tolerance = check_number(tolerance, "rate_tolerance", minimum=0.0, maximum=1.0)
    if not lam or len(ret) != len(lam) or len(tv) != len(lam):
        raise ValueError(f"a rate choice needs one return and one TV per candidate λ; got {len(lam)} candidates, "
                         f"{len(ret)} returns, {len(tv)} TVs")
    finite = [i for i in range(len(lam)) if np.isfinite(ret[i]) and np.isfinite(tv[i])]
    if not finite:
        raise ValueError("no candidate λ has a finite return and TV")
    best = max(ret[i] for i in finite)
    bound = best - tolerance * abs(best)
    pick = min((i for i in finite if ret[i] >= bound), key=lambda i: (tv[i], lam[i]))
    if chosen is not None and chosen != pick:
        raise ValueError(f"the stored rate choice {chosen} is not the rule's ({pick}) for its own figures")
    return RateChoice(lam, ret, tv, tolerance, pick)


def smoothest_within(choices: list[RateChoice], tolerance: float) -> int:
    """The index of the proxy (each with its :class:`RateChoice` of one method) with the least input TV
    at its chosen λ among those whose return there is at least R* − ``tolerance``·|R*|, R* the best
    return of any proxy at any candidate λ (so the pick loses at most ``tolerance`` against the best
    controller tried); ties go to the lower index. One exists: the proxy that reached R* has a chosen
    λ within its own bound, which is R*'s."""
    if not choices:
        raise ValueError("no proxies to choose from")
    best = max(max(r for r in c.returns if np.isfinite(r)) for c in choices)
    return smoothest_of([c.returns[c.chosen] for c in choices], [c.input_tv[c.chosen] for c in choices],
                        tolerance, best=best, name="rate_tolerance")


def smoothest_of(returns, input_tv, tolerance: float, *, best: float | None = None, name: str = "tolerance") -> int:
    """The index with the least input TV among the entries whose average return is at least
    R* − ``tolerance``·|R*| (R* = ``best``, by default the best finite return of them); ties go to the
    lower index. With ``tolerance`` 0 it is the best return (its least-TV entry if several tie)."""
    tolerance = check_number(tolerance, name, minimum=0.0, maximum=1.0)
    ret = np.asarray(returns, dtype=float)
    tv = np.asarray(input_tv, dtype=float)
    if ret.ndim != 1 or ret.shape != tv.shape or not ret.size:
        raise ValueError(f"one return and one input TV per entry, at least one; got {ret.shape} and {tv.shape}")
    finite = np.isfinite(ret)
    if best is None:
        if not finite.any():
            raise ValueError("no entry has a finite return")
        best = float(ret[finite].max())
    bound = best - tolerance * abs(best)
    eligible = [k for k in range(ret.size) if finite[k] and ret[k] >= bound]
    if not eligible:
        raise ValueError(f"no entry's return reaches {bound:g}")
    return min(eligible, key=lambda k: (tv[k], k))
