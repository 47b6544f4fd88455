"""Row-batched evaluation of an SX ``casadi.Function`` in C, optionally split over threads.

CasADi generates C for the scalar function (``casadi.CodeGenerator``); a small driver appended to it,

    int sngp_batch(const double* a0, ..., double* r0, long long start, long long end)

evaluates rows ``start <= i < end`` of C-ordered (n, width) arrays (row i of input k starts at
``a_k + i * width_k``). The file is compiled once per distinct function with the system C compiler in
a private temporary folder (removed at exit; the files themselves as soon as the library is loaded) and
loaded with :mod:`ctypes`.

A large batch is shared between the calling thread and native worker threads started by the library
itself (``sngp_run``; pthreads that never touch Python, so the GIL plays no part): each claims the
next chunk of ``CHUNK_ROWS`` rows from a shared atomic counter until none are left, so a thread whose
core is busy with another process simply does fewer chunks. Workers read the job's own copy of the
inputs and write into its scratch array; when the chunks run out the caller copies the finished ones
and computes any chunk a worker has not finished itself, so it never waits for a thread that was
pre-empted or has not woken up yet (at most one chunk of duplicated work per worker). Every row runs
the same machine code whichever thread computes it, so the result is bit-identical for any number of
threads (and, in our runs, equal to CasADi's virtual machine: same libm, ``-ffp-contract=off``).

Internal module: the switches (``JIT``, ``JIT_FLAGS``, ``THREADS``, ``THREAD_MIN_ROWS``) live in
:mod:`casadi_sngp.plants.plant`, which passes them in.
"""

from __future__ import annotations

import atexit
import ctypes
import os
import shutil
import subprocess
import tempfile
import threading

import casadi as ca
import numpy as np

__all__ = ["BatchedC", "compile_batched", "cpu_count", "resolve_threads", "threads_for"]

_SYMBOL = "sngp_fn"
#: rows a thread claims at a time when a batch is shared between threads (64 rows: ~30 us of work)
CHUNK_ROWS = 64


# ----------------------------------------------------------------------------- threads
def cpu_count() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def resolve_threads(setting) -> int:
    """Thread budget from a setting: ``None``, ``""``, ``"auto"``, ``0`` -> every core; else that integer."""
    if setting is None:
        return cpu_count()
    text = str(setting).strip().lower()
    if text in ("", "auto", "all", "0"):
        return cpu_count()
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"thread count must be a positive integer or 'auto'; got {setting!r}") from None
    if value < 0:
        raise ValueError(f"thread count must be a positive integer or 'auto'; got {setting!r}")
    return value or cpu_count()


