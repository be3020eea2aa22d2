"""Timing helpers: best-of-repeats wall time, after a warm-up call."""

from __future__ import annotations

import time
from collections.abc import Callable

import jax


def best_time(fn: Callable[[], object], *, repeats: int = 5, number: int = 3) -> float:
    """Smallest mean wall time [s] of `number` calls of `fn` over `repeats` rounds.

    The first call (compilation) is not timed; JAX results are waited for.
    """
    jax.block_until_ready(fn())
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            jax.block_until_ready(fn())
        best = min(best, (time.perf_counter() - start) / number)
    return best
