"""Command line: ``casadi-sngp reproduce {pendulum,magman} [...]`` and ``casadi-sngp value ...``."""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _int_at_least(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
            raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
        return value

    return parse


_positive = _int_at_least(1)
_nonneg = _int_at_least(0)


def _parser() -> argparse.ArgumentParser:
    from .plants import PLANTS

    p = argparse.ArgumentParser(prog="casadi-sngp", description="Symbolic proxies of value functions (CDC 2016 method).")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="reproduce the paper's Table III (pendulum) or IV (magman)")
    r.add_argument("benchmark", choices=sorted(PLANTS))
    r.add_argument("--proxies", type=_positive, help="number of proxies to evolve (default 10)")
    r.add_argument("--iterations", type=_positive, help="SNGP iterations per proxy (default 20000; the paper: 5000)")
    r.add_argument("--sims", type=_positive, help="initial states per evaluation set (default 50)")
    r.add_argument("--seed", type=_nonneg, default=0, help="master seed (default 0)")
    r.add_argument("--jobs", type=_positive, help="parallel workers for the evolution and the ceiling (default: one per core)")
    r.add_argument("--time-limit", type=float, help="seconds per SNGP run (default 300)")
    r.add_argument("--head-fraction", type=float, help="share of SNGP function nodes in the head (default 0; the paper: 0.5)")
    r.add_argument("--selection", choices=["depthwise", "uniform"], help="SNGP node selection (default depthwise)")
    r.add_argument("--features", choices=["affine", "periodic"], help="what SNGP searches on (default affine)")
    r.add_argument("--restart-after", type=_positive, help="restart SNGP after this many iterations without gain")
    r.add_argument("--move-best", choices=["left", "right"],
                   help="copy the best expression to the start/end of the population every 50 iterations (default off)")
    r.add_argument("--tune-constants", type=_nonneg, metavar="ROUNDS",
                   help="hill-climb each proxy's constants for ROUNDS rounds after SNGP (default 0: off)")
    r.add_argument("--weighting", choices=["inverse_square", "inverse", "uniform"],
                   help="sample weights of the fitness: 1/d² (the paper), 1/d (default) or uniform")
    r.add_argument("--out", default=None, help="output directory (default runs/<benchmark>)")
    r.add_argument("--quick", action="store_true", help="small budget for a first look (2 proxies, 300 iterations)")
    r.add_argument("--no-progress", action="store_true", help="no progress output")
    r.add_argument("--ceiling", action="store_true",
                   help="also compute the optimal-control ceiling by direct multiple shooting (minutes)")
    r.add_argument("--no-resume", action="store_true",
                   help="evolve every proxy anew instead of loading those checkpointed in --out by an earlier run")
    v = sub.add_parser("value", help="compute and save a value function by fuzzy V-iteration")
    v.add_argument("benchmark", choices=sorted(PLANTS))
    v.add_argument("--method", choices=["plain", "policy"], default="plain")
    v.add_argument("--out", default=None, help="NPZ file (default <benchmark>_value.npz)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "reproduce":
            return _reproduce(args)
        return _value(args)
    except ValueError as exc:
        print(f"casadi-sngp: error: {exc}", file=sys.stderr)
        return 2


def _reproduce(args) -> int:
    from .experiment.reproduce import reproduce
    from .experiment.report import format_table

    out = args.out or f"runs/{args.benchmark}"
    run = reproduce(
        args.benchmark,
        quick=args.quick,
        proxies=args.proxies,
        iterations=args.iterations,
        sims=args.sims,
        seed=args.seed,
        jobs=args.jobs,
        time_limit=args.time_limit,
        head_fraction=args.head_fraction,
        selection=args.selection,
        features=args.features,
        restart_after=args.restart_after,
        move_best=args.move_best,
        tune_constants=args.tune_constants,
        weighting=args.weighting,
        out=out,
        resume=not args.no_resume,
        ceiling=args.ceiling,
        progress=not args.no_progress,
    )
    print(format_table(run.results))
    print(f"artifacts in {out}/")
    return 0


def _value(args) -> int:
    from .plants import get_plant
    from .value import fuzzy_v_iteration

    plant = get_plant(args.benchmark)
    vf = fuzzy_v_iteration(plant, method=args.method)
    path = vf.save(args.out or f"{args.benchmark}_value.npz")
    print(f"{vf!r}\nsaved {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
