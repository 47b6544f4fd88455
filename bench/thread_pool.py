"""Does the native thread pool of the compiled transition (plants/_batched.py) earn its keep end to end?

Runs a default ``casadi-sngp reproduce`` per benchmark in a fresh process with the pool on
(``CASADI_SNGP_THREADS=auto``: every core) and off (``CASADI_SNGP_THREADS=1``: the single-threaded
compiled loop), and also a resumed run (the evolution loaded from the first run's checkpoints), where
stepping the plant is a larger share of the time. Prints wall times (median over ``--repeats``),
the per-stage timings of results.json and the ratio off/on (> 1: the pool is faster).

    python bench/thread_pool.py [--benchmarks pendulum magman] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(benchmark: str, threads: str, out: Path, resume: bool) -> tuple[float, dict]:
    env = {**os.environ, "CASADI_SNGP_THREADS": threads}
    cmd = [sys.executable, "-m", "casadi_sngp.cli", "reproduce", benchmark, "--out", str(out), "--no-progress"]
    if not resume:
        cmd.append("--no-resume")
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "results.json").read_text())["timings"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--benchmarks", nargs="+", default=["pendulum", "magman"])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f}; cores: {os.cpu_count()}")
    print("| benchmark | run | pool on: wall [s] | pool off: wall [s] | ratio off/on | stages on / off [s] (evolution, evaluation) |")
    print("|---|---|---|---|---|---|")
    for benchmark in args.benchmarks:
        with tempfile.TemporaryDirectory() as tmp:
            for resume in (False, True):
                walls = {"auto": [], "1": []}
                stages = {}
                for _ in range(args.repeats):
                    for threads in ("auto", "1"):  # interleaved, so a change of load hits both
                        out = Path(tmp) / threads
                        wall, timings = run(benchmark, threads, out, resume)
                        walls[threads].append(wall)
                        stages[threads] = timings
                on, off = statistics.median(walls["auto"]), statistics.median(walls["1"])
                text = " / ".join(f"{stages[t]['evolution']:.1f}, {stages[t]['evaluation']:.1f}" for t in ("auto", "1"))
                label = "resumed (no evolution)" if resume else "default, --no-resume"
                print(f"| {benchmark} | {label} | {on:.1f} | {off:.1f} | {off / on:.3f} | {text} |", flush=True)


if __name__ == "__main__":
    main()
