"""SNGPRegressor settings on Nguyen-1…8, decided on TRAINING data only (issue 14).

Usage::

    python -m studies.regressor_defaults.multigene [--iterations 2000] [--seeds 3] [--settings NAME,...]

Frozen with the study that chose SNGPRegressor's defaults (studies/regressor_defaults/README.md).

Each run takes the 20 training points of ``bench.nguyen``'s ``make_data(problem, seed)`` for seeds
100, 101, … (apart from the bench's seeds 0–9), fits on the first 15 and scores on the other 5 (a
validation split of the training data: the held-out points of the bench are never looked at). A fixed
number of iterations (not a time limit) makes the comparison independent of the machine's load; the
iterations per second are printed too, since the bench itself runs at equal time.

Reported per setting: validation R² > 0.999 and validation RMSE < 1e-6 ("exact") counts, overall and
per problem, and the median iterations per second.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from bench.nguyen import NGUYEN, R2_OK, SUCCESS_RMSE, make_data, r2_score  # noqa: E402

#: the settings compared (SNGPRegressor keywords on top of its defaults)
SETTINGS: dict[str, dict] = {
    "single node (genes=1)": {"genes": 1},
    "genes=4": {"genes": 4, "gene_penalty": 0.1},
    "genes=6": {"genes": 6, "gene_penalty": 0.1},
    "genes=8, penalty 0.01": {"genes": 8, "gene_penalty": 0.01},
    "genes=8, penalty 0.1 (default)": {"genes": 8, "gene_penalty": 0.1},
    "genes=8, penalty 0.3": {"genes": 8, "gene_penalty": 0.3},
    "genes=12": {"genes": 12, "gene_penalty": 0.1},
    "genes=8 + Levenberg-Marquardt": {"genes": 8, "gene_penalty": 0.1, "optimize_constants": 30},
}
N_FIT = 15


def evaluate(settings: dict, iterations: int, seeds) -> dict:
    from casadi_sngp.sngp import SNGPRegressor

    per: dict[str, list[int]] = {}
    speeds = []
    for problem in NGUYEN:
        counts = per.setdefault(problem, [0, 0])
        for seed in seeds:
            X, y, _, _ = make_data(problem, seed)
            t0 = time.perf_counter()
            model = SNGPRegressor(max_iterations=iterations, time_limit=None, random_state=seed, **settings)
            model.fit(X[:N_FIT], y[:N_FIT])
            speeds.append(model.result_.iterations / (time.perf_counter() - t0))
            with np.errstate(all="ignore"):
                p = model.predict(X[N_FIT:])
            rmse = float(np.sqrt(np.mean((p - y[N_FIT:]) ** 2)))
            counts[0] += r2_score(y[N_FIT:], p) > R2_OK
            counts[1] += rmse < SUCCESS_RMSE
    return {"per_problem": per, "r2": sum(c[0] for c in per.values()), "exact": sum(c[1] for c in per.values()),
            "runs": len(NGUYEN) * len(seeds), "iterations_per_s": statistics.median(speeds)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=2000)
    ap.add_argument("--seeds", type=int, default=3, help="seeds 100 .. 100+N-1 (default 3)")
    ap.add_argument("--settings", default=None, help="comma-separated indices into the list (default: all)")
    args = ap.parse_args(argv)
    names = list(SETTINGS)
    if args.settings:
        names = [names[int(k)] for k in args.settings.split(",")]
    seeds = range(100, 100 + args.seeds)
    print(f"{args.iterations} iterations, seeds {seeds.start}..{seeds.stop - 1}, fit on {N_FIT} of the 20 "
          f"training points, validated on the other {20 - N_FIT}; load average {os.getloadavg()[0]:.1f}")
    print("| setting | val R²>0.999 | val exact | exact per problem (1…8) | iterations/s |")
    print("|---|---|---|---|---|")
    for name in names:
        r = evaluate(SETTINGS[name], args.iterations, seeds)
        per = " ".join(str(c[1]) for c in r["per_problem"].values())
        print(f"| {name} | {r['r2']}/{r['runs']} | {r['exact']}/{r['runs']} | {per} | {r['iterations_per_s']:.0f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
