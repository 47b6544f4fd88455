"""State-action proxies P(x, u), fitted on U or on HybridGrid's grid, against the paper's P(f(x, u)) (issue #11).

Run:  python bench/state_action.py [--plants magman] [--seeds 0 1 2 3] [--iterations 20000] [--jobs 1]
                                   [--kinds next-state sa:U:0 sa:3+5:0 sa:3+5:0.1 ...] [--training-only]

A kind is ``next-state`` or ``sa:<fit>:<λ>``: a state-action proxy fitted on ``U`` (the plant's own
actions), ``grid`` (every action of HybridGrid's grid) or ``[c<coarse>+]<top>+<others>`` (per training
state the ``top`` best grid actions by RHS and ``others`` random ones, with a coarse subgrid of ``coarse``
points per dimension in every state's sample: :func:`~casadi_sngp.proxy.training.sample_actions`,
``--fit-actions grid --fit-coarse C --fit-top T --fit-others O``),
with the input penalty λ‖u/span‖² in the fitting RHS. For every seed s one proxy of each kind
(``proxy_seed(s, 0)``) is evolved on the same V̂ and run as HybridGrid, RawGrid and Hybrid from the
training starts of seed s (``training_starts``) and, unless ``--training-only``, from its evaluation +
held-out starts (``evaluation_states``). The grid-fitted kind to report is CHOSEN ON THE TRAINING STARTS
ONLY: the state-action kind fitted on the grid (not on U) with the lowest median HybridGrid input TV whose
median HybridGrid return ratio there is within 5 % of the next-state proxies'. Figures are medians over
the seeds: return ratio vs the Baseline (Baseline's average return over the method's; > 100 % is better),
average and median P_r (per run, Baseline's return over the method's), input TV (Σ_k |Δu| per second,
summed over action dimensions, mean over runs), input switches per run, and coverage of the proxy's own
training set. Prints markdown tables for bench/README.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from casadi_sngp.experiment._parallel import run_tasks
from casadi_sngp.experiment.config import REPRODUCTION_SNGP, ReproduceConfig
from casadi_sngp.experiment.evaluate import performance_ratio
from casadi_sngp.experiment.reproduce import evaluation_states, training_starts
from casadi_sngp.experiment.simulate import simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from casadi_sngp.proxy.evolve import evolve_proxy, proxy_seed
from casadi_sngp.proxy.training import make_training_set
from casadi_sngp.value.fuzzy_v_iteration import fuzzy_v_iteration

DEFAULT_KINDS = ("next-state", "sa:U:0", "sa:c3+3+0:0", "sa:c3+3+0:0.1", "sa:c3+3+0:0.3")
#: HybridGrid (what the target is about), RawGrid (the proxy alone on the grid), Hybrid (over U)
METHODS = ("HybridGrid", "RawGrid", "Hybrid")
#: the issue's bound on the return loss against the next-state HybridGrid
RETURN_SLACK = 0.05
#: figures per method: return ratio, average P_r, median P_r, TV [1/s], switches
FIGURES = ("ratio", "avg P_r", "median P_r", "TV", "switches")


def parse_kind(spec: str) -> tuple[str, dict, float]:
    """``next-state`` → ("next_state", {}, 0); ``sa:<fit>:<λ>`` → ("state_action", ReproduceConfig's fit
    settings, λ), ``<fit>`` one of ``U``, ``grid``, ``<top>+<others>`` or ``c<coarse>+<top>+<others>``."""
    if spec == "next-state":
        return "next_state", {}, 0.0
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] != "sa":
        raise ValueError(f"a kind is 'next-state' or 'sa:<U|grid|[c<coarse>+]<top>+<others>>:<lambda>'; got {spec!r}")
    fit = parts[1]
    if fit == "U":
        return "state_action", {}, float(parts[2])
    opts = {"fit_actions": "grid"}
    if fit != "grid":
        counts = fit.split("+")
        if counts[0].startswith("c"):
            opts["fit_coarse"] = int(counts.pop(0)[1:])
        opts["fit_top"], opts["fit_others"] = (int(c) for c in counts)
    return "state_action", opts, float(parts[2])


def _training_set(plant, vf, kind: str, iterations: int):
    inputs, fit, lam = parse_kind(kind)
    cfg = ReproduceConfig.make(plant.name, iterations=iterations, **fit)
    return make_training_set(plant, vf, weighting=cfg.weighting, proxy_inputs=inputs, input_penalty=lam,
                             **cfg.fit_options(plant))


def _run(plant, vf, ts, seed: int, sngp, features, fine, starts: dict, baselines: dict) -> dict:
    """One proxy of one kind: evolve it, then every method's figures on every start set (a worker task)."""
    t0 = time.perf_counter()
    ev = evolve_proxy(ts, seed=proxy_seed(seed, 0), config=sngp, features=features)
    policies = {"RawGrid": RawPolicy(plant, ev.proxy, actions=fine),
                "HybridGrid": HybridPolicy(plant, ev.proxy, vf, ts.states, ev.fitted, actions=fine),
                "Hybrid": HybridPolicy(plant, ev.proxy, vf, ts.states, ev.fitted)}
    out = {"coverage": ev.coverage, "evolve_seconds": time.perf_counter() - t0}
    for where, X in starts.items():
        for m in METHODS:
            out[where, m] = figures(simulate(plant, policies[m], X), baselines[where])
    return out


