"""Speed of the SNGP engine: 5000 iterations, L = 200, MSE with linear scaling over 3,087 samples.

The task has the size of the pendulum's proxy search (441 states × 7 actions) on 2 variables. Printed:
wall and CPU time per run (median over ``--runs`` seeds), node evaluations per CPU second, and the
**kernel baseline** measured in the same run: the same number of node evaluations done as bare NumPy
row operations (``np.multiply`` into a preallocated row of 3,087 samples), i.e. an engine with no
Python overhead at all. ``overhead = engine CPU time / kernel baseline CPU time``. Target: CPU time
<= 10 s per run. ``--genes 8`` times the multi-gene model (SNGPRegressor's default) instead.

    python -m bench.sngp                      # 3 runs, about 10 s
    python -m bench.sngp --genes 8 --runs 3
    python -m bench.sngp --smoke              # tiny budget (tests/test_bench.py)

BLAS is pinned to one thread (one core, as the target says) before NumPy is imported. SNGPRegressor's
quality against Operon and gplearn is ``python -m bench.nguyen``.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from bench.common import command_line, machine_line  # noqa: E402
from casadi_sngp.sngp import SNGP, MSEFitness  # noqa: E402

N_SAMPLES = 3087
TARGET_CPU_SECONDS = 10.0


def task(seed: int = 0):
    """3,087 samples of 2 state variables (pendulum-like domain) and a smooth target."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-np.pi, np.pi, N_SAMPLES), rng.uniform(-30, 30, N_SAMPLES)])
    y = -(5 * X[:, 0] ** 2 + 0.01 * X[:, 1] ** 2) + np.cos(X[:, 0]) * 0.3
    return X, y


def run_once(X, fitness, iterations: int, seed: int, genes: int = 1):
    """(wall s, CPU s, result) of one seeded run of ``iterations`` iterations, L = 200."""
    eng = SNGP(population_size=200, max_iterations=iterations, time_limit=None, random_state=seed, genes=genes)
    c0, w0 = time.process_time(), time.perf_counter()
    res = eng.run(X, fitness)
    return time.perf_counter() - w0, time.process_time() - c0, res


def kernel_baseline(evaluations: int) -> float:
    """CPU seconds of ``evaluations`` bare row operations on 3,087 samples (no engine around them)."""
    rng = np.random.default_rng(0)
    a, b, out = rng.random(N_SAMPLES), rng.random(N_SAMPLES), np.empty(N_SAMPLES)
    c0 = time.process_time()
    for _ in range(evaluations):
        np.multiply(a, b, out=out)
    return time.process_time() - c0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="seeded runs 0..N-1 (medians)")
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--genes", type=int, default=1, help="1: the single-node engine of the paper")
    ap.add_argument("--smoke", action="store_true", help="tiny budget: 1 run of 200 iterations")
    args = ap.parse_args(argv)
    if args.smoke:
        args.runs, args.iterations = 1, 200

    print(machine_line())
    print(command_line())
    X, y = task()
    fitness = MSEFitness(y, linear_scaling=True)
    print(f"\n## {args.iterations} iterations, L = 200, {N_SAMPLES} samples, 2 variables, MSE with linear "
          f"scaling, genes = {args.genes}")
    print("| seed | wall [s] | CPU [s] | node evaluations | evaluations per CPU s | kernel baseline CPU [s] | "
          "overhead | best MSE |\n|---|---|---|---|---|---|---|---|")
    walls, cpus, rates, overheads = [], [], [], []
    for seed in range(args.runs):
        wall, cpu, res = run_once(X, fitness, args.iterations, seed, args.genes)
        base = kernel_baseline(res.evaluations)
        walls.append(wall)
        cpus.append(cpu)
        rates.append(res.evaluations / cpu)
        overheads.append(cpu / base)
        print(f"| {seed} | {wall:.2f} | {cpu:.2f} | {res.evaluations} | {rates[-1]:.0f} | {base:.3f} | "
              f"{overheads[-1]:.2f} | {res.best_fitness:.4g} |", flush=True)
    cpu = statistics.median(cpus)
    print(f"\nmedian: wall {statistics.median(walls):.2f} s, CPU {cpu:.2f} s, {statistics.median(rates):.0f} "
          f"node evaluations per CPU s, overhead {statistics.median(overheads):.2f}")
    print(f"# target (CPU <= {TARGET_CPU_SECONDS:g} s per run at 5000 iterations):",
          "met" if cpu <= TARGET_CPU_SECONDS else "MISSED")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
