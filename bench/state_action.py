"""State-action proxies P(x, u) and the fitting-only input penalty against the paper's P(f(x, u)) (issue #11).

Run:  python bench/state_action.py [--plants magman pendulum] [--proxies 4] [--iterations 20000] [--jobs 2]

For every plant (seed 0, the reproduction's settings otherwise): K proxies of each kind — next-state,
state-action with λ = 0, state-action with every candidate λ > 0 of the input penalty λ‖u/span‖² —
evolved on the same V̂, then HybridGrid and RawGrid from each. λ is chosen on the TRAINING stream of
starts only (``training_starts``): the candidate with the lowest median HybridGrid input TV whose median
HybridGrid return ratio there is within 5 % of the next-state proxies'. The evaluation stream
(evaluation + held-out sets, ``evaluation_states``) is only reported. Figures are medians over the K
proxies of: return ratio vs the Baseline (Baseline's average return over the method's; > 100 % is
better), input TV (Σ_k |Δu| per second, summed over action dimensions, averaged over runs), input
switches per run, and coverage of the proxy's own training set. Prints markdown tables for
bench/README.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from casadi_sngp.experiment._parallel import run_tasks
from casadi_sngp.experiment.config import REPRODUCTION_SNGP, ReproduceConfig
from casadi_sngp.experiment.reproduce import evaluation_states, training_starts
from casadi_sngp.experiment.simulate import simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from casadi_sngp.proxy.evolve import evolve_proxy, proxy_seed
from casadi_sngp.proxy.training import make_training_set
from casadi_sngp.value.fuzzy_v_iteration import fuzzy_v_iteration

#: candidate λ per plant: around the median gap between the two best RHS values at a training state
#: (magman ≈ 0.9, with a penalty of λ per magnet switched on; pendulum ≈ 4.7, penalty λ/4 at |u| = 2)
LAMBDAS = {"magman": (0.1, 0.3, 1.0), "pendulum": (1.0, 4.0)}
#: the grid methods the issue asks for, then the same policies over the plant's own (training) actions,
#: which tell a state-action proxy's fit apart from its extrapolation to grid actions it never saw
METHODS = ("HybridGrid", "RawGrid", "Hybrid", "Raw")
#: the issue's bound on the return loss against the next-state HybridGrid
RETURN_SLACK = 0.05


def _evolve(training_set, seed, sngp, features):
    return evolve_proxy(training_set, seed=seed, config=sngp, features=features)


def _summaries(plant, vf, training_set, evolved, fine, starts: dict, baselines: dict) -> dict:
    """Per start set and method: return ratio, TV and switches of one proxy (runs on a worker)."""
    policies = {"RawGrid": RawPolicy(plant, evolved.proxy, actions=fine),
                "HybridGrid": HybridPolicy(plant, evolved.proxy, vf, training_set.states, evolved.fitted, actions=fine),
                "Raw": RawPolicy(plant, evolved.proxy),
                "Hybrid": HybridPolicy(plant, evolved.proxy, vf, training_set.states, evolved.fitted)}
    out = {}
    for where, X in starts.items():
        for m in METHODS:
            traj = simulate(plant, policies[m], X)
            out[where, m] = (float(np.mean(baselines[where]) / np.mean(traj.returns)),
                             float(traj.input_total_variation.sum(axis=1).mean()),
                             float(traj.input_switches.mean()))
    return out


def bench_plant(name: str, proxies: int, iterations: int, jobs: int, lambdas, training_sims: int, sims: int) -> str:
    plant = get_plant(name)
    cfg = ReproduceConfig.make(name, proxies=proxies, iterations=iterations)
    sngp = REPRODUCTION_SNGP.replace(max_iterations=iterations)
    vf = fuzzy_v_iteration(plant)
    fine = action_grid(plant, cfg.grid_points)
    X_eval, X_held = evaluation_states(plant, sims, cfg.seed)
    starts = {"training": training_starts(plant, training_sims, cfg.seed), "evaluation": np.vstack([X_eval, X_held])}
    baseline = BaselinePolicy(plant, vf)
    baselines = {where: simulate(plant, baseline, X).returns for where, X in starts.items()}
    seeds = [proxy_seed(cfg.seed, k) for k in range(proxies)]
    kinds = [("next-state", "next_state", 0.0), ("state-action", "state_action", 0.0)]
    kinds += [(f"state-action λ={lam:g}", "state_action", lam) for lam in lambdas]
    rows = {}
    for label, inputs, lam in kinds:
        t0 = time.perf_counter()
        ts = make_training_set(plant, vf, weighting=cfg.weighting, proxy_inputs=inputs, input_penalty=lam)
        evolved = run_tasks(_evolve, [(ts, s, sngp, cfg.features) for s in seeds], jobs=jobs, progress=False)
        sums = run_tasks(_summaries, [(plant, vf, ts, ev, fine, starts, baselines) for ev in evolved], jobs=jobs, progress=False)
        med = {key: np.median([s[key] for s in sums], axis=0) for key in sums[0]}
        rows[label] = {"lambda": lam, "coverage": float(np.median([ev.coverage for ev in evolved])), "median": med,
                       "seconds": time.perf_counter() - t0}
        print(f"[{name}] {label}: {rows[label]['seconds']:.0f} s, coverage {rows[label]['coverage']:.3f}", flush=True)

    # λ chosen on the training stream only
    ref = rows["next-state"]["median"]["training", "HybridGrid"]
    ok = [lab for lab, r in rows.items() if r["lambda"] > 0
          and r["median"]["training", "HybridGrid"][0] >= (1 - RETURN_SLACK) * ref[0]]
    chosen = min(ok, key=lambda lab: rows[lab]["median"]["training", "HybridGrid"][1]) if ok else None

    lines = [f"**{name}** (K = {proxies}, {iterations} iterations, seed 0; λ chosen on {training_sims} training "
             f"starts: {chosen or 'none within 5 % of next-state'}; figures on the {2 * sims} evaluation + held-out starts)", "",
             "| proxy | coverage | HybridGrid return ratio | HybridGrid TV [1/s] | HybridGrid switches | "
             "RawGrid return ratio | RawGrid TV [1/s] | RawGrid switches | training-stream HybridGrid ratio / TV |",
             "|---|---|---|---|---|---|---|---|---|"]
    for lab, r in rows.items():
        m = r["median"]
        h, g, t = m["evaluation", "HybridGrid"], m["evaluation", "RawGrid"], m["training", "HybridGrid"]
        mark = " (chosen)" if lab == chosen else ""
        lines.append(f"| {lab}{mark} | {r['coverage']:.1%} | {h[0]:.1%} | {h[1]:.3g} | {h[2]:.1f} | {g[0]:.1%} | "
                     f"{g[1]:.3g} | {g[2]:.1f} | {t[0]:.1%} / {t[1]:.3g} |")
    lines += ["", "Same proxies over the plant's own actions (those of the training set):", "",
              "| proxy | Hybrid return ratio | Hybrid TV [1/s] | Hybrid switches | Raw return ratio | Raw TV [1/s] | Raw switches |",
              "|---|---|---|---|---|---|---|"]
    for lab, r in rows.items():
        h, g = r["median"]["evaluation", "Hybrid"], r["median"]["evaluation", "Raw"]
        lines.append(f"| {lab} | {h[0]:.1%} | {h[1]:.3g} | {h[2]:.1f} | {g[0]:.1%} | {g[1]:.3g} | {g[2]:.1f} |")
    ns = rows["next-state"]["median"]["evaluation", "HybridGrid"]
    for lab in [k for k in rows if k.startswith("state-action")]:
        sa = rows[lab]["median"]["evaluation", "HybridGrid"]
        cut = 1 - sa[1] / ns[1] if ns[1] > 0 else float("nan")
        loss = 1 - sa[0] / ns[0]
        met = cut >= 0.5 and loss <= RETURN_SLACK
        lines.append(f"\n{lab} HybridGrid vs next-state HybridGrid: TV cut {cut:.1%}, return ratio "
                     f"{'loss' if loss >= 0 else 'gain'} {abs(loss):.1%} → target {'met' if met else 'missed'}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", nargs="+", default=["magman"])
    ap.add_argument("--proxies", type=int, default=4)
    ap.add_argument("--iterations", type=int, default=20000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--training-sims", type=int, default=100)
    ap.add_argument("--sims", type=int, default=50, help="per evaluation set (evaluation and held-out)")
    args = ap.parse_args()
    for name in args.plants:
        t0 = time.perf_counter()
        table = bench_plant(name, args.proxies, args.iterations, args.jobs, LAMBDAS.get(name, (0.3, 1.0)),
                            args.training_sims, args.sims)
        print(f"\n{table}\n\n({name}: {time.perf_counter() - t0:.0f} s)\n", flush=True)


if __name__ == "__main__":
    main()
