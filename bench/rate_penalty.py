"""The run-time input-rate penalty λ‖(u − u_prev)/span‖² (issue #11): next-state and state-action proxies.

Run:  python bench/rate_penalty.py [--plants magman pendulum] [--seeds 0 1 2 3] [--iterations 5000]
                                   [--kinds next-state sa:c3+3+0:0] [--lambdas 0 0.5 1 2 4] [--jobs 1]
                                   [--cache DIR]

For every plant, kind (``bench/state_action.py``'s ``parse_kind``; a suffix ``@value`` / ``@advantage`` makes it a
least-squares proxy, ``--proxy-fitness value|advantage`` with its 8 genes) and seed s: one proxy
(``proxy_seed(s, 0)``) evolved once on the plant's V̂ with explicit settings (affine features, 1/d
weights, order-class fitness, the reproduction's SNGP settings with ``--iterations``; not
``ReproduceConfig.make``'s per-benchmark defaults), its scale a (``proxy_scale`` on its own training
set), and then, for every λ, HybridGrid, RawGrid and Hybrid with the penalty (``rate_penalised``; only
the policies change with λ) run from the training starts of seed s (``training_starts``) and from its
evaluation + held-out starts (``evaluation_states``). Reference rows: the Baseline over the grid with
the same penalty (no proxy at all).

λ IS CHOSEN PER PLANT AND KIND ON THE TRAINING STARTS ONLY: the λ with the lowest median HybridGrid TV
among those whose median HybridGrid return ratio on the training starts is within 5 % of the
next-state λ = 0 HybridGrid's (ratio ≥ 0.95 × that one). Figures are medians over the seeds (as
``bench/state_action.py``): return ratio (Baseline's average return over the method's), average and
median P_r, input TV per second (summed over action dimensions, mean over runs), switches per run,
coverage. The #11 target: the state-action HybridGrid at its chosen λ has TV ≤ 50 % of the next-state
λ = 0 HybridGrid's at a return ratio at most 5 % lower (on the evaluation starts). Prints markdown.
``--cache DIR`` keeps the evolved proxies (JSON) so a rerun evaluates without evolving again.

Diagnostic (why a kind does or does not take the penalty): on the training states, with a previous
action drawn uniformly from the grid (seeded), the mean regret in the penalised one-step RHS_λ =
RHS − λ‖(u − u_prev)/span‖² of the grid action that argmax a·P − penalty picks, against the regret of
the unpenalised argmax P (which ignores the penalty); a·P − penalty is the better choice exactly where
a·P ranks the grid like RHS beyond its top action.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from state_action import METHODS, RETURN_SLACK, figures, parse_kind  # noqa: E402

from casadi_sngp._json import dumps, loads  # noqa: E402
from casadi_sngp.experiment._parallel import run_tasks  # noqa: E402
from casadi_sngp.experiment.config import FITNESS_DEFAULTS, REPRODUCTION_SNGP, ReproduceConfig  # noqa: E402
from casadi_sngp.experiment.reproduce import evaluation_states, training_starts  # noqa: E402
from casadi_sngp.experiment.simulate import simulate  # noqa: E402
from casadi_sngp.plants import get_plant  # noqa: E402
from casadi_sngp.policy import BaselinePolicy, HybridPolicy, RawPolicy, action_grid, rate_penalised  # noqa: E402
from casadi_sngp.policy.rate_penalty import RATE_NORMS, rate_cost  # noqa: E402
from casadi_sngp.proxy.calibration import proxy_scale  # noqa: E402
from casadi_sngp.proxy.evolve import EvolvedProxy, evolve_proxy, proxy_seed  # noqa: E402
from casadi_sngp.proxy.training import make_training_set  # noqa: E402
from casadi_sngp.value.fuzzy_v_iteration import fuzzy_v_iteration  # noqa: E402

DEFAULT_KINDS = ("next-state", "sa:c3+3+0:0")
DEFAULT_LAMBDAS = (0.0, 0.5, 1.0, 2.0, 4.0)
#: explicit settings, so that a change of ReproduceConfig.make's per-benchmark defaults leaves this bench alone
SETTINGS = {"features": "affine", "weighting": "inverse", "proxy_fitness": "order", "grid_points": 11}


def _config(name: str, kind: str, iterations: int, gene_penalty: float | None = None) -> tuple[ReproduceConfig, float]:
    """A kind of ``parse_kind``, optionally suffixed ``@value`` or ``@advantage``: least-squares proxies
    (on the RHS values, or on RHS minus each state's mean; FITNESS_DEFAULTS' genes) instead of order-class ones."""
    kind, _, fitness = kind.partition("@")
    if fitness not in ("", "value", "advantage"):
        raise ValueError(f"a kind's suffix is '@value', '@advantage' or nothing; got {fitness!r}")
    inputs, fit, lam = parse_kind(kind)
    proxy = "state-action" if inputs == "state_action" else "next-state"
    search = REPRODUCTION_SNGP.replace(max_iterations=iterations)
    settings = dict(SETTINGS)
    if fitness:
        settings["proxy_fitness"] = fitness
        search = search.replace(genes=FITNESS_DEFAULTS[fitness]["genes"])
        if gene_penalty is not None:
            search = search.replace(gene_penalty=gene_penalty)
    cfg = ReproduceConfig(benchmark=name, proxy=proxy, input_penalty=lam, **settings, **fit, sngp=search)
    return cfg, lam


def _training_set(plant, vf, cfg: ReproduceConfig):
    return make_training_set(plant, vf, weighting=cfg.weighting, proxy_inputs=cfg.proxy_inputs,
                             input_penalty=cfg.input_penalty, **cfg.fit_options(plant))


def _evolve(ts, seed: int, cfg: ReproduceConfig, cache: Path | None, tag: str) -> EvolvedProxy:
    path = None if cache is None else cache / f"{tag}_seed{seed}_{cfg.sngp.max_iterations}.json"
    if path is not None and path.exists():
        return EvolvedProxy.from_dict(loads(path.read_text(), where=str(path), max_bytes=2**26))
    ev = evolve_proxy(ts, seed=proxy_seed(seed, 0), config=cfg.sngp, features=cfg.features, fitness=cfg.proxy_fitness)
    if path is not None:
        path.write_text(dumps(ev.to_dict()))
    return ev


def _run(plant, vf, ts, seed: int, cfg, lambdas, fine, starts: dict, baselines: dict, cache, tag, norm="l2") -> dict:
    """One proxy of one kind: evolve (or load) it, then every λ's figures on every start set (a worker task)."""
    t0 = time.perf_counter()
    ev = _evolve(ts, seed, cfg, cache, tag)
    scale = proxy_scale(ts, ev.proxy)
    base = {"RawGrid": RawPolicy(plant, ev.proxy, actions=fine),
            "HybridGrid": HybridPolicy(plant, ev.proxy, vf, ts.states, ev.fitted, actions=fine),
            "Hybrid": HybridPolicy(plant, ev.proxy, vf, ts.states, ev.fitted)}
    out = {"coverage": ev.coverage, "scale": scale, "evolve_seconds": time.perf_counter() - t0,
           "regret": rhs_regret(plant, vf, ts.states, fine, ev.proxy, scale, lambdas, norm=norm)}
    for lam in lambdas:
        for m in METHODS:
            policy = rate_penalised(base[m], lam, scale, norm)
            for where, X in starts.items():
                out[lam, where, m] = figures(simulate(plant, policy, X), baselines[where])
    return out


