"""Bench of the SNGP engine (issue 3, item 7).

(a) 5000 iterations, L = 200, on a fitness over 3,087 samples (the size of the pendulum proxy task:
    441 states × 7 actions) of 2 variables: wall and CPU time (median of ``--runs``), node evaluations
    per second, and the share of time inside NumPy kernels (tail kernels + the batched fitness calls,
    timed in an instrumented replay of the same seed) vs Python overhead. Target: ≤ 10 s.
    ``--genes N``: the same with a multi-gene model (:mod:`casadi_sngp.sngp.multigene`), times only.
(b) ``SNGPRegressor`` vs Operon and gplearn on Nguyen-1…8 at equal wall-clock budgets — delegated to
    ``bench/nguyen.py::run_nguyen_comparison(budget_seconds, seeds)``; skipped when that is missing.

Run:  python bench/sngp.py [--runs 3] [--iterations 5000] [--genes 1] [--budget 10] [--seeds 10] [--skip-nguyen]
BLAS is pinned to one thread (one core, as the target says) before NumPy is imported.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from casadi_sngp.sngp import SNGP, MSEFitness  # noqa: E402
from casadi_sngp.sngp.population import Population  # noqa: E402

N_SAMPLES = 3087


def task(seed: int = 0):
    """3,087 samples of 2 state variables (pendulum-like domain) and a smooth target."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-np.pi, np.pi, N_SAMPLES), rng.uniform(-30, 30, N_SAMPLES)])
    y = -(5 * X[:, 0] ** 2 + 0.01 * X[:, 1] ** 2) + np.cos(X[:, 0]) * 0.3
    return X, y


def run_once(X, fitness, iterations: int, seed: int, genes: int = 1):
    eng = SNGP(population_size=200, max_iterations=iterations, time_limit=None, random_state=seed, genes=genes)
    c0, w0 = time.process_time(), time.perf_counter()
    res = eng.run(X, fitness)
    return time.perf_counter() - w0, time.process_time() - c0, res


def instrumented(X, fitness, iterations: int, seed: int):
    """Replay of the same run with the NumPy kernels timed (the trajectory is identical)."""
    acc = {"kernel": 0.0, "fitness": 0.0, "calls": 0}
    perf = time.perf_counter
    orig_init = Population.__init__

    def init(self, *a, **k):
        orig_init(self, *a, **k)

        def wrap_k(f):
            def g(o, a, b):
                t = perf()
                f(o, a, b)
                acc["kernel"] += perf() - t
                acc["calls"] += 1

            return g

        self._tail_kernels = [wrap_k(f) for f in self._tail_kernels]
        fit = self._fitness_function

        def wf(rows):
            t = perf()
            r = fit(rows)
            acc["fitness"] += perf() - t
            acc["calls"] += 1
            return r

        self._fitness_function = wf

    Population.__init__ = init
    try:
        wall, cpu, res = run_once(X, fitness, iterations, seed)
    finally:
        Population.__init__ = orig_init
    # cost of the timing itself (two perf_counter calls and a wrapper call per timed call)
    t = perf()
    for _ in range(100000):
        perf()
        perf()
    overhead = (perf() - t) / 100000 * acc["calls"]
    return wall - overhead, acc, res


def part_a(runs: int, iterations: int, genes: int = 1):
    X, y = task()
    fitness = MSEFitness(y, linear_scaling=True)
    walls, cpus, evals = [], [], []
    for r in range(runs):
        wall, cpu, res = run_once(X, fitness, iterations, seed=r, genes=genes)
        walls.append(wall)
        cpus.append(cpu)
        evals.append(res.evaluations)
        print(f"  run {r}: wall {wall:6.2f} s  cpu {cpu:6.2f} s  node evaluations {res.evaluations:,}  "
              f"best MSE {res.best_fitness:.4g}")
    w, c = statistics.median(walls), statistics.median(cpus)
    ev = statistics.median(evals)
    if genes > 1:  # the kernel-share replay is for the engine of the paper only
        print(f"(a) {iterations} iterations, L = 200, {N_SAMPLES} samples, genes = {genes}: wall median {w:.2f} s, "
              f"CPU median {c:.2f} s (target <= 10 s CPU: {'PASS' if c <= 10 else 'FAIL'})")
        return dict(wall=w, cpu=c)
    total, acc, _ = instrumented(X, fitness, iterations, seed=0)
    share_k = acc["kernel"] / total
    share_f = acc["fitness"] / total
    print(f"(a) {iterations} iterations, L = 200, {N_SAMPLES} samples, 2 variables, MSE + linear scaling")
    print(f"    wall time   median {w:.2f} s  (runs: {', '.join(f'{v:.2f}' for v in walls)})  target <= 10 s: "
          f"{'PASS' if w <= 10 else 'FAIL'}")
    print(f"    CPU time    median {c:.2f} s")
    print(f"    node evaluations/s  {ev / w:,.0f} (wall), {ev / c:,.0f} (CPU); "
          f"{ev / iterations:.1f} re-evaluated nodes per iteration")
    print(f"    time in NumPy kernels: tail kernels {share_k:.0%}, batched fitness {share_f:.0%}, "
          f"together {share_k + share_f:.0%}; Python overhead (selection, bookkeeping, head scalars, "
          f"copies) {1 - share_k - share_f:.0%}")
    return dict(wall=w, cpu=c, evals_per_s=ev / w, share_kernels=share_k, share_fitness=share_f)


def part_b(budget: float, seeds: int):
    try:
        from nguyen import format_table, run_nguyen_comparison  # bench/nguyen.py
    except ImportError as exc:
        print(f"(b) skipped: bench/nguyen.py with run_nguyen_comparison(budget_seconds, seeds) is not "
              f"available ({exc})")
        return None
    print(f"(b) Nguyen-1..8, SNGPRegressor vs gplearn, {budget:g} s per fit, {seeds} seeds")
    out = run_nguyen_comparison(budget, list(range(seeds)))
    if out is not None:
        print(format_table(out))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--budget", type=float, default=10.0, help="seconds per fit in part (b)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--genes", type=int, default=1, help="part (a) with a multi-gene model (default 1: off)")
    ap.add_argument("--skip-nguyen", action="store_true")
    args = ap.parse_args(argv)
    part_a(args.runs, args.iterations, args.genes)
    if not args.skip_nguyen:
        part_b(args.budget, args.seeds)


if __name__ == "__main__":
    main()
