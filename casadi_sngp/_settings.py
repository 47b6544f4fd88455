"""Typed settings objects: one frozen dataclass field per option, its help text in the field's metadata.

A settings class declares every option once, with :func:`setting`; from those declarations come the
command-line options (:func:`add_arguments`, :func:`given_arguments`), the plain-JSON form
(:func:`settings_to_dict`) and the "did you mean" check of keyword arguments (:func:`build`).
Adding an option to a command is adding one field.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any, Callable, Sequence

from ._checks import check_kwargs

__all__ = ["setting", "add_arguments", "given_arguments", "settings_to_dict", "build", "cli_fields"]


def setting(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    flag: str | None = None,
    parse: Callable[[str], Any] | None = None,
    choices: Sequence[Any] | None = None,
    metavar: str | None = None,
    cli: bool = True,
    default_factory: Callable[[], Any] | None = None,
) -> Any:
    """A dataclass field carrying what the CLI and the docs need: ``help``, the ``flag`` (default
    ``--name-with-dashes``), how to ``parse`` its text, its ``choices``; ``cli=False`` keeps it off
    the command line."""
    meta = {"help": help, "flag": flag, "parse": parse, "choices": tuple(choices) if choices else None,
            "metavar": metavar, "cli": cli}
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def cli_fields(cls) -> list[dataclasses.Field]:
    """The fields of settings class ``cls`` that appear on the command line."""
    return [f for f in dataclasses.fields(cls) if f.metadata.get("cli", False)]


def _negated(f: dataclasses.Field) -> bool:
    """A switch that is on by default appears as ``--no-<name>``."""
    return f.metadata.get("parse") is bool and f.default is True


def _flag(f: dataclasses.Field) -> str:
    if f.metadata.get("flag"):
        return f.metadata["flag"]
    return ("--no-" if _negated(f) else "--") + f.name.replace("_", "-")


def _default_text(value) -> str:
    if isinstance(value, (tuple, list)):
        return ",".join(str(v) for v in value)
    return "off" if value is None else str(value)


def add_arguments(parser: argparse.ArgumentParser, cls, *, defaults=None, title: str | None = None) -> None:
    """Add one option per CLI field of ``cls``. Every option defaults to None ("not given"), so the
    settings object's own default (or ``defaults``, an instance, for the help text) applies."""
    group = parser.add_argument_group(title) if title else parser
    shown = defaults if defaults is not None else None
    for f in cli_fields(cls):
        meta = f.metadata
        kwargs: dict[str, Any] = {"dest": f.name, "default": None}
        if meta.get("parse") is bool:
            kwargs["action"] = "store_true"
        else:
            if meta.get("parse") is not None:
                kwargs["type"] = meta["parse"]
            if meta.get("choices"):
                kwargs["choices"] = list(meta["choices"])
            if not meta.get("choices"):
                kwargs["metavar"] = meta.get("metavar") or _flag(f).lstrip("-").replace("-", "_").upper()
        text = meta.get("help", "")
        if shown is not None and meta.get("parse") is not bool and "default" not in text:
            text += f" (default {_default_text(getattr(shown, f.name))})"
        kwargs["help"] = text.replace("%", "%%")
        group.add_argument(_flag(f), **kwargs)


def given_arguments(namespace: argparse.Namespace, cls) -> dict[str, Any]:
    """The CLI fields of ``cls`` that were given on the command line (a store_true flag: when set)."""
    out = {}
    for f in cli_fields(cls):
        value = getattr(namespace, f.name, None)
        if value is None or (f.metadata.get("parse") is bool and value is False):
            continue
        out[f.name] = (not value) if _negated(f) else value
    return out


def settings_to_dict(obj) -> dict[str, Any]:
    """Plain JSON of a settings object (nested settings objects become nested dicts, tuples lists)."""
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            value = settings_to_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return out


def build(cls, where: str, kwargs: dict[str, Any]):
    """``cls(**kwargs)`` with unknown names rejected by a "did you mean" hint."""
    check_kwargs(kwargs, [f.name for f in dataclasses.fields(cls)], where)
    return cls(**kwargs)


# ----------------------------------------------------------------------------- parsers of option text
def _integer(text: str) -> int:
    """An integer's text, also in scientific notation when the number is whole (``1e6``)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value.is_integer()):
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return int(value)


def int_at_least(minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = _integer(text)
        if value < minimum:
            what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
            raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)


def number(text: str) -> float:
    """A float option; the settings object's own validation says which values it takes."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def rate_value(text: str) -> float | str:
    """``--rate-penalty``: a number, or ``auto`` (chosen on the training stream)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or auto, got {text!r}") from None


def names(text: str) -> tuple[str, ...]:
    """A comma-separated list of names (``add,sub,mul``)."""
    return tuple(part.strip() for part in text.split(",") if part.strip())


def numbers(text: str) -> tuple[float, ...]:
    """A comma-separated list of numbers (``-1,0.5,2``)."""
    return tuple(number(part) for part in names(text))