def rhs_regret(plant, vf, X, grid, proxy, scale: float, lambdas, seed: int = 0, norm: str = "l2") -> dict:
    """λ -> (mean RHS_λ regret of argmax a·P − penalty, of argmax P) over states X, previous actions
    drawn uniformly from ``grid`` (module docstring)."""
    R, P = vf.rhs_unchecked(plant, X, grid), proxy.scores(plant, X, grid)
    prev = grid[np.random.default_rng(seed).integers(0, len(grid), len(X))]
    rows = np.arange(len(X))
    out = {}
    for lam in lambdas:
        Rl = R - rate_cost(plant, grid[None] - prev[:, None], lam, norm)
        best = Rl.max(axis=1)
        out[lam] = (float(np.mean(best - Rl[rows, np.argmax(scale * P - (R - Rl), axis=1)])),
                    float(np.mean(best - Rl[rows, np.argmax(P, axis=1)])))
    return out


def _baseline_rows(plant, vf, fine, lambdas, per_seed, norm="l2") -> dict:
    """The Baseline over the grid with the rate penalty (no proxy), medians over the seeds."""
    grid = BaselinePolicy(plant, vf, fine)
    rows = {}
    for lam in lambdas:
        policy = rate_penalised(grid, lam, norm=norm)
        rows[lam] = {where: np.median([figures(simulate(plant, policy, starts[where]), bases[where])
                                       for starts, bases in per_seed.values()], axis=0)
                     for where in next(iter(per_seed.values()))[0]}
    return rows


