"""Choosing the proxy *within* an SNGP run by closed-loop return (issue #10, lever c), on TRAINING data only.

Run:  python bench/candidate_selection.py [--plants pendulum,magman] [--proxies 6] [--iterations 20000]
                                          [--candidates 16] [--seeds 0] [--jobs 2]

SNGP's final population holds hundreds of candidate expressions (every function node is one). The run
reports the node of lowest order-class fitness; this bench asks whether the node with the best
closed-loop return does better as a standalone controller. Per proxy seed ``proxy_seed(seed, k)``
(reproduce's SNGP settings: ``max_iterations=N, head_fraction=0``, affine features, weighting "inverse"):

- ``fit``: the run's best node by fitness (what ``evolve_proxy`` returns);
- ``closed-loop``: of the ``--candidates`` distinct nodes of lowest fitness (the best one included), the
  one whose RawGrid (11 actions per dimension) has the best average return on the training starts.

Streams: training starts ``[seed, 1_000_003]`` (30 states: the choice), check starts ``[seed, 1_000_004]``
(30 states: only to see whether the choice carries over). The evaluation streams ``[seed, 1_000_001]``
and ``[seed, 1_000_002]`` are never touched. Return ratio = Baseline average return / method average
return (> 100 % is better). Prints a markdown table; every number goes to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from casadi_sngp.experiment.simulate import sample_initial_states, simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from casadi_sngp.proxy import make_training_set
from casadi_sngp.proxy.evolve import proxy_seed, search_features
from casadi_sngp.proxy.fitness import OrderClassFitness, fitted_flags
from casadi_sngp.proxy.proxy import Proxy
from casadi_sngp.sngp.config import SNGPConfig
from casadi_sngp.sngp.engine import SNGP
from casadi_sngp.value import fuzzy_v_iteration

TRAIN_STREAM = 1_000_003
CHECK_STREAM = 1_000_004
N_STARTS = 30
GRID_POINTS = 11
POLICIES = ("Raw", "RawGrid", "HybridGrid")


def candidates_of_run(ts, seed: int, iterations: int, count: int) -> tuple[list[Proxy], list[float]]:
    """The ``count`` distinct population nodes of lowest fitness after one SNGP run (as evolve_proxy runs
    it), best first, as proxies of the physical inputs, with their fitness."""
    feats = search_features(ts.plant, "affine", ts.proxy_inputs)
    Z = np.column_stack([f.evaluate(ts.inputs()) for _, f in feats])
    engine = SNGP(SNGPConfig(max_iterations=iterations, head_fraction=0.0, time_limit=300), random_state=seed)
    result = engine.run(Z, OrderClassFitness(ts), variable_names=[n for n, _ in feats])
    pop = result.population
    proxies, scores, seen = [], [], set()
    best = result.best_expression.compose([f for _, f in feats])
    for i in [None, *np.argsort(pop.fitness, kind="stable")]:
        if len(proxies) >= count:
            break
        if i is not None and not np.isfinite(pop.fitness[i]):
            break
        expr = best if i is None else pop.expression_of(int(i)).compose([f for _, f in feats])
        text = str(expr)
        if text in seen:
            continue
        seen.add(text)
        proxies.append(Proxy(expr, inputs=ts.proxy_inputs))
        scores.append(float(result.best_fitness) if i is None else float(pop.fitness[i]))
    return proxies, scores


def run_proxy(plant, vf, ts, seed, iterations, count, X_by_stream, base_returns):
    t0 = time.perf_counter()
    proxies, scores = candidates_of_run(ts, seed, iterations, count)
    grid = action_grid(plant, GRID_POINTS)
    train = [float(simulate(plant, RawPolicy(plant, p, actions=grid), X_by_stream["train"]).returns.mean()) for p in proxies]
    chosen = {"fit": 0, "closed-loop": int(np.argmax(train))}
    out = {"seed": int(seed), "candidates": len(proxies), "train_rawgrid_returns": train, "fitness": scores, "chosen": chosen}
    for rule, j in chosen.items():
        p = proxies[j]
        fitted = fitted_flags(ts.proxy_scores(p), ts.best)
        policies = {"Raw": RawPolicy(plant, p), "RawGrid": RawPolicy(plant, p, actions=grid),
                    "HybridGrid": HybridPolicy(plant, p, vf, ts.states, fitted, actions=grid)}
        out[rule] = {"expression": str(p.expression), "coverage": float(fitted.mean()), "ratio": {}}
        for stream, X0 in X_by_stream.items():
            out[rule]["ratio"][stream] = {m: base_returns[stream] / float(simulate(plant, pol, X0).returns.mean())
                                          for m, pol in policies.items()}
    out["seconds"] = time.perf_counter() - t0
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", default="pendulum,magman")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--proxies", type=int, default=6)
    ap.add_argument("--iterations", type=int, default=20000)
    ap.add_argument("--candidates", type=int, default=16)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="/tmp/candidate_selection.json")
    args = ap.parse_args(argv)
    results: dict = {"settings": vars(args), "cpu_count": os.cpu_count(), "runs": {}}
    pct = lambda v: f"{100 * v:.1f}%"  # noqa: E731
    print("| plant | seed | rule | starts | Raw med | RawGrid med | HybridGrid med | coverage med |\n|---|---|---|---|---|---|---|---|", flush=True)
    for seed in (int(s) for s in args.seeds.split(",")):
        for name in args.plants.split(","):
            plant = get_plant(name)
            vf = fuzzy_v_iteration(plant)
            ts = make_training_set(plant, vf, weighting="inverse")
            X_by_stream = {s: sample_initial_states(plant, N_STARTS, seed=[seed, tag]) for s, tag in (("train", TRAIN_STREAM), ("check", CHECK_STREAM))}
            base = {s: float(simulate(plant, BaselinePolicy(plant, vf), X).returns.mean()) for s, X in X_by_stream.items()}
            tasks = [(plant, vf, ts, proxy_seed(seed, k), args.iterations, args.candidates, X_by_stream, base) for k in range(args.proxies)]
            if args.jobs > 1:
                from joblib import Parallel, delayed

                recs = Parallel(n_jobs=min(args.jobs, len(tasks)))(delayed(run_proxy)(*t) for t in tasks)
            else:
                recs = [run_proxy(*t) for t in tasks]
            results["runs"][f"{name}/{seed}"] = {"baseline_returns": base, "proxies": recs}
            for rule in ("fit", "closed-loop"):
                for stream in ("train", "check"):
                    med = {m: float(np.median([r[rule]["ratio"][stream][m] for r in recs])) for m in POLICIES}
                    cov = float(np.median([r[rule]["coverage"] for r in recs]))
                    print(f"| {name} | {seed} | {rule} | {stream} | " + " | ".join(pct(med[m]) for m in POLICIES) + f" | {pct(cov)} |", flush=True)
            with open(args.out, "w") as fh:
                json.dump(results, fh, indent=1)
    print(f"results in {args.out}")


if __name__ == "__main__":
    main()
