"""The schema of ``results.json`` written by ``reproduce`` and its validator (no extra dependency)."""

from __future__ import annotations

import numbers

__all__ = ["validate_results"]

_METHOD_FIELDS = {"average_return": numbers.Real, "average_pr": numbers.Real}


def _need(obj, key, kind, where):
    if not isinstance(obj, dict) or key not in obj:
        raise ValueError(f"results.json: missing field {where}{key}")
    value = obj[key]
    if kind is numbers.Real:
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise ValueError(f"results.json: {where}{key} must be {getattr(kind, '__name__', kind)}, got {type(value).__name__}")
    return value


def validate_results(data: dict) -> dict:
    """Raise ``ValueError`` naming the first field that is missing or of the wrong type; return ``data``."""
    from .reproduce import METHODS, RESULTS_FORMAT, RESULTS_VERSION

    if _need(data, "format", str, "") != RESULTS_FORMAT:
        raise ValueError(f"results.json: format must be {RESULTS_FORMAT!r}")
    if _need(data, "version", int, "") != RESULTS_VERSION:
        raise ValueError(f"results.json: unsupported version {data['version']!r}")
    _need(data, "benchmark", str, "")
    names = _need(data, "state_names", list, "")
    n = _need(data, "n_sims", int, "")
    states = _need(data, "initial_states", list, "")
    if len(states) != n or any(not isinstance(s, list) or len(s) != len(names) for s in states):
        raise ValueError(f"results.json: initial_states must be {n} rows of {len(names)} numbers")
    _need(_need(data, "baseline", dict, ""), "average_return", numbers.Real, "baseline.")
    proxies = _need(data, "proxies", list, "")
    if not proxies:
        raise ValueError("results.json: proxies is empty")
    for k, p in enumerate(proxies):
        where = f"proxies[{k}]."
        _need(p, "seed", int, where)
        _need(p, "expression", str, where)
        _need(p, "coverage", numbers.Real, where)
        _need(p, "fitness", numbers.Real, where)
        methods = _need(p, "methods", dict, where)
        for m in METHODS:
            rec = _need(methods, m, dict, where + "methods.")
            for key, kind in _METHOD_FIELDS.items():
                _need(rec, key, kind, f"{where}methods.{m}.")
    best = _need(data, "best", int, "")
    if not 0 <= best < len(proxies):
        raise ValueError(f"results.json: best = {best} is not an index into proxies ({len(proxies)})")
    _need(data, "timings", dict, "")
    if "ceiling" in data:  # optional: the optimal-control ceiling of `--ceiling`
        ceiling = _need(data, "ceiling", dict, "")
        for where, rec in (("ceiling.", ceiling), ("ceiling.heldout.", _need(ceiling, "heldout", dict, "ceiling."))):
            for key, kind in _METHOD_FIELDS.items():
                _need(rec, key, kind, where)
    return data
