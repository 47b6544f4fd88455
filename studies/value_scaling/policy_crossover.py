"""Plain sweeps against policy iteration on the dense grid, by state dimension, grid size and γ.

    python -m studies.value_scaling.policy_crossover 2x9 2x41 3x9 4x9      # n x B per argument
    python -m studies.value_scaling.policy_crossover 3x21 4x13

Prints one markdown row per (n, B, γ): sweeps and seconds of each solver on the same grid transitions
(the plants of bench/value_scaling.py). Frozen with studies/value_scaling (not maintained or tested).
"""

import sys
import time

from bench.value_scaling import integrator_plant
from casadi_sngp.value import fuzzy_v_iteration, grid_transitions, make_grid

GAMMAS = (0.95, 0.99, 0.999)

if __name__ == "__main__":
    for n, B in [tuple(map(int, a.split("x"))) for a in sys.argv[1:]]:
        for gamma in GAMMAS:
            plant = integrator_plant(n, gamma=gamma)
            tr = grid_transitions(plant, make_grid(plant.state_lower, plant.state_upper, (B,) * n))
            out = []
            for method in ("plain", "policy"):
                t = time.perf_counter()
                vf = fuzzy_v_iteration(plant, grid=(B,) * n, transitions=tr, method=method)
                out.append(f"{method} {vf.iterations} it {time.perf_counter() - t:.3f} s")
            print(f"| {n} | {B}^{n} = {B ** n} | {gamma} | " + " | ".join(out) + " |", flush=True)
