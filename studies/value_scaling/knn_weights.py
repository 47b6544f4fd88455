"""The knn averager's weights: modified Shepard (the default) against Gaussian kernels, 2 and 4 states.

    python -m studies.value_scaling.knn_weights

N = 6561 samples (= 9^4); prints relative RMSE against the reference of bench/value_scaling.py and the
greedy policy's return (100 starts, 50 steps). Swaps the private weight function in place: frozen with
studies/value_scaling (not maintained or tested).
"""

import time

import numpy as np
import scipy.sparse as sp

import casadi_sngp.value.fitted as fitted
from bench.value_scaling import Reference, greedy_return, integrator_plant

SHEPARD = fitted._knn_weights


def gauss(tree, Z, k, n_centres, scale=0.5):
    """Gaussian weights exp(-(d / (scale · d_k))²) over the k nearest centres, rows summing to 1."""
    d, idx = tree.query(Z, k=k)
    h = np.maximum(d[:, -1:], 1e-12) * scale
    w = np.exp(-(d / h) ** 2)
    w /= w.sum(axis=1, keepdims=True)
    rows = np.repeat(np.arange(len(Z)), k)
    out = sp.csr_matrix((w.ravel(), (rows, idx.ravel())), shape=(len(Z), n_centres))
    out.sum_duplicates()
    return out


if __name__ == "__main__":
    ref = Reference()
    for n in (2, 4):
        plant = integrator_plant(n)
        rng = np.random.default_rng(1)
        X_test = plant.state_lower + rng.random((2000, n)) * plant.span
        X0 = plant.state_lower + rng.random((100, n)) * plant.span
        V = ref(X_test)
        spread = V.max() - V.min()
        print(n, "reference return", greedy_return(plant, ref, X0, 50))
        for name, fn, k in (("shepard", SHEPARD, 8), ("shepard", SHEPARD, 16), ("gauss.5", gauss, 8),
                            ("gauss.5", gauss, 16), ("gauss1", lambda *a: gauss(*a, scale=1.0), 16)):
            fitted._knn_weights = fn
            t = time.time()
            vf = fitted.fitted_value_iteration(plant, samples=6561, size=k)
            err = float(np.sqrt(np.mean((vf(X_test) - V) ** 2)) / spread)
            print(n, name, k, f"{time.time() - t:.1f}s", round(err, 4), round(greedy_return(plant, vf, X0, 50), 3))
