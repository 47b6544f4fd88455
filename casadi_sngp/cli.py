"""Command line: ``casadi-sngp reproduce {pendulum,magman} [...]`` and ``casadi-sngp value ...``."""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    from ._settings import add_arguments
    from .experiment.config import REPRODUCTION_SNGP, ReproduceConfig
    from .plants import PLANTS
    from .sngp.config import SNGPConfig

    p = argparse.ArgumentParser(prog="casadi-sngp", description="Symbolic proxies of value functions (CDC 2016 method).")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="reproduce the paper's Table III (pendulum) or IV (magman)")
    r.add_argument("benchmark", choices=sorted(PLANTS))
    # every option comes from a field of the settings objects: adding a setting adds its option
    add_arguments(r, ReproduceConfig, defaults=ReproduceConfig("pendulum"), title="run")
    add_arguments(r, SNGPConfig, defaults=REPRODUCTION_SNGP, title="SNGP search")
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
    from ._settings import given_arguments
    from .experiment.config import ReproduceConfig
    from .experiment.report import format_table
    from .experiment.reproduce import reproduce
    from .sngp.config import SNGPConfig

    settings = {**given_arguments(args, ReproduceConfig), **given_arguments(args, SNGPConfig)}
    settings.setdefault("out", f"runs/{args.benchmark}")
    run = reproduce(args.benchmark, **settings)
    print(format_table(run.results))
    print(f"artifacts in {settings['out']}/")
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
