"""How many joblib workers a parallel step of an experiment uses."""

from __future__ import annotations

import os


def worker_count(jobs: int | None, tasks: int) -> int:
    """``jobs`` (None: one per CPU core), never more than there are ``tasks``."""
    return min(tasks, jobs if jobs is not None else (os.cpu_count() or 1))
