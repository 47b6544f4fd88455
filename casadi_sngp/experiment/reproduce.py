"""Reproduce Tables III/IV of the paper: evolve K proxies, evaluate Baseline/Raw/Hybrid/HybridGrid.

Everything is a pure function of the seed: proxy k uses ``proxy_seed(seed, k)``; the two evaluation
sets are uniform over the domain from fixed streams of the same seed. Proxies evolve in parallel with
joblib when ``jobs > 1`` — same results for any number of workers.
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .._checks import check_choice, check_positive_int
from ..plants import PLANTS, get_plant
from ..policy.baseline import BaselinePolicy
from ..policy.proxy_policies import HybridPolicy, RawPolicy, action_grid
from ..proxy.evolve import SEARCH_FEATURES, EvolvedProxy, evolve_proxy, proxy_seed
from ..proxy.training import WEIGHTINGS, make_training_set
from ..value.fuzzy_v_iteration import fuzzy_v_iteration
from ._parallel import worker_count
from .checkpoint import SNGP_FIELDS, checkpoint_key, checkpoint_path, load_checkpoint, save_checkpoint
from .evaluate import evaluate_policy, performance_ratio
from .optimal_control import optimal_control
from .simulate import sample_initial_states

__all__ = ["ReproduceConfig", "reproduce", "evaluation_states", "PAPER_RESULTS", "METHODS", "RESULTS_FORMAT", "RESULTS_VERSION"]

RESULTS_FORMAT = "casadi_sngp.reproduce"
RESULTS_VERSION = 1
METHODS = ("Raw", "Hybrid", "HybridGrid")

#: Tables III and IV of Alibekov, Kubalík & Babuška (CDC 2016): the best of several proxies
PAPER_RESULTS = {
    "pendulum": {
        "Baseline": {"average_return": -642.09, "average_pr": 1.0},
        "Raw": {"average_return": -2452.10, "average_pr": 0.3152},
        "Hybrid": {"average_return": -601.83, "average_pr": 1.1475},
        "HybridGrid": {"average_return": -588.45, "average_pr": 1.1764},
        "coverage": 0.888,
    },
    "magman": {
        "Baseline": {"average_return": -106.61, "average_pr": 1.0},
        "Raw": {"average_return": -79.86, "average_pr": 1.6247},
        "Hybrid": {"average_return": -77.98, "average_pr": 1.6391},
        "HybridGrid": {"average_return": -71.02, "average_pr": 1.9381},
        "coverage": 0.897,
    },
}

#: `--quick`: first contact and smoke tests, well under a minute
QUICK = {"proxies": 2, "iterations": 300}

# stream tags for the two evaluation sets (kept apart from the proxy seeds, which use small indices)
_EVAL_STREAM = 1_000_001
_HELDOUT_STREAM = 1_000_002


@dataclass(frozen=True)
class ReproduceConfig:
    benchmark: str
    proxies: int = 10
    #: SNGP iterations per proxy. The paper ran 5000 under a 300 s limit; 20000 of ours take ~30 s,
    #: still inside the paper's time budget, and fit markedly better (README, "SNGP settings").
    iterations: int = 20000
    sims: int = 50
    seed: int = 0
    time_limit: float = 300.0
    population_size: int = 200
    #: share of the function nodes in the head. The paper splits head/tail in halves (0.5); measured on
    #: the proxy fitness, a population that spends its function nodes on the tail fits far better
    #: (see README, "SNGP settings"), so the reproduction defaults to no head: constants are then the
    #: terminal constants and what the tail builds from them.
    head_fraction: float = 0.0
    selection: str = "depthwise"
    #: what SNGP searches on: "affine" (every state scaled to [-1, 1]) or "periodic" (wrapped states as
    #: sin/cos of their phase); the stored proxy is an expression of the physical next state either way
    features: str = "affine"
    #: restart SNGP from a fresh population after this many iterations without improvement (None: never)
    restart_after: int | None = None
    #: the 2015 SNGP paper's moveLeft/moveRight: a compact copy of the best expression to the start
    #: ("left") or end ("right") of the population every 50 iterations (None: off)
    move_best: str | None = None
    #: rounds of hill climbing on the best expression's constants after SNGP (0: off); README, "Constant tuning"
    tune_constants: int = 0
    #: sample weights of the fitness: "inverse_square" (w = 1/d², SPEC §4, the paper), "inverse" (1/d)
    #: or "uniform". 1/d² leaves the states far from the goal almost out of the fitness (a corner state
    #: weighs ~1/200 of a goal neighbour) and the proxies cover only ~81–84 % of the training states;
    #: 1/d raises that to ~87–90 %; its closed-loop effect is mixed (README, "Proxy fitness weights").
    weighting: str = "inverse"
    grid_points: int = 11
    #: parallel workers for the evolution and the ceiling; None = one per CPU core (results do not depend on it)
    jobs: int | None = None
    out: str | None = None
    #: also compute the optimal-control ceiling (direct multiple shooting) on both evaluation sets: minutes
    ceiling: bool = False
    #: reuse the proxies checkpointed in ``out`` by an earlier (maybe interrupted) run with the same settings
    resume: bool = True
    quick: bool = False
    progress: bool = True

    def validated(self) -> "ReproduceConfig":
        """Check everything that can fail before any long computation starts."""
        if self.benchmark not in PLANTS:
            get_plant(self.benchmark)  # raises ValueError with a did-you-mean hint
        for name in ("proxies", "iterations", "sims", "population_size"):
            check_positive_int(getattr(self, name), name)
        if self.jobs is not None:
            check_positive_int(self.jobs, "jobs")
        if self.restart_after is not None:
            check_positive_int(self.restart_after, "restart_after")
        check_positive_int(self.tune_constants, "tune_constants", minimum=0)
        if self.move_best is not None:
            check_choice(self.move_best, ("left", "right"), "move_best")
        check_choice(self.weighting, WEIGHTINGS, "weighting")
        check_choice(self.features, SEARCH_FEATURES, "features")
        check_positive_int(self.grid_points, "grid_points", minimum=2)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer; got {self.seed!r}")
        if isinstance(self.head_fraction, bool) or not isinstance(self.head_fraction, (int, float)) or not 0 <= self.head_fraction < 1:
            raise ValueError(f"head_fraction must lie in [0, 1); got {self.head_fraction!r}")
        if self.selection not in ("depthwise", "uniform"):
            raise ValueError(f"selection must be 'depthwise' or 'uniform'; got {self.selection!r}")
        if not (self.time_limit > 0):
            raise ValueError(f"time_limit must be positive; got {self.time_limit!r}")
        if self.out is not None:
            _check_writable(Path(self.out))
        return self

    @classmethod
    def make(cls, benchmark: str, *, quick: bool = False, **kwargs) -> "ReproduceConfig":
        """Defaults, then `--quick` budgets, then explicit arguments (None means "not given")."""
        given = {k: v for k, v in kwargs.items() if v is not None}
        base = {**(QUICK if quick else {}), **given}
        return cls(benchmark=benchmark, quick=quick, **base)


def evaluation_states(plant, sims: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation set and the held-out set of a run seeded ``seed``: ``sims`` uniform states each."""
    return tuple(sample_initial_states(plant, sims, seed=[seed, stream]) for stream in (_EVAL_STREAM, _HELDOUT_STREAM))