def choose(rows: dict, kind: str, reference: float, slack: float = RETURN_SLACK):
    """λ of ``kind`` with the lowest median training HybridGrid TV among those whose median training
    HybridGrid return ratio is ≥ (1 − slack)·``reference`` (None if none)."""
    ok = [lam for (k, lam) in rows if k == kind and rows[k, lam]["training", "HybridGrid"][0] >= (1 - slack) * reference]
    return min(ok, key=lambda lam: rows[kind, lam]["training", "HybridGrid"][3]) if ok else None


def _row(label: str, f) -> str:
    return f"| {label} | {f[0]:.1%} | {f[1]:.3f} | {f[2]:.3f} | {f[3]:.3g} | {f[4]:.1f} |"


def bench_plant(name: str, kinds, lambdas, seeds, iterations: int, jobs: int, training_sims: int, sims: int,
                cache: Path | None, norm: str = "l2", gene_penalty: float | None = None) -> str:
    plant = get_plant(name)
    vf = fuzzy_v_iteration(plant)
    fine = action_grid(plant, SETTINGS["grid_points"])
    baseline = BaselinePolicy(plant, vf)
    per_seed = {}
    for s in seeds:
        starts = {"training": training_starts(plant, training_sims, s),
                  "evaluation": np.vstack(evaluation_states(plant, sims, s))}
        per_seed[s] = starts, {w: simulate(plant, baseline, X).returns for w, X in starts.items()}
    rows, info = {}, {}
    for kind in kinds:
        t0 = time.perf_counter()
        cfg, _ = _config(name, kind, iterations, gene_penalty)
        ts = _training_set(plant, vf, cfg)
        tag = f"{name}_{kind.replace(':', '_').replace('+', 'p')}"
        if gene_penalty is not None and "@" in kind:
            tag += f"_gp{gene_penalty:g}"
        runs = run_tasks(_run, [(plant, vf, ts, s, cfg, lambdas, fine, *per_seed[s], cache, tag, norm) for s in seeds],
                         jobs=jobs, progress=False)
        info[kind] = {"coverage": float(np.median([r["coverage"] for r in runs])),
                      "regret": {lam: np.median([r["regret"][lam] for r in runs], axis=0) for lam in lambdas},
                      "scales": [r["scale"] for r in runs], "seconds": time.perf_counter() - t0}
        for lam in lambdas:
            rows[kind, lam] = {key[1:]: np.median([r[key] for r in runs], axis=0)
                               for key in runs[0] if isinstance(key, tuple) and key[0] == lam}
        print(f"[{name}] {kind}: {info[kind]['seconds']:.0f} s, coverage {info[kind]['coverage']:.3f}, scales "
              f"{', '.join(f'{a:.3g}' for a in info[kind]['scales'])}; training HybridGrid ratio/TV by λ: "
              + ", ".join(f"{lam:g}: {rows[kind, lam]['training', 'HybridGrid'][0]:.1%}/"
                          f"{rows[kind, lam]['training', 'HybridGrid'][3]:.3g}" for lam in lambdas), flush=True)
    reference = rows["next-state", 0.0]["training", "HybridGrid"][0]
    chosen = {kind: choose(rows, kind, reference) for kind in kinds}
    base_rows = _baseline_rows(plant, vf, fine, lambdas, per_seed, norm)
    lines = [f"**{name}** (seeds {', '.join(map(str, seeds))}, one proxy per seed and kind, {iterations} iterations; "
             f"λ chosen on {training_sims} training starts per seed: "
             + ", ".join(f"{k}: {'none' if c is None else f'λ = {c:g}'}" for k, c in chosen.items()) + ")", ""]
    for kind in kinds:
        lines.append(f"- {kind}: coverage {info[kind]['coverage']:.1%}, scale a per seed "
                     f"{', '.join(f'{a:.3g}' for a in info[kind]['scales'])}")
    lines += ["", "RHS_λ regret on the training states (median over seeds; previous action uniform on the grid): "
              "argmax a·P − penalty / argmax P ignoring it:", "",
              "| kind | " + " | ".join(f"λ = {lam:g}" for lam in lambdas) + " |", "|---|" + "---|" * len(lambdas)]
    for kind in kinds:
        lines.append(f"| {kind} | " + " | ".join(f"{info[kind]['regret'][lam][0]:.3g} / {info[kind]['regret'][lam][1]:.3g}"
                                                for lam in lambdas) + " |")
    lines.append("")
    for where in ("evaluation", "training"):
        for m in METHODS:
            lines += [f"{where} starts, {m}:", "", "| kind, λ | return ratio | avg P_r | median P_r | TV [1/s] | switches |",
                      "|---|---|---|---|---|---|"]
            for (kind, lam), r in rows.items():
                lines.append(_row(f"{kind}, λ = {lam:g}{' (chosen)' if chosen[kind] == lam else ''}", r[where, m]))
            if m == "HybridGrid":
                for lam, r in base_rows.items():
                    lines.append(_row(f"Baseline on the grid, λ = {lam:g}", r[where]))
            lines.append("")
    ns0 = rows["next-state", 0.0]
    for kind, lam in chosen.items():
        if lam is None:
            lines.append(f"- {kind}: no λ within 5 % of the next-state λ = 0 HybridGrid's return on the training starts")
            continue
        for where in ("training", "evaluation"):
            ref, f = ns0[where, "HybridGrid"], rows[kind, lam][where, "HybridGrid"]
            cut, loss = 1 - f[3] / ref[3], 1 - f[0] / ref[0]
            met = cut >= 0.5 and loss <= RETURN_SLACK
            verdict = (f"#11 target {'met' if met else 'missed'}" if kind != "next-state"
                       else f"the penalty alone {'would meet' if met else 'misses'} the bound")
            lines.append(f"- {where}: {kind} λ = {lam:g} HybridGrid vs next-state λ = 0 HybridGrid: TV cut {cut:.1%}, "
                         f"return ratio {'loss' if loss >= 0 else 'gain'} {abs(loss):.1%} → {verdict}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", nargs="+", default=["magman", "pendulum"])
    ap.add_argument("--kinds", nargs="+", default=list(DEFAULT_KINDS))
    ap.add_argument("--lambdas", nargs="+", type=float, default=list(DEFAULT_LAMBDAS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--training-sims", type=int, default=100)
    ap.add_argument("--sims", type=int, default=50, help="per evaluation set (evaluation and held-out)")
    ap.add_argument("--gene-penalty", type=float, default=None,
                    help="for @value/@advantage kinds: the multi-gene model's penalty per gene (default SNGPConfig's)")
    ap.add_argument("--norm", choices=RATE_NORMS, default="l2", help="the penalty's norm: λ‖Δu/span‖² or λ‖Δu/span‖₁")
    ap.add_argument("--cache", type=Path, default=None, help="folder for the evolved proxies (reused when present)")
    args = ap.parse_args()
    if "next-state" not in args.kinds or 0.0 not in args.lambdas:
        ap.error("--kinds must include next-state and --lambdas 0 (the reference)")
    for kind in args.kinds:
        _config(args.plants[0], kind, args.iterations, args.gene_penalty)  # bad kinds fail before any work
    if any(not np.isfinite(lam) or lam < 0 for lam in args.lambdas):
        ap.error("--lambdas must be finite and >= 0")
    if args.cache is not None:
        args.cache.mkdir(parents=True, exist_ok=True)
    print(json.dumps(vars(args), default=str), flush=True)
    for name in args.plants:
        t0 = time.perf_counter()
        table = bench_plant(name, args.kinds, args.lambdas, args.seeds, args.iterations, args.jobs, args.training_sims,
                            args.sims, args.cache, args.norm, args.gene_penalty)
        print(f"\n{table}\n\n({name}: {time.perf_counter() - t0:.0f} s)\n", flush=True)


if __name__ == "__main__":
    main()
