"""Names of states, actions and expression variables: identifiers of a documented pattern.

A name travels into SymPy symbols, the ``expression`` strings of ``results.json`` (which users parse),
LaTeX, C and JSON files, so it must be harmless in all of them: it matches :data:`NAME_PATTERN`
(a letter, then up to 31 letters, digits or underscores) and is none of :data:`RESERVED_NAMES`
(Python keywords, and the SymPy names that the printed expressions use or that ``parse_expr``'s
number handling calls, which a variable of that name would shadow). Plants, the JSON expression
format, proxies, checkpoints and results all check names with :func:`check_names`.

A plant's name is also a folder name (a run goes to ``runs/<name>`` by default) and a file's prefix, so
it matches :data:`PLANT_NAME_PATTERN` (:func:`check_plant_name`): a letter or digit, then letters,
digits, ``_``, ``-`` or ``.``; no separator, no ``..``, no newline — it cannot name a path outside the
folder it is joined to.
"""

from __future__ import annotations

import keyword
import re

__all__ = ["NAME_PATTERN", "RESERVED_NAMES", "PLANT_NAME_PATTERN", "check_name", "check_names", "check_plant_name"]

NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,31}$"
_NAME = re.compile(NAME_PATTERN)

#: the functions and atoms ``str(to_sympy(...))`` prints, the constructors ``sympy.parse_expr`` emits for
#: numbers, and SymPy's one-letter / constant singletons (E = e, I = √-1, pi, oo, zoo, nan)
_SYMPY_RESERVED = ("Abs", "And", "Or", "Not", "ITE", "Piecewise", "Min", "Max", "exp", "log", "sin", "sqrt",
                   "Float", "Integer", "Rational", "Symbol", "E", "I", "pi", "oo", "zoo", "nan")
RESERVED_NAMES = frozenset(keyword.kwlist) | frozenset(_SYMPY_RESERVED)


def check_name(name, what: str = "name") -> str:
    """``name`` if it is a valid identifier (:data:`NAME_PATTERN`, not reserved); else ``ValueError``."""
    # fullmatch: with match, "$" would accept a name ending in a newline
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        shown = repr(name) if len(repr(name)) <= 60 else repr(name)[:57] + "..."
        raise ValueError(f"{what} {shown} is not a valid name: names must match {NAME_PATTERN} "
                         "(a letter, then up to 31 letters, digits or underscores)")
    if name in RESERVED_NAMES:
        raise ValueError(f"{what} {name!r} is reserved (a Python keyword or a SymPy name the printed expressions "
                         "use); choose another name")
    return name


PLANT_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
_PLANT_NAME = re.compile(PLANT_NAME_PATTERN)


def check_plant_name(name) -> str:
    """``name`` if it is a valid plant name (:data:`PLANT_NAME_PATTERN`: safe as a folder name); else a
    one-line ``ValueError``.

    Parameters
    ----------
    name : str
        The plant's name, e.g. ``"double_integrator"`` or ``"gym-pendulum"``.

    Returns
    -------
    str
        ``name``, unchanged.
    """
    if not isinstance(name, str) or not _PLANT_NAME.fullmatch(name) or ".." in name:
        shown = repr(name) if len(repr(name)) <= 60 else repr(name)[:57] + "..."
        raise ValueError(f"plant name {shown} is not a valid plant name: it must match {PLANT_NAME_PATTERN} "
                         "(a letter or digit, then up to 63 letters, digits, '_', '-' or '.'; no '..'), since it "
                         "names the run's folder")
    return name


def check_names(names, what: str = "name") -> tuple[str, ...]:
    """Every name valid (:func:`check_name`, reported as ``what[k]``) and no name twice; the names as a tuple."""
    names = tuple(names)
    for k, name in enumerate(names):
        check_name(name, f"{what}[{k}]")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{what} must be unique; duplicated: {dup}")
    return names