def _check_writable(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ValueError(f"output directory {str(out)!r} cannot be written: {exc.strerror or exc}") from exc


def _log(cfg: ReproduceConfig, msg: str) -> None:
    if cfg.progress:
        print(f"[{cfg.benchmark}] {msg}", file=sys.stderr, flush=True)


def _evolve_one(training_set, seed, cfg: ReproduceConfig, checkpoint=None) -> EvolvedProxy:
    """Evolve one proxy; with ``checkpoint = (path, key)`` write it there as soon as it is done."""
    evolved = evolve_proxy(training_set, seed=seed, **{name: getattr(cfg, name) for name in SNGP_FIELDS})
    if checkpoint is not None:
        save_checkpoint(*checkpoint, evolved)
    return evolved


def _evolve_all(training_set, seeds, cfg: ReproduceConfig) -> tuple[list[EvolvedProxy], int]:
    """The proxies of ``seeds`` (checkpointed ones loaded, the rest evolved) and how many were loaded."""
    out: list[EvolvedProxy | None] = [None] * len(seeds)
    checkpoints = [None] * len(seeds)
    if cfg.out is not None:
        for k, s in enumerate(seeds):
            key = checkpoint_key(cfg, training_set.plant, s)
            path = checkpoint_path(Path(cfg.out), k)
            checkpoints[k] = (path, key)
            if cfg.resume:
                out[k] = load_checkpoint(path, key, training_set)
    todo = [k for k in range(len(seeds)) if out[k] is None]
    resumed = len(seeds) - len(todo)
    if resumed:
        _log(cfg, f"resumed {resumed} of {len(seeds)} proxies from {Path(cfg.out) / 'checkpoints'}")
    jobs = worker_count(cfg.jobs, len(todo))
    if jobs <= 1:
        bar = _bar(cfg, len(todo), "evolving proxies") if todo else None
        for k in todo:
            out[k] = _evolve_one(training_set, seeds[k], cfg, checkpoints[k])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(coverage=f"{out[k].coverage:.3f}")
        if bar is not None:
            bar.close()
        return out, resumed
    from joblib import Parallel, delayed

    _log(cfg, f"evolving {len(todo)} proxies on {jobs} workers")
    done = Parallel(n_jobs=jobs, verbose=5 if cfg.progress else 0)(
        delayed(_evolve_one)(training_set, seeds[k], cfg, checkpoints[k]) for k in todo
    )
    for k, ev in zip(todo, done):
        out[k] = ev
    return out, resumed


def _bar(cfg, total, desc):
    if not cfg.progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr)