def figures(traj, baseline_returns) -> np.ndarray:
    """:data:`FIGURES` of closed-loop runs against the Baseline's returns from the same starts."""
    pr = performance_ratio(baseline_returns, traj.returns)
    return np.array([np.mean(baseline_returns) / np.mean(traj.returns), np.mean(pr), np.median(pr),
                     traj.input_total_variation.sum(axis=1).mean(), traj.input_switches.mean()])


def choose(rows: dict, slack: float = RETURN_SLACK):
    """The grid-fitted state-action kind with the lowest median training HybridGrid TV among those whose
    median training HybridGrid return ratio is within ``slack`` of the next-state kind's (None if none)."""
    ref = rows["next-state"]["training", "HybridGrid"][0]
    ok = [k for k in rows if k != "next-state" and parse_kind(k)[1]
          and rows[k]["training", "HybridGrid"][0] >= (1 - slack) * ref]
    return min(ok, key=lambda k: rows[k]["training", "HybridGrid"][3]) if ok else None


def bench_plant(name: str, kinds, seeds, iterations: int, jobs: int, training_sims: int, sims: int,
                training_only: bool) -> str:
    plant = get_plant(name)
    cfg = ReproduceConfig.make(name, iterations=iterations)
    sngp = REPRODUCTION_SNGP.replace(max_iterations=iterations)
    vf = fuzzy_v_iteration(plant)
    fine = action_grid(plant, cfg.grid_points)
    baseline = BaselinePolicy(plant, vf)
    per_seed = {}
    for s in seeds:
        starts = {"training": training_starts(plant, training_sims, s)}
        if not training_only:
            starts["evaluation"] = np.vstack(evaluation_states(plant, sims, s))
        per_seed[s] = starts, {w: simulate(plant, baseline, X).returns for w, X in starts.items()}
    rows, seconds = {}, {}
    for kind in kinds:
        t0 = time.perf_counter()
        ts = _training_set(plant, vf, kind, iterations)
        runs = run_tasks(_run, [(plant, vf, ts, s, sngp, cfg.features, fine, *per_seed[s]) for s in seeds],
                         jobs=jobs, progress=False)
        rows[kind] = {key: np.median([r[key] for r in runs], axis=0) for key in runs[0]}
        rows[kind]["rows"] = ts.n_samples * ts.n_candidates
        seconds[kind] = time.perf_counter() - t0
        h = rows[kind]["training", "HybridGrid"]
        print(f"[{name}] {kind}: {seconds[kind]:.0f} s ({rows[kind]['evolve_seconds']:.0f} s to evolve one), "
              f"{rows[kind]['rows']} rows, coverage {rows[kind]['coverage']:.3f}; training HybridGrid ratio "
              f"{h[0]:.1%} TV {h[3]:.3g} switches {h[4]:.1f}", flush=True)
    chosen = choose(rows)
    lines = [f"**{name}** (seeds {', '.join(map(str, seeds))}, one proxy each, {iterations} iterations; "
             f"chosen on {training_sims} training starts per seed: {chosen or 'none within 5 % of next-state'})", ""]
    wheres = ["training"] + ([] if training_only else ["evaluation"])
    for where in wheres:
        for m in METHODS:
            lines += [f"{where} starts, {m}:", "",
                      "| kind | fit rows | coverage | return ratio | avg P_r | median P_r | TV [1/s] | switches |",
                      "|---|---|---|---|---|---|---|---|"]
            for kind, r in rows.items():
                f = r[where, m]
                mark = " (chosen)" if kind == chosen else ""
                lines.append(f"| {kind}{mark} | {r['rows']} | {r['coverage']:.1%} | {f[0]:.1%} | {f[1]:.3f} | "
                             f"{f[2]:.3f} | {f[3]:.3g} | {f[4]:.1f} |")
            lines.append("")
    for where in wheres:
        ns = rows["next-state"][where, "HybridGrid"]
        for kind in [k for k in rows if k != "next-state"]:
            sa = rows[kind][where, "HybridGrid"]
            cut, loss = 1 - sa[3] / ns[3], 1 - sa[0] / ns[0]
            met = cut >= 0.5 and loss <= RETURN_SLACK
            lines.append(f"- {where}: {kind} HybridGrid vs next-state HybridGrid: TV cut {cut:.1%}, return ratio "
                         f"{'loss' if loss >= 0 else 'gain'} {abs(loss):.1%} → target {'met' if met else 'missed'}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", nargs="+", default=["magman"])
    ap.add_argument("--kinds", nargs="+", default=list(DEFAULT_KINDS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    ap.add_argument("--iterations", type=int, default=20000)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--training-sims", type=int, default=100)
    ap.add_argument("--sims", type=int, default=50, help="per evaluation set (evaluation and held-out)")
    ap.add_argument("--training-only", action="store_true", help="no evaluation starts (for choosing settings)")
    args = ap.parse_args()
    if "next-state" not in args.kinds:
        ap.error("--kinds must include next-state (the reference)")
    for kind in args.kinds:
        parse_kind(kind)  # bad kinds fail before any work
    for name in args.plants:
        t0 = time.perf_counter()
        table = bench_plant(name, args.kinds, args.seeds, args.iterations, args.jobs, args.training_sims, args.sims,
                            args.training_only)
        print(f"\n{table}\n\n({name}: {time.perf_counter() - t0:.0f} s)\n", flush=True)


if __name__ == "__main__":
    main()
