"""Write a reproduction's artifacts: results.json, table.md, figures, the best proxy and V̂."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .reproduce import METHODS
from .results_schema import validate_results
from .simulate import simulate

__all__ = ["write_report", "format_table"]


def _pct(x: float) -> str:
    return f"{100 * x:.2f} %"


def format_table(results: dict) -> str:
    """The paper's table layout: our best proxy, the median over proxies, and the paper's numbers."""
    b = results["benchmark"]
    best = results["proxies"][results["best"]]
    med = results["median"]
    paper = results["paper"]
    cols = ["Baseline", *METHODS]
    lines = [
        f"# {b}: {len(results['proxies'])} proxies, {results['n_sims']} simulations per evaluation set",
        "",
        f"Best proxy (index {results['best']}, seed {best['seed']}, chosen by HybridGrid average P_r on the "
        f"evaluation set): `{best['expression']}`",
        "",
    ]
    for label, key in (("evaluation set", None), ("held-out set", "heldout")):
        def pick(rec):
            return rec if key is None else rec[key]

        base = pick(results["baseline"])
        lines += [f"## {label}", "", f"| {b} | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        row = lambda name, vals: lines.append(f"| {name} | " + " | ".join(vals) + " |")  # noqa: E731
        row("average return, best proxy", [f"{base['average_return']:.2f}"] + [f"{pick(best['methods'][m])['average_return']:.2f}" for m in METHODS])
        row("average P_r, best proxy", ["100 %"] + [_pct(pick(best["methods"][m])["average_pr"]) for m in METHODS])
        row("median P_r, best proxy", ["100 %"] + [_pct(pick(best["methods"][m])["median_pr"]) for m in METHODS])
        row("coverage, best proxy", ["—"] + [_pct(best["coverage"])] * len(METHODS))
        row("average return, median over proxies", [f"{base['average_return']:.2f}"] + [f"{pick(med[m])['average_return']:.2f}" for m in METHODS])
        row("average P_r, median over proxies", ["100 %"] + [_pct(pick(med[m])["average_pr"]) for m in METHODS])
        row("coverage, median over proxies", ["—"] + [_pct(med["coverage"])] * len(METHODS))
        row("paper: average return", [f"{paper[c]['average_return']:.2f}" for c in cols])
        row("paper: average P_r", [_pct(paper[c]["average_pr"]) for c in cols])
        row("paper: coverage", ["—"] + [_pct(paper["coverage"])] * len(METHODS))
        lines.append("")
        if "ceiling" in results:
            ceil, hg = pick(results["ceiling"]), pick(best["methods"]["HybridGrid"])
            room = ceil["average_return"] - base["average_return"]
            share = f"{100 * (hg['average_return'] - base['average_return']) / room:.0f} %" if room > 0 else "n/a"
            lines += [
                f"Optimal-control ceiling ({results['ceiling']['method']}): average return "
                f"{ceil['average_return']:.2f}, average P_r {_pct(ceil['average_pr'])}, median P_r "
                f"{_pct(ceil['median_pr'])}; the best proxy's HybridGrid gains {share} of the "
                "ceiling's gain in average return over the Baseline.",
                "",
            ]
    lines.append(
        "Absolute returns depend on details the paper does not give (initial-state distribution, domain, "
        "integration); compare ratios, orderings and coverage."
    )
    return "\n".join(lines) + "\n"


def write_report(run, out: Path) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = validate_results(run.results)
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "table.md").write_text(format_table(results))

    best = run.evolved[results["best"]]
    best.proxy.save(out / "best_proxy.json")
    from ..export.c import to_c
    from ..export.latex import to_latex

    (out / "best_proxy.tex").write_text(to_latex(best.proxy.expression) + "\n")
    (out / "best_proxy.c").write_text(to_c(best.proxy.expression, name=f"{run.plant.name}_proxy"))
    run.value_function.save(out / "value_function.npz")
    _figures(run, best, out)


def _figures(run, best, out: Path) -> None:
    from ..policy.baseline import BaselinePolicy
    from ..policy.proxy_policies import HybridPolicy, action_grid
    from . import figures

    res = run.results
    plant, vf, ts = run.plant, run.value_function, run.training_set
    rec = res["proxies"][res["best"]]
    pr = {m: np.asarray(rec["methods"][m]["pr"]) for m in METHODS}
    shown = dict(pr)
    if "ceiling" in res:
        shown["optimal control (ceiling)"] = np.asarray(res["ceiling"]["pr"])
    _save(figures.plot_pr(shown, f"{plant.name}: $P_r$ per simulation, best proxy"), out / "fig_pr.png")
    _save(figures.plot_coverage(plant, ts.states, best.fitted, f"{plant.name}: coverage {best.coverage:.1%}"), out / "fig_coverage.png")
    # the evaluation state on which the Baseline does worst relative to HybridGrid: where the difference shows
    k = int(np.argmax(pr["HybridGrid"]))
    x0 = run.evaluation_states[k : k + 1]
    base_traj = simulate(plant, BaselinePolicy(plant, vf), x0)
    _save(figures.plot_value_trajectory(plant, vf, base_traj.states[0]), out / "fig_value_trajectory.png")
    hg = HybridPolicy(plant, best.proxy, vf, ts.states, best.fitted, actions=action_grid(plant, run.config.grid_points))
    hg_traj = simulate(plant, hg, x0)
    ref = plant.goal[0]
    _save(figures.plot_time_response(plant, {"Baseline": base_traj, "HybridGrid": hg_traj}, 0, ref), out / "fig_time_response.png")


def _save(fig, path: Path) -> None:
    fig.savefig(path, dpi=110)
