"""How a plant's CasADi functions are evaluated on batches of rows: one cache object per plant.

A :class:`~casadi_sngp.plants.Plant` is a frozen description; evaluating its ``transition`` and
``reward_function`` fast needs state that grows with use — mapped CasADi Functions, their zero-copy
buffers, compiled C. That state lives in one :class:`CompiledFunctions` per plant (``plant.compiled``,
left out of the plant's comparisons and hash). Two backends:

* CasADi's virtual machine: ``Function.map`` called in place on the NumPy arrays through
  ``Function.buffer()``; single-threaded; always available;
* compiled C (:mod:`casadi_sngp.plants._batched`): CasADi generates C for the SX function, a small
  driver loops over the rows, the system C compiler builds it once per distinct function and ctypes
  calls it — one C loop over all rows on the calling thread (the call releases the GIL). In our runs
  bit-identical to the virtual machine (same libm, ``-ffp-contract=off``). Parallelism comes from the
  process level (joblib workers), not from threads inside a batch.

Which one runs is the one module-level setting :data:`JIT` (a :class:`JitSettings`, read at every
call; ``CASADI_SNGP_JIT`` sets its initial mode). ``CASADI_SNGP_THREADS``, the thread count of a native
pool that has been removed, is ignored: it only ever changed speed, never a result.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

from . import _batched

__all__ = ["JIT", "JitSettings", "CompiledFunctions"]

_NEVER = ("0", "off", "false", "no", "never", "")


@dataclass
class JitSettings:
    """When a plant's batched evaluation uses compiled C instead of CasADi's virtual machine.

    Parameters
    ----------
    mode : str
        "auto" (default): compile once a plant has pushed ``after`` rows of a function through the
        virtual machine (so one-off evaluations such as V-iteration's grid never pay the ~0.2 s compile;
        long runs get code 3-5x faster on one thread), and silently keep the virtual machine if
        compilation fails (no compiler, bad flags). "1" (or any other value): compile at once and raise
        ``RuntimeError`` if that is impossible. "0" (also "off", "false", "no", "never"): never compile.
    after : int
        Rows per function on the virtual machine before "auto" compiles.
    flags : tuple of str
        Compiler flags; the compiler is ``$CC`` (default ``cc``). ``-ffp-contract=off`` (no fused
        multiply-add) keeps the compiled results equal to the virtual machine's.
    """

    mode: str = "auto"
    after: int = 100_000
    flags: tuple[str, ...] = ("-O2", "-ffp-contract=off")

    def resolved_mode(self) -> str:
        """The mode as one of "never", "auto" and "always"."""
        mode = str(self.mode).strip().lower()
        if mode in _NEVER:
            return "never"
        return "auto" if mode == "auto" else "always"

    @contextmanager
    def override(self, **changes) -> Iterator[JitSettings]:
        """Change some settings inside a ``with`` block, restored afterwards.

        Parameters
        ----------
        **changes
            New values of ``mode``, ``after`` or ``flags``.

        Yields
        ------
        JitSettings
            This object, changed.
        """
        names = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise TypeError(f"unknown JIT setting {unknown[0]!r}; known: {', '.join(sorted(names))}")
        saved = replace(self)
        for name, value in changes.items():
            setattr(self, name, value)
        try:
            yield self
        finally:
            for name in names:
                setattr(self, name, getattr(saved, name))


#: the process's JIT setting, read at every batched call of every plant; the environment variable
#: CASADI_SNGP_JIT gives its initial mode ("auto", "1" or "0")
JIT = JitSettings(mode=os.environ.get("CASADI_SNGP_JIT", "auto"))


class _BufferedCall:
    """A CasADi Function evaluated in place on NumPy memory (``Function.buffer``); a lock keeps
    concurrent callers from sharing the buffer."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._buf, self._eval = fn.buffer()
        self._lock = threading.Lock()

    def __call__(self, out: np.ndarray, *args: np.ndarray) -> None:
        with self._lock:
            for i, a in enumerate(args):
                self._buf.set_arg(i, memoryview(a))
            self._buf.set_res(0, memoryview(out))
            self._eval()


@dataclass
class _Entry:
    """What one key has built so far."""

    mapped: ca.Function | None = None
    buffered: _BufferedCall | None = None
    compiled: _batched.BatchedC | None = None
    compile_tried: bool = False


