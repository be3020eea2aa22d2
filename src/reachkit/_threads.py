"""Independent jitted calls on threads: a compiled XLA computation releases the GIL, so
each thread keeps one core busy. XLA's CPU kernels on small arrays run on the calling
thread, so a batch split into one part per core is what fills the machine."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def available_cores() -> int:
    """The processors this process may run on (its affinity mask where the platform
    has one, else `os.cpu_count()`), at least 1."""
    affinity = getattr(os, "sched_getaffinity", None)
    return max(len(affinity(0)) if affinity else (os.cpu_count() or 1), 1)


def check_workers(workers, default: int) -> int:
    """`workers` as a positive int (`default` for None); ValueError otherwise."""
    workers = default if workers is None else workers
    if not (isinstance(workers, int | np.integer) and not isinstance(workers, bool)):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    return int(workers)


def thread_map(fn, parts: list, workers: int) -> list:
    """[fn(part) for part in parts], on up to `workers` (>= 1) threads, in order."""
    if workers == 1 or len(parts) <= 1:
        return [fn(part) for part in parts]
    with ThreadPoolExecutor(min(workers, len(parts))) as pool:
        return list(pool.map(fn, parts))
