"""Multi-gene proxies against the current engine at equal time, on training data (issue 14 item 3).

Usage::

    PYTHONPATH=. python bench/multigene_proxies.py [--seconds 10] [--proxies 4] [--runs models/pendulum,...]

For every stored run (``casadi-sngp reproduce`` output: its plant, V̂, training set and evaluation
states are rebuilt from its results.json, as in the other proxy benches) and proxy seeds
``proxy_seed(0, k)``:

* **current**: :func:`~casadi_sngp.proxy.evolve_proxy` with the run's SNGP settings, ``time_limit`` =
  the budget (iterations unbounded): the best node under the order-class fitness;
* **multi-gene**: SNGP with ``genes=8`` on the same search features, fitted by least squares to a
  ranking surrogate — the RHS values r + γ V̂(f(x, u)) of the training set, whose order the proxy must
  reproduce — for the same time; then kept only if it orders the actions better than the search's best
  single node: among the final population's nodes (each linearly a candidate proxy) and the multi-gene
  model, the one with the lowest order-class fitness is the proxy.

Reported per run: median training coverage and order-class fitness, and the closed loop on the run's
evaluation states (median over proxies of the median P_r of Raw and HybridGrid; P_r > 1 beats the
Baseline), and how often the multi-gene model itself was kept. The proxy defaults are not changed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from _stored_runs import StoredRun  # noqa: E402

from casadi_sngp.experiment.evaluate import evaluate_policy  # noqa: E402
from casadi_sngp.policy.proxy_policies import hybrid_grid_policy, raw_policy  # noqa: E402
from casadi_sngp.proxy import Proxy  # noqa: E402
from casadi_sngp.proxy.evolve import evolve_proxy, proxy_seed, search_features  # noqa: E402
from casadi_sngp.proxy.fitness import OrderClassFitness, fitted_flags  # noqa: E402
from casadi_sngp.sngp import SNGP, MSEFitness, SNGPConfig  # noqa: E402

GENES = 8


def value_search(ts, config: SNGPConfig, seed: int, features: str = "affine", genes: int = GENES):
    """SNGP fitted by least squares to the training set's RHS values (action-major, as the proxy's
    inputs); returns the engine's result, the search features and their values Z."""
    feats = search_features(ts.plant, features, ts.proxy_inputs)
    Z = np.column_stack([f.evaluate(ts.inputs()) for _, f in feats])
    target = ts.rhs.T.reshape(-1)
    fitness = MSEFitness(target, linear_scaling=genes == 1)
    result = SNGP(config.replace(genes=genes), random_state=seed).run(
        Z, fitness, variable_names=[name for name, _ in feats])
    return result, feats, Z


def order_gate(ts, result, Z):
    """The multi-gene model if it orders the actions better (lower order-class fitness) than every
    single node of the final population, else the best such node; and whether the model was kept."""
    fitness = OrderClassFitness(ts)
    pop = result.population
    node_fitness = fitness(pop.outputs)
    best_node = int(np.argmin(node_fitness))
    model_fitness = float(fitness(result.best_expression.evaluate(Z)[None, :])[0])
    kept = model_fitness < node_fitness[best_node]
    return (result.best_expression if kept else pop.expression_of(best_node)), bool(kept)


def as_proxy(ts, shape, feats, seed: int) -> Proxy:
    """``shape`` (an expression of the search features) composed back to the proxy's physical inputs."""
    return Proxy(shape.compose([f for _, f in feats]), inputs=ts.proxy_inputs, info={"seed": int(seed)})


def multigene_proxy(run: StoredRun, config: SNGPConfig, seed: int):
    """The multi-gene proxy of one seed, whether the multi-gene model itself was kept, the iterations."""
    ts = run.training_set
    result, feats, Z = value_search(ts, config, seed, run.config.get("features", "affine"))
    shape, kept = order_gate(ts, result, Z)
    return as_proxy(ts, shape, feats, seed), kept, int(result.iterations)


def closed_loop(run: StoredRun, proxy) -> tuple[float, float]:
    ts = run.training_set
    X0 = run.states[: run.split]
    base = run.baseline.returns[: run.split]
    fitted = fitted_flags(ts.proxy_scores(proxy), ts.best)
    points = run.config.get("grid_points", 11)
    raw = evaluate_policy(run.plant, raw_policy(run.plant, proxy), X0, base)
    grid = evaluate_policy(run.plant, hybrid_grid_policy(run.plant, proxy, run.value_function, ts.states, fitted,
                                                         points=points), X0, base)
    return float(np.median(raw.pr)), float(np.median(grid.pr))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="wall-clock budget per proxy (default 10)")
    ap.add_argument("--proxies", type=int, default=4)
    ap.add_argument("--runs", default="models/pendulum,models/magman")
    args = ap.parse_args(argv)
    print(f"{args.seconds:g} s per proxy, {args.proxies} proxies per run; load average {os.getloadavg()[0]:.1f}")
    print("| run | engine | median coverage | median fitness | median over proxies of median P_r Raw "
          "| … HybridGrid | multi-gene model kept | median iterations |")
    print("|---|---|---|---|---|---|---|---|")
    for path in args.runs.split(","):
        run = StoredRun.load(ROOT / path)
        config = SNGPConfig.from_dict(run.config["sngp"]).replace(max_iterations=10**12, time_limit=args.seconds)
        ts = run.training_set
        fitness = OrderClassFitness(ts)
        rows = {"current": [], "multi-gene": []}
        for k in range(args.proxies):
            seed = proxy_seed(run.config["seed"], k)
            t0 = time.perf_counter()
            current = evolve_proxy(ts, seed=seed, config=config, features=run.config.get("features", "affine"))
            rows["current"].append((current.proxy, None, current.iterations, time.perf_counter() - t0))
            t0 = time.perf_counter()
            proxy, kept, iterations = multigene_proxy(run, config, seed)
            rows["multi-gene"].append((proxy, kept, iterations, time.perf_counter() - t0))
        for engine, items in rows.items():
            cov, fit, raw, grid = [], [], [], []
            for proxy, _, _, _ in items:
                P = ts.proxy_scores(proxy)
                cov.append(float(fitted_flags(P, ts.best).mean()))
                fit.append(float(fitness(P.T.reshape(1, -1))[0]))
                r, g = closed_loop(run, proxy)
                raw.append(r)
                grid.append(g)
            kept = sum(bool(k) for _, k, _, _ in items) if engine == "multi-gene" else "—"
            its = statistics.median(i for _, _, i, _ in items)
            print(f"| {run.label} | {engine} | {statistics.median(cov):.1%} | {statistics.median(fit):.4f} | "
                  f"{statistics.median(raw):.1%} | {statistics.median(grid):.1%} | {kept} | {its} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