class CompiledFunctions:
    """The evaluators of one plant's CasADi functions, built on first use and kept.

    Keyed by ``(function name, rows)``: per function of the plant (``"transition"``, ``"reward"``, the
    names the plant gives them) and batch size n, the function mapped over n rows for CasADi's virtual
    machine, its zero-copy buffer and the compiled C call (one library serves every n, see
    :func:`casadi_sngp.plants._batched.compile_batched`). Besides, per function name, the rows
    evaluated on the virtual machine so far (what "auto" counts).

    Pickling gives an empty cache (ctypes handles cannot cross processes, and the receiving process
    rebuilds what it uses) that keeps the row counts, so a plant that has earned compilation compiles
    in a joblib worker at its first batch.

    Parameters
    ----------
    settings : JitSettings, optional
        This cache's own JIT setting; None (default) reads the module-level :data:`JIT` at every call.
    """

    def __init__(self, settings: JitSettings | None = None):
        self.settings = settings
        self._entries: dict[tuple[str, int], _Entry] = {}
        self._vm_rows: dict[str, int] = {}

    def __reduce__(self):
        return (_restore, (self.settings, dict(self._vm_rows)))

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, key) -> bool:
        return key in self._entries

    def keys(self) -> list[tuple[str, int]]:
        """The ``(function name, rows)`` keys built so far."""
        return list(self._entries)

    def vm_rows(self, name: str) -> int:
        """Rows of a function evaluated on CasADi's virtual machine so far (what "auto" counts).

        Parameters
        ----------
        name : str
            The function's name, e.g. ``"transition"``.

        Returns
        -------
        int
        """
        return self._vm_rows.get(name, 0)

    def compiled_call(self, fn: ca.Function, n: int) -> _batched.BatchedC | None:
        """The compiled C call of ``fn`` for ``n`` rows if one has been built.

        Parameters
        ----------
        fn : casadi.Function
            A function of the plant.
        n : int
            The batch size.

        Returns
        -------
        BatchedC or None
            None where nothing was compiled (virtual machine, or compilation failed under "auto").
        """
        entry = self._entries.get((fn.name(), n))
        return None if entry is None else entry.compiled

    def clear(self) -> None:
        """Forget every evaluator and row count."""
        self._entries.clear()
        self._vm_rows.clear()

    def _entry(self, fn: ca.Function, n: int) -> _Entry:
        return self._entries.setdefault((fn.name(), n), _Entry())

    def mapped(self, fn: ca.Function, n: int) -> ca.Function:
        """``fn`` mapped serially over ``n`` columns, built once per key.

        Parameters
        ----------
        fn : casadi.Function
            A function of the plant.
        n : int
            The batch size.

        Returns
        -------
        casadi.Function
            ``fn.map(n, "serial")``, or ``fn`` itself for n = 1.
        """
        entry = self._entry(fn, n)
        if entry.mapped is None:
            entry.mapped = fn.map(n, "serial") if n > 1 else fn
        return entry.mapped

    def _compiled(self, fn: ca.Function, n: int, mode: str, flags: tuple[str, ...]) -> _batched.BatchedC | None:
        """The compiled batched ``fn`` for ``n`` rows, or None (virtual machine) if it cannot be had
        under "auto"; a failure remembered under "auto" is tried (and raised) again under "always"."""
        entry = self._entry(fn, n)
        if entry.compile_tried and (entry.compiled is not None or mode == "auto"):
            return entry.compiled
        compiled = None
        if _batched.supported(fn):
            try:
                compiled = _batched.compile_batched(fn, flags)
            except RuntimeError:
                if mode != "auto":
                    raise
        entry.compiled, entry.compile_tried = compiled, True
        return compiled

    def evaluate(self, fn: ca.Function, n_out: int, *args: np.ndarray) -> np.ndarray:
        """``fn`` on the rows of ``args``: an (n, n_out) array.

        Compiled C when the JIT setting allows it (one C loop over the rows, on the NumPy memory);
        otherwise CasADi's virtual machine with a reusable zero-copy buffer (no NumPy -> DM -> NumPy
        conversions). Arguments of unusual shapes (e.g. one action row for all states) are left to
        CasADi's own broadcasting.

        Parameters
        ----------
        fn : casadi.Function
            A function of the plant, with dense column-vector inputs.
        n_out : int
            The length of its output 0.
        *args : numpy.ndarray
            One (n, size of input k) array per input.

        Returns
        -------
        numpy.ndarray
            Row i is ``fn`` of row i of every argument.
        """
        settings = JIT if self.settings is None else self.settings
        n = args[0].shape[0]
        args = tuple(np.ascontiguousarray(a, dtype=float) for a in args)
        if any(a.ndim != 2 or a.shape[0] != n or a.shape[1] != fn.size1_in(i) for i, a in enumerate(args)):
            out = self.mapped(fn, n)(*(a.T for a in args))
            return np.asarray(out).reshape(n_out, n).T
        mode = settings.resolved_mode()
        jit = mode == "always"
        if mode == "auto":
            done = self._vm_rows.get(fn.name(), 0)
            jit = done >= settings.after
            if not jit:
                self._vm_rows[fn.name()] = done + n
        out = np.empty((n, n_out))
        compiled = self._compiled(fn, n, mode, tuple(settings.flags)) if jit else None
        if compiled is not None:
            compiled(out, *args)  # rows of C-ordered arrays
            return out
        entry = self._entry(fn, n)
        if entry.buffered is None:
            entry.buffered = _BufferedCall(self.mapped(fn, n))
        # CasADi reads buffers column-major: a C-ordered (n, k) array is the (k, n) matrix it expects
        entry.buffered(out, *args)
        return out


def _restore(settings: JitSettings | None, vm_rows: dict[str, int]) -> CompiledFunctions:
    cache = CompiledFunctions(settings)
    cache._vm_rows.update(vm_rows)
    return cache