@dataclass
class ReproduceResult:
    config: ReproduceConfig
    results: dict
    plant: object = field(repr=False)
    value_function: object = field(repr=False)
    training_set: object = field(repr=False)
    evolved: list = field(repr=False)
    evaluation_states: np.ndarray = field(repr=False)
    heldout_states: np.ndarray = field(repr=False)


def reproduce(benchmark: str, *, quick: bool = False, write: bool = True, **kwargs) -> ReproduceResult:
    """Run the paper's experiment for one benchmark; see :class:`ReproduceConfig` for the arguments."""
    cfg = ReproduceConfig.make(benchmark, quick=quick, **kwargs).validated()
    timings: dict[str, float] = {}
    t_start = time.perf_counter()

    plant = get_plant(cfg.benchmark)
    t0 = time.perf_counter()
    vf = fuzzy_v_iteration(plant)
    timings["value_iteration"] = time.perf_counter() - t0
    _log(cfg, f"V-iteration: {vf.iterations} sweeps, converged={vf.converged} ({timings['value_iteration']:.2f} s)")

    t0 = time.perf_counter()
    ts = make_training_set(plant, vf, weighting=cfg.weighting)
    timings["training_set"] = time.perf_counter() - t0

    seeds = [proxy_seed(cfg.seed, k) for k in range(cfg.proxies)]
    t0 = time.perf_counter()
    evolved, resumed = _evolve_all(ts, seeds, cfg)
    timings["evolution"] = time.perf_counter() - t0

    X_eval, X_held = evaluation_states(plant, cfg.sims, cfg.seed)
    X_all = np.vstack([X_eval, X_held])
    split = cfg.sims

    t0 = time.perf_counter()
    base = evaluate_policy(plant, BaselinePolicy(plant, vf), X_all, keep=cfg.ceiling)
    fine = action_grid(plant, cfg.grid_points)
    proxies_out, hybrid_grid_runs = [], []
    bar = _bar(cfg, len(evolved), "evaluating")
    for ev in evolved:
        policies = {
            "Raw": RawPolicy(plant, ev.proxy),
            "Hybrid": HybridPolicy(plant, ev.proxy, vf, ts.states, ev.fitted),
            "HybridGrid": HybridPolicy(plant, ev.proxy, vf, ts.states, ev.fitted, actions=fine),
        }
        # the ceiling starts from the best proxy's HybridGrid runs: keep them rather than simulate again
        evals = {m: evaluate_policy(plant, p, X_all, base.returns, keep=cfg.ceiling and m == "HybridGrid")
                 for m, p in policies.items()}
        proxies_out.append(_proxy_record(ev, evals, split))
        hybrid_grid_runs.append(evals["HybridGrid"].trajectories)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    timings["evaluation"] = time.perf_counter() - t0

    best = int(np.argmax([p["methods"]["HybridGrid"]["average_pr"] for p in proxies_out]))
    ceiling = None
    if cfg.ceiling:
        t0 = time.perf_counter()
        ceiling = _ceiling(plant, X_all, base, hybrid_grid_runs[best], split, cfg)
        timings["ceiling"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    results = {
        "format": RESULTS_FORMAT,
        "version": RESULTS_VERSION,
        "benchmark": cfg.benchmark,
        "state_names": list(plant.state_names),
        "action_names": list(plant.action_names),
        "n_sims": cfg.sims,
        "config": asdict(cfg),
        "plant_params": dict(plant.params),
        "value_function": {
            "iterations": vf.iterations,
            "converged": vf.converged,
            "gamma": vf.gamma,
            "epsilon": vf.epsilon,
            "grid": list(vf.grid.counts),
        },
        "initial_states": X_eval.tolist(),
        "heldout_initial_states": X_held.tolist(),
        "baseline": _split_summary(base.returns, base.pr, split),
        "proxies": proxies_out,
        "best": best,
        "median": _median_summary(proxies_out),
        "paper": PAPER_RESULTS[cfg.benchmark],
        "timings": timings,
        # proxies loaded from checkpoints of an earlier run instead of evolved (timings then exclude them)
        "resumed_proxies": resumed,
    }
    if ceiling is not None:
        results["ceiling"] = ceiling
    out = ReproduceResult(cfg, results, plant, vf, ts, evolved, X_eval, X_held)
    if write and cfg.out is not None:
        from .report import write_report

        write_report(out, Path(cfg.out))
        _log(cfg, f"wrote {cfg.out}")
    return out


def _ceiling(plant, X_all, base, best_hybrid_grid, split: int, cfg: ReproduceConfig) -> dict:
    """The optimal-control ceiling on both sets, started from the Baseline's and the best HybridGrid's runs."""
    _log(cfg, "optimal-control ceiling (direct multiple shooting)")
    oc = optimal_control(plant, X_all, [base.trajectories, best_hybrid_grid], jobs=cfg.jobs, progress=cfg.progress)
    out = _split_summary(oc.returns, performance_ratio(base.returns, oc.returns), split)
    out["improved"] = float(np.mean(oc.start >= 0))
    out["method"] = "direct multiple shooting (IPOPT), continuous actions, from the Baseline and best HybridGrid runs"
    return out


def _summary(returns: np.ndarray, pr: np.ndarray) -> dict:
    # the median P_r sits beside the paper's average: a few runs near the goal dominate the average
    return {
        "average_return": float(np.mean(returns)),
        "average_pr": float(np.mean(pr)),
        "median_pr": float(np.median(pr)),
        "returns": returns.tolist(),
        "pr": pr.tolist(),
    }


def _split_summary(returns: np.ndarray, pr: np.ndarray, split: int) -> dict:
    """Summary of the evaluation set (the first ``split`` runs) with the held-out set under "heldout"."""
    return {**_summary(returns[:split], pr[:split]), "heldout": _summary(returns[split:], pr[split:])}


def _proxy_record(ev: EvolvedProxy, evals: dict, split: int) -> dict:
    from ..export.sympy import to_sympy

    return {
        "seed": ev.seed,
        "expression": str(to_sympy(ev.proxy.expression)),
        "expression_graph": ev.proxy.to_dict(),
        "coverage": ev.coverage,
        "fitness": ev.fitness,
        "iterations": ev.iterations,
        "stopped_by": ev.stopped_by,
        "seconds": ev.seconds,
        "methods": {m: _split_summary(e.returns, e.pr, split) for m, e in evals.items()},
    }


def _median_summary(proxies: list[dict]) -> dict:
    out = {"coverage": float(np.median([p["coverage"] for p in proxies]))}
    for m in METHODS:
        out[m] = {
            key: float(np.median([p["methods"][m][key] for p in proxies])) for key in ("average_return", "average_pr")
        }
        out[m]["heldout"] = {
            key: float(np.median([p["methods"][m]["heldout"][key] for p in proxies]))
            for key in ("average_return", "average_pr")
        }
    return out
