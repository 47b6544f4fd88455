"""Bench: fuzzy V-iteration (Table II settings) and the batched CasADi transition against NumPy RK4.

For both plants it prints

* the time to build the grid transitions (f and r at every grid state and action, and φ(f)),
* the time and sweeps to converge for the plain and the policy-iteration solver (median of --runs runs,
  each on a fresh plant, so the transition build is included in "total"),
* transitions per second of ``plant.step_unchecked`` on 3087 and 30000 states against a vectorised NumPy
  RK4 of the same ODE, the same substeps and the same wrap/clip/stop handling, measured in the same run,
  and their ratio CasADi/NumPy (> 1: CasADi faster): for the default path (compiled C, one loop over
  the rows on the calling thread) and for CasADi's virtual machine (``JIT = 0``),
* the evaluation variants of the CasADi side that were tried (virtual machine with DM conversion,
  zero-copy buffers, CasADi-JIT-compiled serial / threaded map, the ctypes C driver).

(Until 2026-12-15 the compiled path could also share a batch between native threads, and this bench
compared it with one thread; that pool was removed, see bench/README.md.)

    python bench/value_iteration.py            # about 30 s on 2 shared cores
    python bench/value_iteration.py --runs 9 --reps 50
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

try:
    import casadi_sngp  # noqa: F401
except ImportError:  # running from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from casadi_sngp import fuzzy_v_iteration, magman, pendulum
from casadi_sngp.plants import _batched
from casadi_sngp.plants import plant as plant_module
from casadi_sngp.value import grid_transitions
from casadi_sngp.value.fuzzy_v_iteration import _plant_grid

FACTORIES = {"pendulum": pendulum, "magman": magman}
BATCHES = (3087, 30000)


# ----------------------------------------------------------------------------- NumPy reference
def numpy_ode(name, p):
    """ẋ = F(x, u) in NumPy for arrays of shape (n_x, n) / (n_u, n), from the SPEC formulas."""
    if name == "pendulum":
        c_sin = p["m"] * p["g"] * p["l"] / p["J"]
        c_w = (p["b"] + p["K"] ** 2 / p["R"]) / p["J"]
        c_u = p["K"] / p["R"] / p["J"]

        def f(x, u):
            return np.stack([x[1], c_sin * np.sin(x[0]) - c_w * x[1] + c_u * u[0]])

        return f
    s, c1, c2, bm, m = p["coil_spacing"], p["c1"], p["c2"], p["b"] / p["m"], p["m"]

    def f(x, u):
        d0 = x[0]
        d1 = x[0] - s
        force = -c1 * d0 / (d0 * d0 + c2) ** 3 * u[0] - c1 * d1 / (d1 * d1 + c2) ** 3 * u[1]
        return np.stack([x[1], -bm * x[1] + force / m])

    return f


def numpy_step(plant):
    """Vectorised RK4 with the plant's substeps and boundary rules; (n, n_x), (n, n_u) -> (n, n_x)."""
    f = numpy_ode(plant.name, plant.params)
    h = plant.ts / plant.substeps
    lo, hi = plant.state_lower, plant.state_upper

    def step(X, U):
        x, u = X.T, U.T
        for _ in range(plant.substeps):
            k1 = f(x, u)
            k2 = f(x + (h / 2) * k1, u)
            k3 = f(x + (h / 2) * k2, u)
            k4 = f(x + h * k3, u)
            x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        out = x.copy()
        for j, rule in enumerate(plant.boundary):
            if rule == "wrap":
                out[j] = x[j] - (hi[j] - lo[j]) * np.floor((x[j] - lo[j]) / (hi[j] - lo[j]))
            else:
                np.clip(x[j], lo[j], hi[j], out=out[j])
        for j, rule in enumerate(plant.boundary):
            if rule == "stop":
                hit = (x[j] < lo[j]) | (x[j] > hi[j])
                out[plant.stop_velocity[j]][hit] = 0.0
        return out.T

    return step


# ----------------------------------------------------------------------------- helpers
def median_time(fn, reps):
    fn()  # warm-up (builds maps)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def random_batch(plant, n, seed=0):
    rng = np.random.default_rng(seed)
    X = plant.state_lower + rng.random((n, plant.n_states)) * plant.span
    idx = rng.integers(0, len(plant.actions), n)
    return X, plant.actions[idx].copy()


def buffered(fn):
    buf, ev = fn.buffer()

    def call(X, U, out):
        buf.set_arg(0, memoryview(X))
        buf.set_arg(1, memoryview(U))
        buf.set_res(0, memoryview(out))
        ev()
        return out

    return call


def jit_function(plant, flags):
    x = ca.SX.sym("x", plant.n_states)
    u = ca.SX.sym("u", plant.n_actions)
    opts = {"jit": True, "compiler": "shell", "jit_options": {"flags": list(flags), "verbose": False}}
    return ca.Function("tj", [x, u], [plant.transition(x, u)], opts)


