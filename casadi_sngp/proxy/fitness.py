"""The paper's order-class fitness, as an SNGP fitness plug-in vectorised over node batches."""

from __future__ import annotations

import numpy as np

from ..sngp.reductions import rowdot
from .training import TIE_RTOL, ProxyTrainingSet

__all__ = ["OrderClassFitness", "proxy_best", "fitted_flags", "coverage", "sample_penalties", "DIST_WEIGHT"]

#: weight of the distance term in fn (the paper's)
DIST_WEIGHT = 0.1


def proxy_best(P: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """True where the proxy ranks u^j best (ties within ``rtol`` share the best class); P has shape (..., M)."""
    pmax = P.max(axis=-1, keepdims=True)
    return P >= pmax - rtol * np.maximum(1.0, np.abs(pmax))


def sample_penalties(P: np.ndarray, best: np.ndarray) -> np.ndarray:
    """Σ_j fn(j) + fp(j) per sample: P has shape (..., N, M), ``best`` (N, M) RHS's best class.

    fn(j) = 1 + 0.1·min(1, |P(f(x, u^k)) − P(f(x, u^j))|) for a truly best action not ranked best by P
    (u^k the action P ranks best), fp(j) = 1 for a non-best action that P ranks best. This is the
    readable reference; :class:`OrderClassFitness` computes the same sums in a faster layout.
    """
    pbest = proxy_best(P)
    dist = np.minimum(1.0, P.max(axis=-1, keepdims=True) - P)
    fn = np.where(best & ~pbest, 1.0 + DIST_WEIGHT * dist, 0.0)
    fp = (~best & pbest).astype(float)
    return (fn + fp).sum(axis=-1)


def fitted_flags(P: np.ndarray, best: np.ndarray) -> np.ndarray:
    """c^i: True where the proxy's best class equals RHS's best class, shape (..., N).

    This is exactly "no fn and no fp at the sample", so fitness 0 ⇔ coverage 1.
    """
    return np.all(proxy_best(P) == best, axis=-1)


def coverage(P: np.ndarray, best: np.ndarray) -> np.ndarray | float:
    """Share of fitted training samples."""
    return fitted_flags(P, best).mean(axis=-1)


class OrderClassFitness:
    """fitness(P) = Σ_i w(x^i) Σ_j (fn(j) + fp(j)) over a training set; lower is better, 0 is perfect.

    Called by the SNGP engine with ``outputs`` of shape (k, M·N): row r holds one candidate proxy at the
    training set's next states in the action-major order of ``ProxyTrainingSet.inputs()``.
    With ``normalise`` the weights are divided by Σw (ordering of candidates unchanged). The sums are
    :mod:`~casadi_sngp.sngp.reductions`' (the same bits on every machine), not BLAS's.
    """

    def __init__(self, training_set: ProxyTrainingSet, *, normalise: bool = True):
        # keep arrays only, so the fitness pickles cheaply to parallel workers
        N, M = training_set.n_samples, training_set.n_candidates
        w = training_set.weights / (training_set.weights.sum() if normalise else 1.0)
        self.shape = (M, N)
        #: RHS's best class, action-major (M, N)
        self.best = np.ascontiguousarray(training_set.best.T)
        self._w = np.tile(w, M)  # weight of every (action, state) entry
        self._best_flat = self.best.ravel()

    def __call__(self, outputs: np.ndarray) -> np.ndarray:
        M, N = self.shape
        P = np.asarray(outputs, dtype=float).reshape(-1, M, N)
        k = P.shape[0]
        if k == 0:
            return np.empty(0)
        with np.errstate(invalid="ignore", over="ignore"):
            pmax = P.max(axis=1)
            thr = pmax - TIE_RTOL * np.maximum(1.0, np.abs(pmax))
            pbest = (P >= thr[:, None, :]).reshape(k, -1)
            # Σ (fn + fp) = Σ [best ≠ pbest] + 0.1 Σ [best ∧ ¬pbest] · min(1, pmax − P)
            missed = self._best_flat & ~pbest
            gap = np.minimum(1.0, (pmax[:, None, :] - P).reshape(k, -1))
            fit = rowdot(pbest != self._best_flat, self._w) + DIST_WEIGHT * rowdot(np.where(missed, gap, 0.0), self._w)
        fit[~np.isfinite(P.reshape(k, -1)).all(axis=1)] = np.inf
        return fit

    def fitted(self, outputs: np.ndarray) -> np.ndarray:
        """c^i per row of outputs, shape (k, N)."""
        M, N = self.shape
        P = np.asarray(outputs, dtype=float).reshape(-1, M, N).transpose(0, 2, 1)
        return fitted_flags(P, self.best.T)

    def coverage(self, outputs: np.ndarray) -> np.ndarray:
        """Share of the training samples each candidate's ``outputs`` fit, shape (n_candidates,)."""
        return self.fitted(outputs).mean(axis=-1)
