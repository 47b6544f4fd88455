"""How far HybridGrid can go with ANY next-state proxy (issue #10): oracle proxies, training starts only.

Run:  python bench/hybrid_bound.py [--plants pendulum,magman] [--grids 81,161] [--starts 30]
                                   [--runs models] [--ceiling] [--seed 0] [--jobs N]

HybridGrid (SPEC §6) uses the proxy where the nearest Table II training state is *fitted* (the proxy's
best action there is RHS's best), and the argmax of RHS of the Table II V̂ over the action grid
elsewhere. So a proxy that knows V better than the Table II V̂ is trusted only where it agrees with
it. This bench measures the consequence with proxies that need no search:

- ``reward``, ``goal distance``: the trivial proxies of every run's ablations;
- ``RHS of a G×G V̂``: P(x') = r(x') + γ V̂_G(x') of a finer fuzzy V-iteration (policy iteration), the
  best next-state proxy that V-iteration on that grid can give — an upper reference for anything a
  proxy fitted to it could reach;
- ``--runs DIR``: the best evolved proxy of the run ``DIR/<plant>`` (``best_proxy.json``, e.g. the shipped
  ``models/``), for comparison.

Each is evaluated with Raw, RawGrid and HybridGrid (the Table II V̂ as fallback, its training states
and the proxy's fitted flags on them) on the training stream ``[seed, 1_000_003]`` and a check stream
``[seed, 1_000_004]``; the evaluation streams ``…001``/``…002`` are never simulated. Return ratio =
Baseline average return / method average return (> 100 % is better). With ``--ceiling`` the
optimal-control ceiling of those starts (direct multiple shooting, started from the Baseline's runs
and the RawGrid and HybridGrid runs of the proxy whose RawGrid returns best there) is added, and every method's share of its gain in average return over
the Baseline: the measure of #10's magman target.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from casadi_sngp.experiment.optimal_control import optimal_control
from casadi_sngp.experiment.simulate import sample_initial_states, simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from casadi_sngp.proxy import make_training_set
from casadi_sngp.proxy.fitness import fitted_flags
from casadi_sngp.proxy.proxy import Proxy
from casadi_sngp.proxy.trivial import goal_distance_proxy, reward_proxy
from casadi_sngp.value import fuzzy_v_iteration

STREAMS = {"train": 1_000_003, "check": 1_000_004}
METHODS = ("Raw", "RawGrid", "HybridGrid")


@dataclass(frozen=True)
class ValueRHSProxy:
    """P(x') = RHS of a value function: scores like a proxy (policies call ``scores``/``check_plant``)."""

    value_function: object
    inputs: str = "next_state"

    def check_plant(self, plant) -> None:
        self.value_function.check_plant(plant)

    def scores(self, plant, X, actions, next_states=None):
        return self.value_function.rhs(plant, X, actions, next_states)


def _evaluate(plant, vf, ts, proxy, starts, grid):
    fitted = fitted_flags(ts.proxy_scores(proxy), ts.best)
    policies = {"Raw": RawPolicy(plant, proxy), "RawGrid": RawPolicy(plant, proxy, actions=grid),
                "HybridGrid": HybridPolicy(plant, proxy, vf, ts.states, fitted, actions=grid)}
    runs = {s: {m: simulate(plant, p, X) for m, p in policies.items()} for s, X in starts.items()}
    return float(fitted.mean()), runs


def run_plant(name: str, args) -> None:
    plant = get_plant(name)
    vf = fuzzy_v_iteration(plant)
    ts = make_training_set(plant, vf, weighting="inverse")
    grid = action_grid(plant, 11)
    starts = {s: sample_initial_states(plant, args.starts, seed=[args.seed, k]) for s, k in STREAMS.items()}
    base = {s: simulate(plant, BaselinePolicy(plant, vf), X) for s, X in starts.items()}
    proxies = [("reward", reward_proxy(plant)), ("goal distance", goal_distance_proxy(plant))]
    if args.runs:
        proxies.append((f"evolved ({args.runs}/{name})", Proxy.load(f"{args.runs}/{name}/best_proxy.json")))
    for g in args.grids:
        t0 = time.perf_counter()
        proxies.append((f"RHS of {g}×{g} V̂", ValueRHSProxy(fuzzy_v_iteration(plant, grid=(g,) * plant.n_states, method="policy"))))
        print(f"[{name}] V-iteration {g}×{g}: {time.perf_counter() - t0:.1f} s", flush=True)
    rows = [(label, *_evaluate(plant, vf, ts, p, starts, grid)) for label, p in proxies]
    ceiling = {}
    if args.ceiling:
        for s, X in starts.items():
            # IPOPT starts from every guess in turn: the Baseline's runs and the best-returning row's
            best = max(rows, key=lambda row: float(row[2][s]["RawGrid"].returns.mean()))[2][s]
            guesses = [base[s], best["RawGrid"], best["HybridGrid"]]
            t0 = time.perf_counter()
            ceiling[s] = float(optimal_control(plant, X, guesses, jobs=args.jobs).returns.mean())
            print(f"[{name}] ceiling on the {s} starts: {time.perf_counter() - t0:.0f} s", flush=True)
    b = {s: float(t.returns.mean()) for s, t in base.items()}
    print(f"\n**{name}**, {args.starts} starts per stream, Baseline average return train / check: "
          f"{b['train']:.2f} / {b['check']:.2f}" + (f"; ceiling {ceiling['train']:.2f} / {ceiling['check']:.2f} "
                                                     f"({100 * b['train'] / ceiling['train']:.1f} % / {100 * b['check'] / ceiling['check']:.1f} %)"
                                                     if ceiling else "") + "\n")
    cols = " | ".join(f"{m} train / check" for m in METHODS)
    share = " | HybridGrid share of the ceiling's gain, train / check" if ceiling else ""
    print(f"| proxy | coverage (Table II) | {cols}{share} |")
    print("|---" * (2 + len(METHODS) + bool(ceiling)) + "|")
    for label, cov, runs in rows:
        cells = [" / ".join(f"{100 * b[s] / float(runs[s][m].returns.mean()):.1f} %" for s in STREAMS) for m in METHODS]
        if ceiling:
            cells.append(" / ".join(f"{100 * (float(runs[s]['HybridGrid'].returns.mean()) - b[s]) / (ceiling[s] - b[s]):.0f} %"
                                    for s in STREAMS))
        print(f"| {label} | {100 * cov:.1f} % | " + " | ".join(cells) + " |", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", default="pendulum,magman")
    ap.add_argument("--grids", default="81,161", type=lambda s: [int(g) for g in s.split(",") if g])
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", default=None, help="a folder of run directories, one per plant (e.g. models): their best proxies are added")
    ap.add_argument("--ceiling", action="store_true", help="add the optimal-control ceiling of the starts (minutes)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes for the ceiling (default: one per core)")
    args = ap.parse_args(argv)
    for name in args.plants.split(","):
        run_plant(name, args)


if __name__ == "__main__":
    main()