# ----------------------------------------------------------------------------- sections
def bench_value_iteration(name, runs):
    rows = []
    for method in ("plain", "policy"):
        build, solve, total, sweeps, ok = [], [], [], [], []
        for _ in range(runs):
            t0 = time.perf_counter()
            plant = FACTORIES[name]()  # fresh plant: nothing cached except CasADi's own state
            vf = fuzzy_v_iteration(plant, method=method)
            total.append(time.perf_counter() - t0)
            build.append(vf.metadata["seconds_transitions"])
            solve.append(vf.metadata["seconds_solve"])
            sweeps.append(vf.iterations)
            ok.append(vf.converged)
        rows.append((method, statistics.median(build), statistics.median(solve), statistics.median(total), sweeps, all(ok)))
    return rows


def interleaved_medians(fns, reps):
    """Median seconds of each of ``fns``, called in turn so all see the same load on a shared machine
    (the order rotates every round, so no function always runs right after the same other one)."""
    for f in fns:
        f()
    times = [[] for _ in fns]
    for r in range(reps):
        for i in range(len(fns)):
            k = (i + r) % len(fns)
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    return [statistics.median(ts) for ts in times]


def with_setting(attr, value, fn):
    """``fn`` run with ``casadi_sngp.plants.plant.<attr> = value`` (restored afterwards)."""

    def call():
        saved = getattr(plant_module, attr)
        setattr(plant_module, attr, value)
        try:
            return fn()
        finally:
            setattr(plant_module, attr, saved)

    return call


def bench_throughput(name, reps):
    """Per batch size, interleaved: CasADi step in steady state (JIT as configured, after JIT_AFTER
    warm-up transitions), the NumPy RK4, and CasADi's virtual machine (JIT=0, a separate plant)."""
    return [throughput_at(name, n, reps) for n in BATCHES]


