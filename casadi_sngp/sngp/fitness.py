"""Fitness plug-ins for the SNGP engine: vectorised over a batch of nodes.

A fitness is any callable ``fitness(outputs) -> values`` where ``outputs`` has shape ``(k, n_samples)``
(one row per node being (re)evaluated) and ``values`` has shape ``(k,)``; **lower is better**. The engine
maps every non-finite fitness value, and every row of ``outputs`` that contains a non-finite value, to
``+inf``, so a plug-in need not guard against overflowing candidates. Rows are independent: the fitness of
a row must not depend on the other rows of the batch (the engine evaluates batches of varying size).

Optional attributes a plug-in may define:

* ``nonfinite_safe = True``: the plug-in itself returns a non-finite value for every row that contains
  NaN/inf (the engine then skips its own scan of the rows);
* ``constant_fitness(values) -> (k,)``: the fitness of the constant rows ``values[i]·ones(n)``; the
  engine then evaluates head (constant-valued) nodes without forming their rows.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .._checks import check_finite
from .reductions import dot, rowdot, rownorms

__all__ = ["Fitness", "MSEFitness"]


@runtime_checkable
class Fitness(Protocol):
    """The fitness plug-in protocol (lower is better)."""

    def __call__(self, outputs: np.ndarray) -> np.ndarray:  # pragma: no cover - protocol
        ...


#: a row whose variance is below this fraction of its mean square is treated as constant by the
#: linear scaling (slope 0): its relative spread (< 3e-6) is at the level where a + b·o would be
#: numerically meaningless, and exactly constant rows (head nodes) must be recognised cheaply.
_CONST_REL_VAR = 1e-11
#: the closed-form fast path is replaced by explicit residuals when the MSE is below this fraction of
#: its scale (near-perfect fit: the closed form would lose the digits to cancellation) ...
_REDO_REL = 1e-6
#: ... or when the row's variance is below this fraction of its mean square (|mean| >> std).
_ILL_REL = 1e-8


class MSEFitness:
    """Mean squared error against targets ``y``, per row.

    With ``linear_scaling=True`` (Keijzer 2003) each row ``o`` is first fitted in closed form as
    ``a + b·o`` (least squares), and the MSE of the scaled row is returned; :meth:`scaling` gives the
    ``(a, b)`` pairs so the scaled model can be rebuilt (``SNGPRegressor`` does). A row that is constant
    (up to round-off) gets ``b = 0, a = mean(y)``, i.e. fitness ``var(y)``.

    Speed: the fitness is first computed in closed form from three row reductions (``Σo``, ``Σo²``,
    ``Σo·(y−ȳ)``); rows where that is ill-conditioned (near-constant rows, near-perfect fits) are
    recomputed from explicit residuals (:meth:`explicit`), so small fitness values keep their digits.
    Every sum is :mod:`.reductions`' (the same bits on every machine), not BLAS's.
    A row whose sum of squares overflows gets ``inf`` (it overflowed for any practical purpose).

    Parameters
    ----------
    y : array-like of shape (n_samples,)
        Finite targets.
    linear_scaling : bool, default False
        Score ``a + b·o`` with the least-squares ``a, b`` of each row ``o`` instead of ``o`` itself.
    """

    def __init__(self, y, *, linear_scaling: bool = False):
        y = np.asarray(y, dtype=float)
        if y.ndim != 1 or y.shape[0] == 0:
            raise ValueError(f"y must be a non-empty 1-D array; got shape {np.shape(y)}")
        check_finite(y, "y")
        self.y = y
        self.linear_scaling = bool(linear_scaling)
        self._n = y.shape[0]
        self._ymean = float(y.mean())
        self._yc = y - self._ymean
        self._yy = dot(y, y)
        self._vary = dot(self._yc, self._yc) / self._n

    #: the result is non-finite for every row containing NaN/inf (the engine then skips its own scan)
    nonfinite_safe = True

    def _rows(self, outputs) -> np.ndarray:
        o = np.asarray(outputs, dtype=float)
        if o.ndim == 1:
            o = o[None, :]
        if o.ndim != 2 or o.shape[1] != self._n:
            raise ValueError(f"outputs must have shape (k, {self._n}); got {np.shape(outputs)}")
        return o

    def scaling(self, outputs) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares ``(a, b)`` per row such that ``a + b·outputs[i] ≈ y``.

        Parameters
        ----------
        outputs : array-like of shape (k, n_samples) or (n_samples,)
            Rows of node outputs.

        Returns
        -------
        tuple of numpy.ndarray
            ``a`` and ``b``, shape ``(k,)`` each (``b = 0, a = mean(y)`` for a constant row).
        """
        o = self._rows(outputs)
        with np.errstate(all="ignore"):
            b, oc = self._slope(o)
            a = self._ymean - b * o.mean(axis=1)
        return a, b

    def _slope(self, o):
        omean = o.mean(axis=1)
        oc = o - omean[:, None]
        var = rownorms(oc) / self._n
        cov = rowdot(oc, self._yc) / self._n
        meansq = rownorms(o) / self._n
        const = ~(var > _CONST_REL_VAR * meansq)
        return np.where(const, 0.0, cov / np.where(const, 1.0, var)), oc

    def __call__(self, outputs) -> np.ndarray:
        o = self._rows(outputs)
        n = self._n
        with np.errstate(all="ignore"):
            # fast path: three reductions (sum(o), sum(o*(y - ymean)), sum(o²)), then closed-form MSE
            s1, sy, s2 = np.add.reduce(o, axis=1), rowdot(o, self._yc), rownorms(o)
            if not self.linear_scaling:
                # mean((o - y)^2) = (s2 - 2 o.y + y.y)/n with o.y = sy + ymean*s1
                f = (s2 - 2.0 * (sy + self._ymean * s1) + self._yy) / n
                redo = f <= _REDO_REL * (s2 / n + self._yy / n)
            else:
                mo = s1 / n
                var = s2 / n - mo * mo
                cov = sy / n
                f = np.where(var > 0, self._vary - cov * cov / np.where(var > 0, var, 1.0), self._vary)
                const = var <= _CONST_REL_VAR * (s2 / n)
                f = np.where(const, self._vary, f)
                # ill-conditioned rows (nearly constant, or near-perfect fit): explicit residuals
                redo = ~const & ((var <= _ILL_REL * (s2 / n)) | (f <= _REDO_REL * self._vary))
            f = np.where(np.isfinite(s1) & np.isfinite(s2) & np.isfinite(sy), f, np.inf)
            redo &= np.isfinite(f)
            if redo.any():
                idx = np.flatnonzero(redo)
                f[idx] = self.explicit(o[idx])
            return np.maximum(f, 0.0)

    def constant_fitness(self, values) -> np.ndarray:
        """Fitness of constant rows ``values[i]·ones(n)`` without forming them (optional engine hook,
        used for head nodes): ``var(y)`` with linear scaling, else ``var(y) + (c − mean(y))²``."""
        c = np.asarray(values, dtype=float)
        if self.linear_scaling:
            return np.full(c.shape, self._vary)
        with np.errstate(all="ignore"):
            return self._vary + (c - self._ymean) ** 2

    def explicit(self, outputs) -> np.ndarray:
        """The same fitness computed from explicit residuals (slower, no cancellation)."""
        o = self._rows(outputs)
        with np.errstate(all="ignore"):
            if not self.linear_scaling:
                d = o - self.y
                return rownorms(d) / self._n
            b, oc = self._slope(o)
            r = self._yc - b[:, None] * oc
            return rownorms(r) / self._n

    def __repr__(self) -> str:
        return f"MSEFitness(n_samples={self._n}, linear_scaling={self.linear_scaling})"
