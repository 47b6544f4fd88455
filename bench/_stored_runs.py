"""Shared by the benches that re-evaluate the proxies of stored ``casadi-sngp reproduce`` runs."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casadi_sngp.experiment.evaluate import MethodEvaluation, evaluate_policy
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.proxy import make_training_set
from casadi_sngp.value import fuzzy_v_iteration


@dataclass
class StoredRun:
    """A run's results.json with what re-evaluating its proxies needs, rebuilt from its configuration."""

    results: dict
    config: dict
    plant: object
    value_function: object
    training_set: object
    #: evaluation states, then held-out states
    states: np.ndarray
    split: int
    baseline: MethodEvaluation

    @property
    def label(self) -> str:
        return f"{self.results['benchmark']} seed {self.config['seed']}"

    @classmethod
    def load(cls, path: Path) -> StoredRun:
        results = json.loads((Path(path) / "results.json").read_text())
        cfg = results["config"]
        plant = get_plant(results["benchmark"])
        vf = fuzzy_v_iteration(plant)
        ts = make_training_set(plant, vf, weighting=cfg["weighting"])
        X = np.vstack([results["initial_states"], results["heldout_initial_states"]])
        base = evaluate_policy(plant, BaselinePolicy(plant, vf), X)
        return cls(results, cfg, plant, vf, ts, X, len(results["initial_states"]), base)


def print_table(header: list[str], runs, rows_of) -> None:
    """A Markdown table: the header, then ``rows_of(path)`` for every run directory."""
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for path in runs:
        for row in rows_of(path):
            print(row, flush=True)
