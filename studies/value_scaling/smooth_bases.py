"""The three regressions of fitted value iteration against a fine grid, 1 and 2 states.

    python -m studies.value_scaling.smooth_bases

Prints state count, basis, size, N, seconds, updates, converged, relative RMSE and relative max error
against a fine grid V̂ (2001 points / 201 × 201, policy iteration) on 1000 uniform states (the plants
of bench/value_scaling.py). Frozen with studies/value_scaling (not maintained or tested).
"""

import time
import warnings

import numpy as np

from bench.value_scaling import integrator_plant
from casadi_sngp.value import fitted_value_iteration, fuzzy_v_iteration

if __name__ == "__main__":
    warnings.simplefilter("ignore")
    for n, grid, Ns in ((1, (2001,), (100, 300)), (2, (201, 201), (1000, 2000))):
        plant = integrator_plant(n)
        ref = fuzzy_v_iteration(plant, grid=grid, method="policy")
        T = plant.state_lower + np.random.default_rng(5).random((1000, n)) * plant.span
        V = ref(T)
        span = V.max() - V.min()
        for basis, size in (("knn", 8), ("rff", 100), ("poly", 2), ("poly", 4), ("poly", 6)):
            for N in Ns:
                t = time.time()
                f = fitted_value_iteration(plant, samples=N, basis=basis, size=size)
                dt = time.time() - t
                e = f(T) - V
                print(n, basis, size, N, f"{dt:.2f}s", f.iterations, f.converged,
                      round(float(np.sqrt(np.mean(e ** 2)) / span), 4), round(float(np.max(np.abs(e)) / span), 4))