def threads_for(n_rows: int, budget: int, min_rows: int) -> int:
    """Threads used for ``n_rows`` rows: at most ``budget``, each with at least ``min_rows`` rows."""
    if budget <= 1 or n_rows < 2 * max(1, min_rows):
        return 1
    return max(1, min(budget, n_rows // max(1, min_rows)))


# ----------------------------------------------------------------------------- compilation
_DIR: str | None = None
_DIR_OWNER = 0


def build_directory() -> str:
    """A private temporary folder for generated C and shared objects (removed when the process exits)."""
    global _DIR, _DIR_OWNER
    if _DIR is None or _DIR_OWNER != os.getpid() or not os.path.isdir(_DIR):
        _DIR = tempfile.mkdtemp(prefix="casadi_sngp_jit_")
        _DIR_OWNER = os.getpid()
    return _DIR


@atexit.register
def _remove_build_directory() -> None:
    if _DIR is not None and _DIR_OWNER == os.getpid():
        shutil.rmtree(_DIR, ignore_errors=True)


def supported(fn: ca.Function) -> bool:
    """Whether ``fn`` has the layout the driver assumes: dense column inputs, a dense column output 0."""
    if fn.n_out() < 1 or fn.n_in() < 1:
        return False
    sparsities = [fn.sparsity_in(i) for i in range(fn.n_in())] + [fn.sparsity_out(0)]
    return all(sp.is_dense() and sp.size2() == 1 for sp in sparsities)


def _driver(fn: ca.Function) -> str:
    n_in = fn.n_in()
    widths = [fn.size1_in(i) for i in range(n_in)]
    width_out = fn.size1_out(0)
    inputs = [f"const casadi_real* a{i}" for i in range(n_in)]
    batch_params = ", ".join([*inputs, "casadi_real* r0", "casadi_int start", "casadi_int end"])
    run_params = ", ".join([*inputs, "casadi_real* r0", "casadi_int n", "casadi_int chunk", "int threads"])
    originals = ", ".join(f"a{i}" for i in range(n_in))
    copies = ", ".join(f"j->a[{i}]" for i in range(n_in))
    set_args = "\n".join(f"    arg[{i}] = a{i} + i * {w};" for i, w in enumerate(widths))
    copy_inputs = "\n".join(
        f"  j->a[{i}] = buf; memcpy(buf, a{i}, (size_t) n * {w} * sizeof(casadi_real)); buf += n * {w};"
        for i, w in enumerate(widths)
    )
    row_doubles = sum(widths) + width_out
    sz_arg, sz_res = max(1, fn.sz_arg()), max(1, fn.sz_res())
    return f"""

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

/* casadi_sngp driver: rows start <= i < end of C-ordered (n, width) arrays */
CASADI_SYMBOL_EXPORT int sngp_batch({batch_params}) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{fn.sz_iw() + 1}];
  casadi_real w[{fn.sz_w() + 1}];
  casadi_int i, k;
  for (k = 0; k < {sz_arg}; ++k) arg[k] = 0;
  for (k = 0; k < {sz_res}; ++k) res[k] = 0;
  for (i = start; i < end; ++i) {{
{set_args}
    res[0] = r0 + i * {width_out};
    if ({_SYMBOL}(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}

/* ---- one batch shared between the caller and native worker threads (which never touch Python) ----
   Chunk c = rows [c * chunk, (c + 1) * chunk) is handed out once by the atomic counter next.
   status[c]: 0 handed to a helper, not started; 1 a helper computes it into scratch; 2 done by a
   helper; 3 owned by the caller (computed into r0). When the counter runs out, the caller takes over
   every chunk a helper has not finished (0 or 1 -> 3) and copies the finished ones from scratch, so it
   never waits for a thread that is pre-empted or still waking up. Helpers only read the job's own copy
   of the inputs and write its scratch; the job is freed by whoever drops the last reference. */
typedef struct {{
  casadi_int refs, next, slots, n, chunk, n_chunks;
  const casadi_real* a[{n_in}];
  casadi_real* scratch;
  casadi_int* status;
}} sngp_job;

static pthread_mutex_t sngp_mu = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t sngp_cv = PTHREAD_COND_INITIALIZER;
static sngp_job* sngp_current = 0;
static unsigned long sngp_generation = 0;
static int sngp_workers = 0, sngp_atfork = 0;

static void sngp_release(sngp_job* j) {{
  if (__atomic_sub_fetch(&j->refs, 1, __ATOMIC_ACQ_REL) == 0) free(j);
}}

static void sngp_help(sngp_job* j) {{
  casadi_int c, s, start, end;
  for (;;) {{
    c = __atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
    if (c >= j->n_chunks) return;
    start = c * j->chunk;
    end = j->n - start < j->chunk ? j->n : start + j->chunk;
    s = 0;
    if (!__atomic_compare_exchange_n(j->status + c, &s, 1, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE)) continue;
    if (sngp_batch({copies}, j->scratch, start, end)) continue;  /* left at 1: the caller redoes it */
    s = 1;
    __atomic_compare_exchange_n(j->status + c, &s, 2, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE);
  }}
}}

static void* sngp_worker(void* unused) {{
  unsigned long seen;
  sngp_job* j;
  (void) unused;
  pthread_mutex_lock(&sngp_mu);
  seen = sngp_generation;
  for (;;) {{
    while (sngp_generation == seen) pthread_cond_wait(&sngp_cv, &sngp_mu);
    seen = sngp_generation;
    j = sngp_current;
    if (!j || __atomic_sub_fetch(&j->slots, 1, __ATOMIC_ACQ_REL) < 0) continue;
    __atomic_add_fetch(&j->refs, 1, __ATOMIC_ACQ_REL);  /* under the mutex: the job is still published */
    pthread_mutex_unlock(&sngp_mu);
    sngp_help(j);
    sngp_release(j);
    pthread_mutex_lock(&sngp_mu);
  }}
  return 0;
}}

static void sngp_after_fork_in_child(void) {{  /* the child has none of the parent's threads */
  pthread_mutex_init(&sngp_mu, 0);
  pthread_cond_init(&sngp_cv, 0);
  sngp_current = 0;
  sngp_workers = 0;
}}

/* caller side; threads = caller + helpers. Returns 0 on success. */
CASADI_SYMBOL_EXPORT int sngp_run({run_params}) {{
  casadi_int c, s, start, end, n_chunks = (n + chunk - 1) / chunk;
  sngp_job* j;
  casadi_real* buf;
  pthread_t tid;
  pthread_attr_t attr;
  int failed = 0;
  if (threads < 2 || n_chunks < 2) return sngp_batch({originals}, r0, 0, n);
  j = (sngp_job*) malloc(sizeof(sngp_job) + (size_t) n_chunks * sizeof(casadi_int)
                         + (size_t) n * {row_doubles} * sizeof(casadi_real) + sizeof(casadi_real));
  if (!j) return sngp_batch({originals}, r0, 0, n);
  j->refs = 1; j->next = 0; j->slots = threads - 1; j->n = n; j->chunk = chunk; j->n_chunks = n_chunks;
  j->status = (casadi_int*) (j + 1);
  memset(j->status, 0, (size_t) n_chunks * sizeof(casadi_int));
  buf = (casadi_real*) (((size_t) (j->status + n_chunks) + sizeof(casadi_real) - 1) / sizeof(casadi_real) * sizeof(casadi_real));
{copy_inputs}
  j->scratch = buf;
  pthread_mutex_lock(&sngp_mu);
  if (!sngp_atfork) {{ pthread_atfork(0, 0, sngp_after_fork_in_child); sngp_atfork = 1; }}
  if (sngp_workers < threads - 1) {{
    pthread_attr_init(&attr);
    pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
    while (sngp_workers < threads - 1 && sngp_workers < 256 && pthread_create(&tid, &attr, sngp_worker, 0) == 0) ++sngp_workers;
    pthread_attr_destroy(&attr);
  }}
  sngp_current = j;
  ++sngp_generation;
  pthread_cond_broadcast(&sngp_cv);
  pthread_mutex_unlock(&sngp_mu);
  for (;;) {{
    c = __atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
    if (c >= n_chunks) break;
    __atomic_store_n(j->status + c, 3, __ATOMIC_RELAXED);
    start = c * chunk;
    failed |= sngp_batch({originals}, r0, start, n - start < chunk ? n : start + chunk);
  }}
  pthread_mutex_lock(&sngp_mu);
  if (sngp_current == j) sngp_current = 0;  /* no helper joins from now on */
  pthread_mutex_unlock(&sngp_mu);
  for (c = 0; c < n_chunks; ++c) {{
    start = c * chunk;
    end = n - start < chunk ? n : start + chunk;
    for (;;) {{
      s = __atomic_load_n(j->status + c, __ATOMIC_ACQUIRE);
      if (s == 3) break;
      if (s == 2) {{
        memcpy(r0 + start * {width_out}, j->scratch + start * {width_out}, (size_t) (end - start) * {width_out} * sizeof(casadi_real));
        break;
      }}
      if (__atomic_compare_exchange_n(j->status + c, &s, 3, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE)) {{
        failed |= sngp_batch({originals}, r0, start, end);
        break;
      }}
    }}
  }}
  sngp_release(j);
  return failed;
}}
"""


class BatchedC:
    """A compiled row-batched ``fn``: ``call(out, args, threads)`` fills ``out`` (n, n_out) in place."""

    def __init__(self, fn: ca.Function, library_path: str):
        self.fn = fn
        self.n_in = fn.n_in()
        self.widths = tuple(fn.size1_in(i) for i in range(self.n_in))
        self.n_out = fn.size1_out(0)
        self.path = library_path
        self._lib = ctypes.CDLL(library_path)  # CDLL (not PyDLL): calls release the GIL
        pointers = [ctypes.c_void_p] * (self.n_in + 1)
        self._batch = self._lib.sngp_batch
        self._batch.restype = ctypes.c_int
        self._batch.argtypes = [*pointers, ctypes.c_longlong, ctypes.c_longlong]
        self._run = self._lib.sngp_run
        self._run.restype = ctypes.c_int
        self._run.argtypes = [*pointers, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_int]

    def call(self, out: np.ndarray, args, threads: int = 1, chunk: int = CHUNK_ROWS) -> None:
        """Evaluate every row; ``out`` and ``args`` must be C-contiguous float64 with matching rows.

        With ``threads > 1`` the calling thread and up to ``threads - 1`` native worker threads of the
        library share the rows in chunks of ``chunk`` rows (``sngp_run``); which thread computes a row
        never changes its value, and the call never waits for a worker.
        """
        n = out.shape[0]
        shapes = [(a, w) for a, w in zip(args, self.widths)] + [(out, self.n_out)]
        if len(args) != self.n_in or not all(
            a.dtype == np.float64 and a.flags.c_contiguous and a.shape == (n, w) for a, w in shapes
        ):
            raise ValueError(f"{self.fn.name()!r} needs C-contiguous float64 arrays of shapes "
                             f"{[(n, w) for w in self.widths]} -> {(n, self.n_out)}")
        pointers = [a.ctypes.data for a in args] + [out.ctypes.data]
        if threads <= 1 or n <= chunk:
            failed = self._batch(*pointers, 0, n)
        else:
            failed = self._run(*pointers, n, max(1, int(chunk)), int(threads))
        if failed:
            raise RuntimeError(f"compiled {self.fn.name()!r} returned an error")


#: compiled functions shared by every plant in the process, keyed by function, compiler and flags;
#: failures are remembered too (their error message), so a missing compiler is only tried once
_CACHE: dict[tuple, BatchedC] = {}
_FAILED: dict[tuple, str] = {}
_CACHE_LOCK = threading.Lock()


def compile_batched(fn: ca.Function, flags=("-O2",), compiler: str | None = None) -> BatchedC:
    """``fn`` generated to C, compiled (cached per distinct function, compiler and flags) and loaded.

    Raises ``ValueError`` for a function whose layout the driver does not handle (see :func:`supported`)
    and ``RuntimeError`` if the compiler is missing or fails.
    """
    if not supported(fn):
        raise ValueError(f"{fn.name()!r}: batched C needs dense column-vector inputs and output")
    compiler = compiler or os.environ.get("CC") or "cc"
    flags = tuple(flags)
    key = (fn.serialize(), compiler, flags)
    with _CACHE_LOCK:
        found = _CACHE.get(key)
        if found is not None:
            return found
        if key in _FAILED:
            raise RuntimeError(_FAILED[key])
        try:
            compiled = _build(fn, compiler, flags, len(_CACHE) + len(_FAILED))
        except RuntimeError as exc:
            _FAILED[key] = str(exc)
            raise
        _CACHE[key] = compiled
        return compiled


def _build(fn: ca.Function, compiler: str, flags: tuple, serial: int) -> BatchedC:
    ins = fn.sx_in()
    renamed = ca.Function(_SYMBOL, ins, fn.call(ins), fn.name_in(), fn.name_out())
    gen = ca.CodeGenerator("sngp_batched", {"with_header": False})
    gen.add(renamed)
    source = gen.dump() + _driver(renamed)
    stem = os.path.join(build_directory(), f"batched_{serial}_{os.getpid()}")
    with open(stem + ".c", "w") as fh:
        fh.write(source)
    cmd = [compiler, *flags, "-shared", "-fPIC", "-pthread", "-o", stem + ".so", stem + ".c", "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise RuntimeError(f"cannot run the C compiler {compiler!r}: {exc}") from exc
    if proc.returncode != 0:
        raise RuntimeError(f"compiling {fn.name()!r} failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
    try:
        return BatchedC(fn, stem + ".so")
    except OSError as exc:
        raise RuntimeError(f"cannot load the compiled {fn.name()!r}: {exc}") from exc
    finally:
        # a loaded library needs no file (POSIX); a worker killed before atexit then leaves nothing behind
        for path in (stem + ".c", stem + ".so"):
            try:
                os.remove(path)
            except OSError:
                pass
