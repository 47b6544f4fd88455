"""How much room there is above the Baseline: a finer value function with a finer action grid.

Run:  python bench/policy_ceiling.py [--grid 81] [--points 11] [--benchmarks pendulum,magman]

For each benchmark: the Baseline of SPEC §6 (Table II grid, the plant's action set U) against the same
argmax-RHS policy on a finer V-iteration grid (``--grid`` points per state dimension, policy iteration)
and a finer action set (``--points`` per action dimension, as HybridGrid uses), both on the reproduce
run's evaluation and held-out initial states (seed 0). A policy that only approximates V̂ better and
acts on a finer grid shows roughly how far above 100 % a P_r can go for these plants and horizons.
No proxy enters it.

With ``--optimal-control`` it adds the optimal-control ceiling (SPEC §8): direct multiple shooting over
the evaluation horizon (casadi_sngp.experiment.optimal_control), started from the Baseline's and the
best row's closed-loop trajectories and keeping the best — a lower bound on the true optimum that no
policy can beat by much.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from casadi_sngp.experiment.evaluate import MethodEvaluation, evaluate_policy, performance_ratio
from casadi_sngp.experiment.optimal_control import optimal_control
from casadi_sngp.experiment.reproduce import evaluation_states
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import action_grid
from casadi_sngp.value import fuzzy_v_iteration


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", type=int, default=81, help="points per state dimension of the fine V-iteration")
    ap.add_argument("--points", type=int, default=11, help="points per action dimension of the fine action set")
    ap.add_argument("--sims", type=int, default=50)
    ap.add_argument("--benchmarks", default="pendulum,magman")
    ap.add_argument("--optimal-control", action="store_true", help="add the multiple-shooting ceiling (minutes)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes for the ceiling (default: one per core)")
    args = ap.parse_args(argv)
    print("| benchmark | policy | V-iteration grid | actions | average return (eval / held-out) | average P_r | median P_r |")
    print("|---|---|---|---|---|---|---|")
    for name in args.benchmarks.split(","):
        plant = get_plant(name)
        X = np.vstack(evaluation_states(plant, args.sims, 0))
        vf = fuzzy_v_iteration(plant)
        base = evaluate_policy(plant, BaselinePolicy(plant, vf), X, keep=True)
        fine_actions = action_grid(plant, args.points)
        t0 = time.perf_counter()
        vf_fine = fuzzy_v_iteration(plant, grid=(args.grid,) * plant.n_states, method="policy")
        def grid_of(v):
            return "×".join(map(str, v.grid.counts))

        rows = [("Baseline", grid_of(vf), len(plant.actions), base)]
        for label, v, acts in (("fine V̂", vf_fine, plant.actions), ("fine actions", vf, fine_actions),
                               ("fine V̂ + fine actions", vf_fine, fine_actions)):
            rows.append((label, grid_of(v), len(acts), evaluate_policy(plant, BaselinePolicy(plant, v, acts), X, base.returns, keep=True)))
        if args.optimal_control:
            t1 = time.perf_counter()
            guesses = [base.trajectories, max(rows, key=lambda row: row[3].average_return)[3].trajectories]
            oc = optimal_control(plant, X, guesses, jobs=args.jobs, progress=True)
            ev = MethodEvaluation(returns=oc.returns, pr=performance_ratio(base.returns, oc.returns))
            rows.append(("optimal control", "—", "continuous", ev))
            print(f"<!-- {name}: optimal control {time.perf_counter() - t1:.0f} s; improved on both guesses in "
                  f"{np.mean(oc.start >= 0):.0%} of the runs, IPOPT converged there in {np.mean(oc.converged[oc.start >= 0]):.0%} -->")
        s = args.sims
        for label, grid, n_acts, ev in rows:
            r, pr = ev.returns, ev.pr
            print(f"| {name} | {label} | {grid} | {n_acts} | "
                  f"{r[:s].mean():.1f} / {r[s:].mean():.1f} | {pr[:s].mean():.1%} / {pr[s:].mean():.1%} | "
                  f"{np.median(pr[:s]):.1%} / {np.median(pr[s:]):.1%} |", flush=True)
        print(f"<!-- {name}: fine V-iteration + evaluation {time.perf_counter() - t0:.0f} s, converged={vf_fine.converged} -->")


if __name__ == "__main__":
    main()
