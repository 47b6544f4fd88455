"""The memory fuzzy V-iteration needs on a grid, checked against this machine before any work.

A grid of N = Π B_j states over n state dimensions, with M actions, holds (8-byte floats; φ's
indices are 4 bytes while a matrix has fewer than 2³¹ entries, else 8):

- the grid points, ``8·N·n`` bytes, and the next state of every state under every action, ``8·N·M·n``;
  computing them passes the plant every (state, action) pair, ``8·N·M·(n + n_u)`` more;
- the rewards, ``8·N·M``;
- φ of every next state, one sparse matrix per action with 2ⁿ entries a row (fewer only where a next
  state falls on a grid line): ``M·(N·2ⁿ·(8 + 4) + 4·(N + 1))``, and while one action's matrix is
  built its row and column indices and weights, ``24·N·2ⁿ``;
- per sweep the Q-values, ``16·N·M`` (the M columns and their stack), and θ, the new θ and their
  difference, ``24·N``; the residuals are one float a sweep.

:func:`grid_memory` is the largest of the three phases (transitions, basis, sweeps);
:func:`check_grid_fits` refuses a grid that does not fit, naming the most points per axis that do.
The policy method's sparse LU factorisation needs more, by a fill-in that depends on the dynamics:
that is not counted, so a grid that passes may still not fit, but one refused would certainly not.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

__all__ = ["FALLBACK_MEMORY", "GridMemoryError", "physical_memory", "memory_limit", "grid_memory",
           "largest_grid", "check_grid_fits", "format_bytes"]

#: the memory assumed where the operating system does not say (os.sysconf)
FALLBACK_MEMORY = 64 * 2**30


class GridMemoryError(ValueError):
    """A V-iteration grid that cannot fit in memory: one line naming its need and the largest grid that fits."""


def physical_memory() -> int:
    """This machine's physical memory in bytes (:data:`FALLBACK_MEMORY` where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return FALLBACK_MEMORY


def memory_limit() -> int:
    """The memory this process may use: the smallest of the physical memory, its address-space limit
    (``ulimit -v``) and its control group's ``memory.max`` (cgroup v2), in bytes."""
    limits = [physical_memory()]
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY and soft > 0:
            limits.append(int(soft))
    except (ImportError, ValueError, OSError):
        pass
    try:
        # a few bytes from the kernel's own file system; "max" means no limit
        with open("/sys/fs/cgroup/memory.max", "rb") as fh:
            text = fh.read(64).strip()
        if text.isdigit() and int(text) > 0:
            limits.append(int(text))
    except OSError:
        pass
    return min(limits)


def _counts(counts: Sequence[int]) -> tuple[int, ...]:
    counts = tuple(counts)
    if not counts or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 1 for c in counts):
        raise ValueError(f"grid counts must be positive integers, one per state dimension; got {counts!r}")
    return counts


def grid_memory(counts: Sequence[int], n_actions: int, action_dims: int = 1) -> int:
    """Bytes fuzzy V-iteration needs at least on a grid of ``counts`` points per state dimension.

    Parameters
    ----------
    counts : sequence of int
        Grid points per state dimension (B_1, ..., B_n).
    n_actions : int
        The plant's number of discrete actions M.
    action_dims : int, default 1
        The plant's action dimension n_u (the (state, action) pairs handed to the plant).

    Returns
    -------
    int
        The largest of the phases of the module docstring, in bytes.
    """
    counts = _counts(counts)
    if isinstance(n_actions, bool) or not isinstance(n_actions, int) or n_actions < 1:
        raise ValueError(f"n_actions must be a positive integer; got {n_actions!r}")
    n, M, N = len(counts), n_actions, math.prod(counts)
    K = 2**n
    index = 4 if N * K < 2**31 else 8
    points, next_states, rewards = 8 * N * n, 8 * N * M * n, 8 * N * M
    phi = M * (N * K * (8 + index) + index * (N + 1))
    transitions = points + next_states + 8 * N * M * (n + action_dims)
    basis = points + next_states + rewards + phi + 24 * N * K
    sweeps = next_states + rewards + phi + 16 * N * M + 24 * N
    return max(transitions, basis, sweeps)


def largest_grid(n_dims: int, n_actions: int, memory: int, action_dims: int = 1) -> int:
    """The most points per axis of an ``n_dims``-D grid that fit in ``memory`` bytes (1 if not even 2 do).

    Parameters
    ----------
    n_dims : int
        State dimensions n.
    n_actions : int
        Discrete actions M.
    memory : int
        Bytes available.
    action_dims : int, default 1
        The action dimension n_u.

    Returns
    -------
    int
    """
    if grid_memory((2,) * n_dims, n_actions, action_dims) > memory:
        return 1
    lo, hi = 2, 4
    while grid_memory((hi,) * n_dims, n_actions, action_dims) <= memory:
        lo, hi = hi, hi * 2
    while lo < hi - 1:  # lo fits, hi does not
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if grid_memory((mid,) * n_dims, n_actions, action_dims) <= memory else (lo, mid)
    return lo


def format_bytes(n: float) -> str:
    """``n`` bytes in decimal units, three significant digits (``format_bytes(1.24e11) == "124 GB"``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


def _grid_text(counts: tuple[int, ...]) -> str:
    return f"{counts[0]}^{len(counts)}" if len(set(counts)) == 1 and len(counts) > 1 else "x".join(map(str, counts))


def check_grid_fits(counts: Sequence[int], n_actions: int, *, action_dims: int = 1, memory: int | None = None,
                    what: str = "fuzzy V-iteration") -> int:
    """Refuse a grid whose V-iteration cannot fit in ``memory`` (default :func:`memory_limit`).

    Parameters
    ----------
    counts : sequence of int
        Grid points per state dimension.
    n_actions : int
        Discrete actions M.
    action_dims : int, default 1
        The action dimension n_u.
    memory : int, optional
        Bytes available (default: :func:`memory_limit`).
    what : str, default "fuzzy V-iteration"
        What needs the grid, for the message.

    Returns
    -------
    int
        The bytes the grid needs (:func:`grid_memory`), when it fits.

    Raises
    ------
    GridMemoryError
        One line: the grid, what it needs, the memory here and the most points per axis that fit.
    """
    counts = _counts(counts)
    limit = memory_limit() if memory is None else int(memory)
    need = grid_memory(counts, n_actions, action_dims)
    if need <= limit:
        return need
    best = largest_grid(len(counts), n_actions, limit, action_dims)
    fits = (f"at most {best} points per axis fit" if best >= 2 else "not even 2 points per axis fit")
    raise GridMemoryError(f"{what} on a {_grid_text(counts)} grid ({math.prod(counts)} states, {n_actions} actions) "
                          f"needs at least {format_bytes(need)} of memory; {fits} in the {format_bytes(limit)} here")
