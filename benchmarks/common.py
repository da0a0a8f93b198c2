"""Helpers shared by the benchmarks: best-of-N wall time, a ratio line, the README check."""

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


def readme_figures(
    kind: str,
    measured: dict[str, float],
    tolerance: float = 0.10,
    skip: Callable[[str], bool] | None = None,
) -> list[str]:
    """Each ``<!-- figure: KIND KEY VALUE -->`` of the README against ``measured[KEY]``, within
    ``tolerance`` of the claim plus half its last printed digit (keys for which ``skip`` is
    true are not checked); prints a line per figure and returns the misses."""
    import re
    from pathlib import Path

    readme = Path(__file__).resolve().parents[1] / "README.md"
    flat = " ".join(readme.read_text().split())
    misses = []
    for key, text in re.findall(rf"<!-- figure: {kind} ([\w.-]+) ([0-9.]+) -->", flat):
        if skip is not None and skip(key):
            continue
        got, claim = measured.get(key), float(text)
        half = 0.5 * 10.0 ** -len(text.partition(".")[2])
        good = got is not None and abs(got - claim) <= tolerance * claim + half
        shown = "-" if got is None else f"{got:.4g}"
        print(f"  README {kind} {key:36s} {shown} vs {claim:g}  {'OK' if good else 'MISSED'}")
        if not good:
            misses.append(f"README {kind} {key} = {claim:g}, this run {got}")
    return misses
