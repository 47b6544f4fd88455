"""Independent tasks of an experiment, in this process or on joblib workers, with a tqdm progress bar.

Every task is a pure function of its arguments, so the results (returned in task order) do not depend
on the number of workers.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Callable, Iterable, Sequence

__all__ = ["worker_count", "run_tasks", "progress_bar"]


def worker_count(jobs: int | None, tasks: int) -> int:
    """``jobs`` (None: one per CPU core), never more than there are ``tasks``."""
    return min(tasks, jobs if jobs is not None else (os.cpu_count() or 1))


def progress_bar(total: int, desc: str, enabled: bool = True):
    """A tqdm bar on stderr, or None when progress is off."""
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr)


def run_tasks(
    function: Callable[..., Any],
    tasks: Sequence[tuple],
    *,
    jobs: int | None = 1,
    progress: bool = False,
    desc: str = "",
    postfix: Callable[[Any], dict] | None = None,
) -> list[Any]:
    """``[function(*args) for args in tasks]``, on ``worker_count(jobs, len(tasks))`` joblib workers
    when that is more than one; a progress bar advances as results arrive (``postfix(result)`` adds
    fields to it)."""
    tasks = list(tasks)
    if not tasks:
        return []
    workers = worker_count(jobs, len(tasks))
    results: Iterable[Any]
    if workers <= 1:
        results = (function(*args) for args in tasks)
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=workers, return_as="generator")(delayed(function)(*args) for args in tasks)
    bar = progress_bar(len(tasks), f"{desc} ({workers} worker{'s' if workers > 1 else ''})" if desc else "", progress)
    out = []
    try:
        for result in results:
            out.append(result)
            if bar is not None:
                bar.update(1)
                if postfix is not None:
                    bar.set_postfix(postfix(result))
    finally:
        if bar is not None:
            bar.close()
    return out
