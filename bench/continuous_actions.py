"""Continuous actions (SPEC §8) against HybridGrid: closed loop and cost, on the proxies of stored runs.

Run:  python bench/continuous_actions.py RUN_DIR [RUN_DIR ...] [--iterations 20]

For every proxy of each ``casadi-sngp reproduce`` output directory (``models/pendulum`` for instance),
HybridGrid (the run's own numbers, from results.json) against HybridGrid followed by a gradient climb
of P(f(x, u)) inside the action box where the proxy decides
(``casadi_sngp.policy.continuous.hybrid_continuous_policy``), on the run's evaluation and held-out
states. Prints the best proxy (by HybridGrid average P_r, as reproduce chooses) and the median over
proxies, and the wall time of one closed-loop evaluation (100 runs) of each policy, measured in the same
process, one after the other.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _stored_runs import StoredRun, print_table

from casadi_sngp.experiment.evaluate import evaluate_policy
from casadi_sngp.policy.continuous import hybrid_continuous_policy
from casadi_sngp.proxy.fitness import fitted_flags
from casadi_sngp.proxy.proxy import Proxy


def run(path: Path, iterations: int) -> list[str]:
    stored = StoredRun.load(path)
    results, cfg, plant, vf, ts = stored.results, stored.config, stored.plant, stored.value_function, stored.training_set
    X, split, base = stored.states, stored.split, stored.baseline
    grid, cont, seconds = [], [], {"HybridGrid": [], "continuous": []}
    for record in results["proxies"]:
        proxy = Proxy.from_dict(record["expression_graph"])
        fitted = fitted_flags(ts.proxy_scores(proxy), ts.best)
        policy = hybrid_continuous_policy(plant, proxy, vf, ts.states, fitted, points=cfg["grid_points"], iterations=iterations)
        t0 = time.perf_counter()
        e_grid = evaluate_policy(plant, policy.start, X, base.returns)
        seconds["HybridGrid"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        e_cont = evaluate_policy(plant, policy, X, base.returns)
        seconds["continuous"].append(time.perf_counter() - t0)
        kept = np.asarray(record["methods"]["HybridGrid"]["returns"] + record["methods"]["HybridGrid"]["heldout"]["returns"])
        if not np.allclose(e_grid.returns, kept, rtol=1e-9, atol=1e-9):
            raise SystemExit(f"{path}: HybridGrid does not reproduce the stored returns (worst {np.abs(e_grid.returns - kept).max():.3g})")
        grid.append((e_grid.pr[:split].mean(), e_grid.pr[split:].mean()))
        cont.append((e_cont.pr[:split].mean(), e_cont.pr[split:].mean()))
    grid, cont = np.array(grid), np.array(cont)
    best = int(np.argmax(grid[:, 0]))
    label = stored.label
    rows = []
    for name, pr in (("HybridGrid", grid), ("HybridGrid + continuous climb", cont)):
        med = np.median(pr, axis=0)
        key = "HybridGrid" if name == "HybridGrid" else "continuous"
        rows.append(f"| {label} | {name} | {pr[best, 0]:.1%} / {pr[best, 1]:.1%} | {med[0]:.1%} / {med[1]:.1%} | "
                    f"{np.median(seconds[key]):.2f} |")
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="output directories of reproduce runs")
    ap.add_argument("--iterations", type=int, default=20, help="gradient steps per decision")
    args = ap.parse_args(argv)
    header = ["run", "policy", "average P_r, best proxy (eval / held-out)", "median over proxies", "s per 100 runs"]
    print_table(header, args.runs, lambda path: run(path, args.iterations))

if __name__ == "__main__":
    main()
