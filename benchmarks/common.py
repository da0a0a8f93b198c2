"""Timing helpers shared by the benchmarks: best-of-N wall time, and a ratio line."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Best wall time [s] of ``number`` calls over ``repeat`` rounds, per call."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def report(name: str, t: float, baseline_name: str, t_base: float) -> None:
    print(f"{name:48s} {t * 1e3:10.3f} ms   {t / t_base:6.2f}x {baseline_name}", flush=True)
