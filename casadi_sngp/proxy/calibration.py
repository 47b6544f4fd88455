"""A proxy's scores in RHS units: the scale a > 0 with a·P ≈ RHS + (a per-state offset).

An order-class proxy is fitted to the order of RHS(x, u) over each training state's actions, so its
own scale is arbitrary. A known term in RHS units — the run-time input-rate penalty
(:mod:`casadi_sngp.policy.rate_penalty`) — can be added to it only after it is put in those units.
Only differences between one state's actions matter to an argmax, so both P and RHS are centred
within each training state first (each state's offset is irrelevant), and a is the least-squares
slope of the centred RHS on the centred P over every (state, fitted action):

    a = Σ_ij P̃_ij R̃_ij / Σ_ij P̃_ij²,   P̃_ij = P_ij − mean_j P_ij,  R̃_ij = RHS_ij − mean_j RHS_ij.

A value-fitness proxy is already linearly scaled to RHS and gets a ≈ 1 from the same formula. If the
slope is ≤ 0 or not finite (a proxy that orders the actions against RHS, or not at all), the ratio of
the within-state standard deviations √(Σ R̃² / Σ P̃²) is used instead, with a ``RuntimeWarning``; a
proxy constant within every state gets 1 (its scores then do not matter). States where a score or
an RHS is not finite are left out.
"""

from __future__ import annotations

import warnings

import numpy as np

from .training import ProxyTrainingSet

__all__ = ["proxy_scale", "centred_slope", "rate_scale"]


def centred_slope(P: np.ndarray, R: np.ndarray) -> tuple[float, float]:
    """(least-squares slope of R on P, ratio of within-row standard deviations), both after centring
    each row of P and R (shape (N, M)); rows with a non-finite value left out. NaN where undefined."""
    P, R = np.asarray(P, dtype=float), np.asarray(R, dtype=float)
    if P.shape != R.shape or P.ndim != 2:
        raise ValueError(f"P and R must be arrays of the same shape (N, M); got {P.shape} and {R.shape}")
    ok = np.isfinite(P).all(axis=1) & np.isfinite(R).all(axis=1)
    # a row of equal scores centres to exactly 0 (its mean may differ from them in the last bit)
    Pc = np.where(np.ptp(P[ok], axis=1, keepdims=True) > 0, P[ok] - P[ok].mean(axis=1, keepdims=True), 0.0)
    Rc = R[ok] - R[ok].mean(axis=1, keepdims=True)
    pp, pr, rr = float(np.sum(Pc * Pc)), float(np.sum(Pc * Rc)), float(np.sum(Rc * Rc))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (pr / pp if pp > 0 else float("nan")), (float(np.sqrt(rr / pp)) if pp > 0 else float("nan"))


def proxy_scale(training_set: ProxyTrainingSet, proxy, *, warn: bool = True) -> float:
    """a > 0 such that a·P is ``proxy``'s score in the RHS units of ``training_set`` (module docstring);
    ``warn=False`` takes the fallbacks silently (for proxies expected to need them)."""
    slope, ratio = centred_slope(training_set.proxy_scores(proxy), training_set.rhs)
    if np.isfinite(slope) and slope > 0:
        return slope
    if np.isfinite(ratio) and ratio > 0:
        scale, why = ratio, (f"the proxy's scores do not rise with RHS within the training states (slope {slope:g}): "
                             f"scaled by the ratio of within-state standard deviations, {ratio:g}")
    else:
        scale, why = 1.0, "the proxy's scores are constant within every training state: scale 1"
    if warn:
        warnings.warn(why, RuntimeWarning, stacklevel=2)
    return scale


def rate_scale(training_set: ProxyTrainingSet) -> float:
    """The RHS scale that ``--rate-penalty auto``'s candidates are multiples of: the median over training
    states of the range of RHS over the state's actions (> 0; a plant whose actions never differ gets 1)."""
    R = np.asarray(training_set.rhs, dtype=float)
    with warnings.catch_warnings():  # a state without one finite RHS gives NaN, left out below
        warnings.simplefilter("ignore", RuntimeWarning)
        spread = np.nanmax(R, axis=1) - np.nanmin(R, axis=1)
    spread = spread[np.isfinite(spread)]
    scale = float(np.median(spread)) if spread.size else 0.0
    return scale if scale > 0 else 1.0
