"""Can a smooth function of the next state be a much better pendulum controller? (issue #10, training data only)

Run:  python bench/smooth_fits.py [--targets 21,81] [--states 21,41]

Least-squares fits of a tensor basis — Fourier in α (orders 0…K) × Legendre in ω/30 (degrees 0…D) —
to RHS(x, u) = r(x') + γ V̂_G(x') at the next states x' = f(x, u) of an S×S grid of states and the
actions of U, for the Table II V̂ (G = 21) and finer ones. Each fit is used as a next-state proxy:
RawGrid (11 actions) and HybridGrid (the Table II fallback and fitted flags) on the training stream
``[0, 1_000_003]`` and a check stream ``[0, 1_000_004]``, 30 starts each; the exact piecewise-linear
RHS of each V̂ is the reference. No evaluation state is simulated. Return ratio = Baseline average
return / method average return (> 100 % is better).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre

from casadi_sngp.experiment.simulate import sample_initial_states, simulate
from casadi_sngp.plants import get_plant
from casadi_sngp.policy.baseline import BaselinePolicy
from casadi_sngp.policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from casadi_sngp.proxy import make_training_set
from casadi_sngp.proxy.fitness import fitted_flags
from casadi_sngp.value import fuzzy_v_iteration
from hybrid_bound import ValueRHSProxy  # bench/ is on the path of a script run from it

#: (K, D): Fourier orders in α and Legendre degrees in ω of the fitted bases
BASES = ((2, 3), (4, 6), (6, 10), (10, 16))


def features(Xn: np.ndarray, K: int, D: int) -> np.ndarray:
    """The basis at next states Xn of shape (n, 2): (2K + 1)(D + 1) columns."""
    alpha, omega = Xn[:, 0], Xn[:, 1] / 30.0
    fourier = [np.ones_like(alpha)] + [f(k * alpha) for k in range(1, K + 1) for f in (np.cos, np.sin)]
    poly = legendre.legvander(omega, D)
    return np.stack([f * poly[:, j] for f in fourier for j in range(D + 1)], axis=1)


@dataclass(frozen=True)
class BasisProxy:
    """P(x') = features(x') · coef, scored like a proxy (policies call ``scores``/``check_plant``)."""

    coef: np.ndarray
    K: int
    D: int
    inputs: str = "next_state"

    def check_plant(self, plant) -> None:
        pass

    def scores(self, plant, X, actions, next_states=None):
        Xn = plant.step_all_unchecked(X, actions) if next_states is None else next_states
        return (features(Xn.reshape(-1, 2), self.K, self.D) @ self.coef).reshape(Xn.shape[:-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", default="21,81", help="V-iteration grids whose RHS is fitted")
    ap.add_argument("--states", default="21,41", help="state grids whose next states are the samples")
    args = ap.parse_args(argv)
    plant = get_plant("pendulum")
    vf21 = fuzzy_v_iteration(plant)
    ts = make_training_set(plant, vf21, weighting="inverse")
    grid = action_grid(plant, 11)
    starts = {s: sample_initial_states(plant, 30, seed=[0, k]) for s, k in (("train", 1_000_003), ("check", 1_000_004))}
    base = {s: float(simulate(plant, BaselinePolicy(plant, vf21), X).returns.mean()) for s, X in starts.items()}

    def row(label, proxy):
        fitted = fitted_flags(ts.proxy_scores(proxy), ts.best)
        cells = []
        for m in ("RawGrid", "HybridGrid"):
            policy = {"RawGrid": RawPolicy(plant, proxy, actions=grid),
                      "HybridGrid": HybridPolicy(plant, proxy, vf21, ts.states, fitted, actions=grid)}[m]
            cells.append(" / ".join(f"{100 * base[s] / float(simulate(plant, policy, X).returns.mean()):.1f} %"
                                    for s, X in starts.items()))
        print(f"| {label} | {100 * fitted.mean():.1f} % | " + " | ".join(cells) + " |", flush=True)

    print("| proxy | coverage (Table II) | RawGrid train / check | HybridGrid train / check |\n|---|---|---|---|")
    for g in (int(v) for v in args.targets.split(",")):
        vf = vf21 if g == 21 else fuzzy_v_iteration(plant, grid=(g, g), method="policy")
        row(f"RHS of {g}×{g} V̂ (exact)", ValueRHSProxy(vf))
        for n in (int(v) for v in args.states.split(",")):
            states = ts.states if n == 21 else fuzzy_v_iteration(plant, grid=(n, n), method="policy").grid.points
            Xn = plant.step_all_unchecked(states, plant.actions)
            y = vf.rhs(plant, states, plant.actions, Xn).ravel()
            for K, D in BASES:
                F = features(Xn.reshape(-1, 2), K, D)
                coef = np.linalg.lstsq(F, y, rcond=None)[0]
                rms = float(np.sqrt(np.mean((F @ coef - y) ** 2)))
                row(f"fit to {g}×{g} V̂ on {n}×{n} states, K = {K}, D = {D} ({F.shape[1]} terms, RMS {rms:.1f})",
                    BasisProxy(coef, K, D))


if __name__ == "__main__":
    main()
