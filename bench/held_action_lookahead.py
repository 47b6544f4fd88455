"""Held-action lookahead for the standalone proxy controller (issue #10), on TRAINING data only.

Run:  python bench/held_action_lookahead.py [--plants pendulum,magman] [--holds 1,3,10,30] [--seed 0]

Raw ranks the candidate actions by P(f(x, u)), one sampling period ahead. On the pendulum (ts = 0.01 s)
the next states of the 7 actions differ by ~1e-3 of the domain, so the ranking rests on the finest
detail of P. A held-action lookahead ranks them by P(f^k(x, u)) — the state after holding u for k
periods — and still applies u for one period only (a state-feedback law of P and the model, no V̂).
k = 1 is Raw. Measured on the shipped proxies of ``models/<plant>/checkpoints`` (no evolution),
RawGrid (11 actions per dimension) and Raw (U), on the training starts ``[seed, 1_000_003]`` and
check starts ``[seed, 1_000_004]`` (30 states each; the evaluation streams are never touched).
Return ratio = Baseline average return / method average return (> 100 % is better).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from casadi_sngp.experiment.simulate import sample_initial_states, simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.base import ArgmaxPolicy
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import action_grid
from casadi_sngp.proxy.evolve import EvolvedProxy
from casadi_sngp.value import ValueFunction

ROOT = Path(__file__).resolve().parents[1]
STREAMS = {"train": 1_000_003, "check": 1_000_004}
N_STARTS = 30


class HeldActionPolicy(ArgmaxPolicy):
    """argmax_u P(f^k(x, u)): u held for ``hold`` periods in the ranking, applied for one."""

    def __init__(self, plant, proxy, hold: int, actions=None):
        super().__init__(plant, actions)
        self.proxy, self.hold = proxy, int(hold)

    def scores(self, X):
        n, M = X.shape[0], self.actions.shape[0]
        Xk = self.plant.step_all_unchecked(X, self.actions).reshape(n * M, -1)
        U = np.tile(self.actions, (n, 1))
        for _ in range(self.hold - 1):
            Xk = self.plant.step_unchecked(Xk, U)
        return self.proxy(Xk).reshape(n, M)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plants", default="pendulum,magman")
    ap.add_argument("--holds", default="1,3,10,30")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="/tmp/held_action.json")
    args = ap.parse_args(argv)
    holds = [int(h) for h in args.holds.split(",")]
    pct = lambda v: f"{100 * v:.1f}%"  # noqa: E731
    results = {"settings": vars(args), "plants": {}}
    print("| plant | hold k | starts | Raw median | Raw best / worst | RawGrid median | RawGrid best / worst |\n|---|---|---|---|---|---|---|", flush=True)
    for name in args.plants.split(","):
        plant = get_plant(name)
        vf = ValueFunction.load(ROOT / "models" / name / "value_function.npz")
        proxies = [EvolvedProxy.from_dict(json.loads(p.read_text())["evolved"]).proxy
                   for p in sorted((ROOT / "models" / name / "checkpoints").glob("proxy_*.json"))]
        X = {s: sample_initial_states(plant, N_STARTS, seed=[args.seed, tag]) for s, tag in STREAMS.items()}
        base = {s: float(simulate(plant, BaselinePolicy(plant, vf), X0).returns.mean()) for s, X0 in X.items()}
        grid = action_grid(plant, 11)
        res = results["plants"][name] = {"baseline": base, "holds": {}}
        for k in holds:
            row = res["holds"][str(k)] = {}
            for s, X0 in X.items():
                ratios = {m: [base[s] / float(simulate(plant, HeldActionPolicy(plant, p, k, acts), X0).returns.mean()) for p in proxies]
                          for m, acts in (("Raw", None), ("RawGrid", grid))}
                row[s] = ratios
                cells = [f"{pct(np.median(r))} | {pct(max(r))} / {pct(min(r))}" for r in ratios.values()]
                print(f"| {name} | {k} | {s} | " + " | ".join(cells) + " |", flush=True)
            Path(args.out).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