def throughput_at(name, n, reps):
    plant = FACTORIES[name]()
    np_step = numpy_step(plant)
    X, U = random_batch(plant, n)
    for _ in range(plant_module.JIT_AFTER // n + 2):  # what a long run does before it is measured
        plant.step_unchecked(X, U)
    compiled = plant._maps.get((plant.transition.name(), n, True)) is not None
    vm_plant = FACTORIES[name]()

    def default():
        return plant.step_unchecked(X, U)

    vm = with_setting("JIT", "0", lambda: vm_plant.step_unchecked(X, U))
    t_ca, t_np, t_vm = interleaved_medians([default, lambda: np_step(X, U), vm], reps)
    diff = np.max(np.abs(default() - np_step(X, U)) / plant.span)
    vm_diff = np.max(np.abs(default() - vm()) / plant.span)
    same = bool(np.array_equal(default(), vm()))  # same libm, no FMA contraction: expected bit for bit
    return n, compiled, t_ca, t_np, t_vm, diff, vm_diff, same


def bench_variants(name, reps):
    """Every way of evaluating the same mapped transition that was tried (median seconds per call)."""
    plant = FACTORIES[name]()
    t0 = time.perf_counter()
    jit_o2 = jit_function(plant, ["-O2"])
    compile_o2 = time.perf_counter() - t0
    t0 = time.perf_counter()
    jit_o3 = jit_function(plant, ["-O3", "-march=native"])
    compile_o3 = time.perf_counter() - t0
    t0 = time.perf_counter()
    # an extra -D makes a cache miss, so this times generating + compiling, as a fresh process would
    driver = _batched.compile_batched(plant.transition, (*plant_module.JIT_FLAGS, "-DCASADI_SNGP_BENCH"))
    compile_driver = time.perf_counter() - t0
    res = {"compile -O2 [s]": compile_o2, "compile -O3 -march=native [s]": compile_o3,
           "compile C driver (codegen + cc) [s]": compile_driver}
    for n in BATCHES:
        X, U = random_batch(plant, n)
        XT, UT = np.ascontiguousarray(X.T), np.ascontiguousarray(U.T)
        out = np.empty((n, plant.n_states))
        vm = plant.transition.map(n, "serial")
        variants = {
            "VM serial, numpy->DM call (old step)": lambda: np.asarray(vm(XT, UT)).T,
            "VM unroll, numpy->DM call": (lambda f: lambda: np.asarray(f(XT, UT)).T)(plant.transition.map(n, "unroll")),
            "VM thread(2), numpy->DM call": (lambda f: lambda: np.asarray(f(XT, UT)).T)(plant.transition.map(n, "thread", 2)),
            "VM serial, zero-copy buffer": (lambda c: lambda: c(X, U, out))(buffered(vm)),
            "JIT -O2 serial, numpy->DM call": (lambda f: lambda: np.asarray(f(XT, UT)).T)(jit_o2.map(n, "serial")),
            "JIT -O2 serial, zero-copy buffer": (lambda c: lambda: c(X, U, out))(buffered(jit_o2.map(n, "serial"))),
            "JIT -O2 thread(2), zero-copy buffer": (lambda c: lambda: c(X, U, out))(buffered(jit_o2.map(n, "thread", 2))),
            "JIT -O3 -march=native serial, buffer": (lambda c: lambda: c(X, U, out))(buffered(jit_o3.map(n, "serial"))),
            "C driver (ctypes), the compiled default": functools.partial(driver, out, X, U),
        }
        for label, fn in variants.items():
            res[f"{label} @ {n}"] = median_time(fn, reps)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="V-iteration runs per solver (median)")
    ap.add_argument("--reps", type=int, default=20, help="timed calls per throughput figure (median)")
    ap.add_argument("--no-variants", action="store_true", help="skip the table of CasADi evaluation variants")
    args = ap.parse_args(argv)

    print(f"# machine: {platform.machine()} {platform.processor() or ''} | cores visible: {os.cpu_count()} | "
          f"python {platform.python_version()} | casadi {ca.__version__} | numpy {np.__version__}")
    print(f"# casadi_sngp.plants.plant.JIT = {plant_module.JIT!r} (JIT_AFTER={plant_module.JIT_AFTER}, flags {plant_module.JIT_FLAGS})")
    print(f"# load average at the start: {os.getloadavg()[0]:.2f}")
    print(f"# command: python {' '.join(sys.argv)}")
    failed = []

    print("\n## V-iteration, Table II settings (median of %d runs; 'total' = fresh plant + transitions + solve)" % args.runs)
    print(f"{'plant':9s} {'method':7s} {'transitions [s]':>16s} {'solve [s]':>10s} {'total [s]':>10s} {'sweeps':>8s} converged")
    for name in FACTORIES:
        plant = FACTORIES[name]()
        g = _plant_grid(plant, plant.defaults["grid"])
        for method, build, solve, total, sweeps, ok in bench_value_iteration(name, args.runs):
            sw = sweeps[0] if len(set(sweeps)) == 1 else f"{min(sweeps)}-{max(sweeps)}"
            print(f"{name:9s} {method:7s} {build:16.4f} {solve:10.4f} {total:10.4f} {sw!s:>8s} {ok}")
            if not ok or total > 1.0:
                failed.append(f"{name} {method}: converged={ok}, total {total:.3f} s (target: converged, <= 1 s)")
        tr = grid_transitions(plant, g)
        print(f"{'':9s} grid {g.counts}: {g.n_points} states x {len(plant.actions)} actions = "
              f"{g.n_points * len(plant.actions)} transitions, built again with warm maps in {tr.seconds:.4f} s")

    print(f"\n## Batched transition, transitions per second (median of {args.reps} calls; CasADi, "
          "NumPy and VM interleaved)")
    print("# 'CasADi step' = plant.step_unchecked in steady state (after JIT_AFTER warm-up transitions), "
          "'C' = it ran compiled C;")
    print("# 'VM' = CASADI_SNGP_JIT=0 (CasADi's virtual machine, zero-copy buffers); everything here is single-threaded")
    print("# every ratio = NumPy time / CasADi time (> 1: CasADi faster);")
    print("# |CasADi-NumPy|, |CasADi-VM| = max abs difference / domain span; same-VM = CasADi step bit-identical to the VM")
    print(f"{'plant':9s} {'batch':>6s} {'CasADi step [/s]':>17s} {'C':>5s} {'ratio':>6s} "
          f"{'NumPy RK4 [/s]':>15s} {'VM [/s]':>10s} {'VM ratio':>9s} {'|CasADi-NumPy|':>15s} "
          f"{'|CasADi-VM|':>12s} same-VM")
    for name in FACTORIES:
        for n, compiled, t_ca, t_np, t_vm, diff, vm_diff, same in bench_throughput(name, args.reps):
            ratio = t_np / t_ca
            print(f"{name:9s} {n:6d} {n / t_ca:17.3e} {compiled!s:>5s} {ratio:6.2f} "
                  f"{n / t_np:15.3e} {n / t_vm:10.3e} {t_np / t_vm:9.2f} {diff:15.2e} {vm_diff:12.2e} {same}")
            if ratio < 1.0:
                failed.append(f"{name} batch {n}: ratio {ratio:.2f} < 1")

    if not args.no_variants:
        print(f"\n## CasADi evaluation variants (median seconds per call of {args.reps}; NumPy RK4 above for reference)")
        for name in FACTORIES:
            for label, sec in bench_variants(name, args.reps).items():
                print(f"{name:9s} {label:56s} {sec:.5f}")

    print(f"\n# load average at the end: {os.getloadavg()[0]:.2f}")
    print("# targets:", "all met" if not failed else "MISSED: " + "; ".join(failed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
