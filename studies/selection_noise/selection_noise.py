"""How many training starts does `--select training` need? Training data only.

For the proxies of a stored run, RawGrid's return on 400 starts of the run's training stream
([seed, 1000003]; the evaluation streams are never simulated), then for n = 50, 100, 200 the share of
2000 random n-subsets of those starts whose best average return picks each proxy. (The run's own
selection used the first ``training_sims`` starts of the same stream, which the script checks.)

    python -m studies.selection_noise.selection_noise models/pendulum models/magman
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from casadi_sngp.experiment.reproduce import training_starts
from casadi_sngp.experiment.simulate import simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy import RawPolicy, action_grid
from casadi_sngp.proxy.proxy import Proxy

STARTS = 400
SUBSETS = 2000


def main(run_dirs: list[str]) -> None:
    for run_dir in run_dirs:
        data = json.loads((Path(run_dir) / "results.json").read_text())
        plant = get_plant(data["benchmark"])
        grid = action_grid(plant, data["config"]["grid_points"])
        X = training_starts(plant, STARTS, data["config"]["seed"])
        R = np.array([simulate(plant, RawPolicy(plant, Proxy.from_dict(p["expression_graph"]), actions=grid), X).returns
                      for p in data["proxies"]])
        used = len(data["selection"]["initial_states"])
        if not np.allclose(R[:, :used].mean(axis=1), data["selection"]["scores"]):
            raise SystemExit(f"{run_dir}: the run's selection scores are not the first {used} starts of its stream")
        print(f"{run_dir}: RawGrid average return per proxy on {STARTS} training starts:",
              np.round(R.mean(axis=1), 1).tolist(), f"-> proxy {int(np.argmax(R.mean(axis=1)))}")
        rng = np.random.default_rng(0)
        for n in (50, 100, 200):
            picks = [int(np.argmax(R[:, rng.choice(STARTS, n, replace=False)].mean(axis=1))) for _ in range(SUBSETS)]
            share = np.bincount(picks, minlength=len(R)) / SUBSETS
            print(f"  n = {n}: share of subsets picking each proxy", np.round(share, 2).tolist())


if __name__ == "__main__":
    main(sys.argv[1:] or ["models/pendulum", "models/magman"])
