"""What tuning the constants of evolved proxies changes: fit on the training set and the closed loop.

Run:  python bench/constant_tuning.py RUN_DIR [RUN_DIR ...] [--rounds 250]

Each RUN_DIR is the output of a ``casadi-sngp reproduce`` run made without tuning (``models/pendulum``
for instance). For every proxy of the run the bench tunes the constants
(``casadi_sngp.sngp.constants.tune_constants``, as ``reproduce --tune-constants`` does after SNGP),
re-evaluates Raw / Hybrid / HybridGrid on the run's own evaluation and held-out states, and prints, per
run, the best proxy (chosen by HybridGrid average P_r on the evaluation set, as reproduce does) and the
median over proxies, untuned (as stored in results.json) against tuned.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _stored_runs import StoredRun, print_table

from casadi_sngp.experiment.evaluate import evaluate_policy
from casadi_sngp.policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from casadi_sngp.proxy.evolve import tune_proxy
from casadi_sngp.proxy.fitness import OrderClassFitness
from casadi_sngp.proxy.proxy import Proxy

METHODS = ("Raw", "Hybrid", "HybridGrid")


def _pr(record: dict, method: str) -> tuple[float, float]:
    m = record["methods"][method]
    return m["average_pr"], m["heldout"]["average_pr"]


def run(path: Path, rounds: int) -> list[str]:
    stored = StoredRun.load(path)
    results, cfg, plant, vf, ts = stored.results, stored.config, stored.plant, stored.value_function, stored.training_set
    if cfg.get("tune_constants"):
        raise SystemExit(f"{path}: this run already tuned its constants; give an untuned run")
    fitness = OrderClassFitness(ts)
    X, split, base = stored.states, stored.split, stored.baseline
    fine = action_grid(plant, cfg["grid_points"])
    tuned, seconds = [], []
    for record in results["proxies"]:
        proxy = Proxy.from_dict(record["expression_graph"])
        t0 = time.perf_counter()
        new, fitted, score = tune_proxy(proxy, ts, fitness, rounds=rounds, seed=record["seed"])
        seconds.append(time.perf_counter() - t0)
        policies = {
            "Raw": RawPolicy(plant, new),
            "Hybrid": HybridPolicy(plant, new, vf, ts.states, fitted),
            "HybridGrid": HybridPolicy(plant, new, vf, ts.states, fitted, actions=fine),
        }
        entry = {"coverage": float(fitted.mean()), "fitness": score, "methods": {}}
        for m, p in policies.items():
            pr = evaluate_policy(plant, p, X, base.returns).pr
            entry["methods"][m] = {"average_pr": float(pr[:split].mean()), "heldout": {"average_pr": float(pr[split:].mean())}}
        tuned.append(entry)
    rows = []
    label = stored.label
    for name, records in (("untuned", results["proxies"]), ("tuned", tuned)):
        best = int(np.argmax([_pr(r, "HybridGrid")[0] for r in records]))
        cells = [f"{records[best]['coverage']:.1%}", f"{np.median([r['coverage'] for r in records]):.1%}",
                 f"{np.median([r['fitness'] for r in records]):.3f}"]
        for m in METHODS:
            b, bh = _pr(records[best], m)
            med = np.median([_pr(r, m)[0] for r in records])
            medh = np.median([_pr(r, m)[1] for r in records])
            cells.append(f"{b:.1%} / {bh:.1%} ({med:.1%} / {medh:.1%})")
        cells.append(f"{np.median(seconds):.1f}" if name == "tuned" else "—")
        rows.append(f"| {label} | {name} | " + " | ".join(cells) + " |")
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="output directories of untuned reproduce runs")
    ap.add_argument("--rounds", type=int, default=250)
    args = ap.parse_args(argv)
    header = ["run", "constants", "best coverage", "median coverage", "median fitness", "Raw best (median), eval / held-out",
              "Hybrid best (median)", "HybridGrid best (median)", "tuning s / proxy"]
    print_table(header, args.runs, lambda path: run(path, args.rounds))

if __name__ == "__main__":
    main()
