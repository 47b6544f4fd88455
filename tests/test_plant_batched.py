"""The compiled, row-batched transition (casadi_sngp.plants._batched) as wired into Plant._evaluate:
thread-count invariance, agreement with CasADi's virtual machine, pickling, fallbacks. No timings."""

from __future__ import annotations

import os
import pickle
import shutil
import threading

import numpy as np
import pytest

from casadi_sngp import magman, pendulum
from casadi_sngp.plants import _batched
from casadi_sngp.plants import plant as plant_module

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


def random_pairs(plant, n, seed):
    rng = np.random.default_rng(seed)
    X = plant.state_lower + rng.random((n, plant.n_states)) * plant.span
    # a few states outside the box, so wrap/clip/stop all act
    X[: n // 10] *= 1.5
    U = plant.actions[rng.integers(0, len(plant.actions), n)].copy()
    return X, U


@pytest.fixture(params=["pendulum", "magman"])
def fresh(request):
    return {"pendulum": pendulum, "magman": magman}[request.param]


def vm_result(factory, X, U, monkeypatch):
    monkeypatch.setattr(plant_module, "JIT", "0")
    p = factory()
    Xn = p.step(X, U)
    return Xn, p.reward(X, U, Xn)


@needs_cc
def test_compiled_step_is_bit_identical_for_any_thread_count(fresh, monkeypatch):
    p = fresh()
    X, U = random_pairs(p, 1001, seed=1)
    monkeypatch.setattr(plant_module, "JIT", "1")
    monkeypatch.setattr(plant_module, "THREAD_MIN_ROWS", 16)
    results = {}
    for threads in ("1", "2", "3", "7", "auto"):
        monkeypatch.setattr(plant_module, "THREADS", threads)
        call = p._compiled(p.transition, 1001, "always")
        assert call.threads() == {"1": 1, "2": 2, "3": 3, "7": 7}.get(threads, call.threads())
        Xn = p.step(X, U)
        results[threads] = (Xn, p.reward(X, U, Xn))
    for threads, (Xn, r) in results.items():
        np.testing.assert_array_equal(Xn, results["1"][0], err_msg=f"THREADS={threads}")
        np.testing.assert_array_equal(r, results["1"][1], err_msg=f"THREADS={threads}")


@needs_cc
def test_driver_chunks_do_not_change_rows(fresh):
    p = fresh()
    X, U = random_pairs(p, 257, seed=2)
    lib = _batched.compile_batched(p.transition, plant_module.JIT_FLAGS)
    ref = np.empty((257, p.n_states))
    lib.call(ref, (X, U), threads=1)
    for threads in (2, 3, 5):
        for chunk in (1, 7, 64, 100, 256):  # rows claimed at a time; 256 < 257 still shares one row
            out = np.full((257, p.n_states), np.nan)
            lib.call(out, (X, U), threads=threads, chunk=chunk)
            np.testing.assert_array_equal(out, ref, err_msg=f"threads={threads}, chunk={chunk}")


@needs_cc
def test_shared_batches_never_write_after_returning():
    """Many small shared calls (worker threads often late, so the caller takes their chunks over),
    each followed at once by overwriting the inputs: the outputs must stay the reference rows."""
    p = pendulum()
    X0, U0 = random_pairs(p, 600, seed=12)
    lib = _batched.compile_batched(p.transition, plant_module.JIT_FLAGS)
    ref = np.empty((600, p.n_states))
    lib.call(ref, (X0, U0), threads=1)
    outs = []
    for k in range(150):
        X, U = X0.copy(), U0.copy()
        out = np.empty_like(ref)
        lib.call(out, (X, U), threads=2 + k % 3, chunk=1 + k % 9)
        X[:] = 0.0  # a late worker must neither read these nor touch `out`
        U[:] = 0.0
        outs.append(out)
    for out in outs:
        np.testing.assert_array_equal(out, ref)


@needs_cc
def test_compiled_path_agrees_with_the_virtual_machine(fresh, monkeypatch):
    p = fresh()
    X, U = random_pairs(p, 5000, seed=3)
    vm_next, vm_r = vm_result(fresh, X, U, monkeypatch)
    monkeypatch.setattr(plant_module, "JIT", "1")
    monkeypatch.setattr(plant_module, "THREADS", "2")
    got_next = p.step(X, U)
    got_r = p.reward(X, U, got_next)
    assert (p.transition.name(), 5000, True) in p._maps and p._maps[(p.transition.name(), 5000, True)] is not None
    assert p._maps[(p.transition.name(), 5000, True)].threads() == 2
    np.testing.assert_allclose(got_next, vm_next, rtol=1e-15, atol=1e-15 * float(np.max(p.span)))
    np.testing.assert_allclose(got_r, vm_r, rtol=1e-15, atol=1e-300)
    # the same through step_unchecked on Fortran-ordered input, and single rows
    np.testing.assert_array_equal(p.step_unchecked(np.asfortranarray(X), U), got_next)
    np.testing.assert_array_equal(np.vstack([p.step(x, u) for x, u in zip(X[:5], U[:5])]), got_next[:5])


@needs_cc
def test_auto_mode_switches_to_the_compiled_path(monkeypatch):
    monkeypatch.setattr(plant_module, "JIT", "auto")
    monkeypatch.setattr(plant_module, "JIT_AFTER", 10_000)
    p = pendulum(R=9.3)
    X, U = random_pairs(p, 6000, seed=4)
    first = p.step(X, U)  # VM, 6000 rows counted
    assert ("transition", 6000, True) not in p._maps
    p.step(X, U)  # VM, 12000 counted
    third = p.step(X, U)  # compiled
    assert isinstance(p._maps[("transition", 6000, True)], plant_module._CompiledCall)
    np.testing.assert_allclose(third, first, rtol=1e-15, atol=1e-14)


@needs_cc
def test_pickling_drops_ctypes_handles_and_rebuilds(monkeypatch):
    monkeypatch.setattr(plant_module, "JIT", "1")
    monkeypatch.setattr(plant_module, "THREADS", "2")
    monkeypatch.setattr(plant_module, "THREAD_MIN_ROWS", 64)
    p = magman()
    X, U = random_pairs(p, 700, seed=5)
    before = p.step(X, U)
    r_before = p.reward(X, U, before)
    q = pickle.loads(pickle.dumps(p))
    assert not any(len(k) == 3 and k[2] is True for k in q._maps)
    np.testing.assert_array_equal(q.step(X, U), before)
    np.testing.assert_array_equal(q.reward(X, U, before), r_before)
    assert isinstance(q._maps[("transition", 700, True)], plant_module._CompiledCall)
    # the original still works after being pickled, and a compiled call pickles on its own
    np.testing.assert_array_equal(p.step(X, U), before)
    call = pickle.loads(pickle.dumps(p._maps[("transition", 700, True)]))
    out = np.empty_like(before)
    call(out, X, U)
    np.testing.assert_array_equal(out, before)


@needs_cc
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_forked_child_starts_its_own_workers(monkeypatch):
    monkeypatch.setattr(plant_module, "JIT", "1")
    monkeypatch.setattr(plant_module, "THREADS", "2")
    p = pendulum()
    X, U = random_pairs(p, 3000, seed=13)
    ref = p.step(X, U)  # the parent's library has started its worker thread
    pid = os.fork()
    if pid == 0:  # the child inherits the library but none of its threads
        code = 2
        try:
            code = 0 if all(np.array_equal(p.step(X, U), ref) for _ in range(5)) else 1
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    np.testing.assert_array_equal(p.step(X, U), ref)


def test_jit_off_never_compiles(monkeypatch):
    def forbidden(*a, **k):
        raise AssertionError("compile_batched called with JIT=0")

    monkeypatch.setattr(_batched, "compile_batched", forbidden)
    monkeypatch.setattr(plant_module, "JIT", "0")
    monkeypatch.setattr(plant_module, "JIT_AFTER", 0)
    p = pendulum(R=9.4)
    X, U = random_pairs(p, 300, seed=6)
    a = p.step(X, U)
    b = p.step(X, U)
    np.testing.assert_array_equal(a, b)
    assert not any(len(k) == 3 and k[2] is True for k in p._maps)


def test_missing_compiler_falls_back_under_auto_and_raises_under_1(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/casadi-sngp-cc")
    monkeypatch.setattr(plant_module, "JIT", "1")
    with pytest.raises(RuntimeError, match="C compiler"):
        pendulum(R=9.5).step(np.zeros((3, 2)), np.zeros((3, 1)))
    monkeypatch.setattr(plant_module, "JIT", "auto")
    monkeypatch.setattr(plant_module, "JIT_AFTER", 0)
    p = pendulum(R=9.5)
    X, U = random_pairs(p, 50, seed=7)
    got = p.step(X, U)  # compilation impossible: the virtual machine answers
    assert p._maps[("transition", 50, True)] is None
    np.testing.assert_array_equal(p.step(X, U), got)
    monkeypatch.setattr(plant_module, "JIT", "0")
    np.testing.assert_array_equal(got, pendulum(R=9.5).step(X, U))


@needs_cc
def test_concurrent_callers_get_their_own_results(monkeypatch):
    monkeypatch.setattr(plant_module, "JIT", "1")
    monkeypatch.setattr(plant_module, "THREADS", "2")
    monkeypatch.setattr(plant_module, "THREAD_MIN_ROWS", 32)
    p = pendulum()
    batches = [random_pairs(p, 400, seed=s) for s in range(6)]
    expected = [p.step(X, U) for X, U in batches]
    got = [None] * len(batches)

    def work(i):
        for _ in range(20):
            got[i] = p.step(*batches[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(batches))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g, e in zip(got, expected):
        np.testing.assert_array_equal(g, e)


def test_thread_settings(monkeypatch):
    assert _batched.threads_for(10_000, 1, 2048) == 1
    assert _batched.threads_for(4095, 2, 2048) == 1
    assert _batched.threads_for(4096, 2, 2048) == 2
    assert _batched.threads_for(30_000, 2, 2048) == 2
    assert _batched.threads_for(30_000, 8, 2048) == 8
    assert _batched.threads_for(10_000, 8, 2048) == 4
    assert _batched.resolve_threads("3") == 3
    assert _batched.resolve_threads("auto") == _batched.cpu_count()
    assert _batched.resolve_threads(None) == _batched.cpu_count()
    with pytest.raises(ValueError):
        _batched.resolve_threads("many")
    with pytest.raises(ValueError):
        _batched.resolve_threads(-2)
    monkeypatch.setattr(plant_module, "THREADS", "auto")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert plant_module._thread_budget() == 1
    monkeypatch.setattr(plant_module, "THREADS", 2)
    assert plant_module._thread_budget() == 2  # an explicit count wins over OMP_NUM_THREADS
    monkeypatch.delenv("OMP_NUM_THREADS")
    monkeypatch.setattr(plant_module, "THREADS", "auto")
    assert plant_module._thread_budget() == _batched.cpu_count()


@needs_cc
def test_driver_refuses_arrays_it_cannot_address():
    p = pendulum()
    lib = _batched.compile_batched(p.transition, plant_module.JIT_FLAGS)
    X, U = random_pairs(p, 10, seed=14)
    out = np.empty((10, 2))
    for bad in ((np.asfortranarray(X), U, out), (X, U.astype(np.float32), out), (X[:9], U, out), (X, U, out[:, :1])):
        with pytest.raises(ValueError, match="C-contiguous float64"):
            lib.call(bad[2], bad[:2])
    with pytest.raises(ValueError):
        lib.call(out, (X,))


def test_unsupported_layouts_are_refused():
    import casadi as ca

    x = ca.SX.sym("x", 2, 2)
    fn = ca.Function("m", [x], [ca.trace(x)])
    assert not _batched.supported(fn)
    with pytest.raises(ValueError):
        _batched.compile_batched(fn)
