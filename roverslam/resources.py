"""What a run costs the machine: wall and CPU time and the peak resident memory of this
process around a call (SLAMBench reports time and memory beside accuracy: Nardi et al. 2015).

The peak is Linux's VmHWM after resetting it (``5`` written to ``/proc/self/clear_refs``,
Linux >= 4.0), so each figure belongs to the measured call; elsewhere getrusage's
``ru_maxrss``, the process's peak so far (an upper bound), as ``peak_rss_method`` says. One
process's figures: threads running at the same time share them.
"""

from __future__ import annotations

import re
import resource
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# the figures of a metrics.json entry that measure the machine, not the estimate: they differ
# from run to run and between executors, and no accuracy gate compares them
COST_METRICS = ("runtime_s", "runtime_per_step_ms", "cpu_s", "peak_rss_mib", "rss_before_mib")


def reset_peak_rss() -> bool:
    """Reset this process's peak RSS; False where it cannot (then the peak is an upper bound)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return False
    return status_kib("VmHWM") is not None


def status_kib(field: str) -> int | None:
    """A ``/proc/self/status`` memory field (VmHWM, VmRSS) [KiB], or None off Linux."""
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return None
    m = re.search(rf"^{field}:\s+(\d+)\s+kB", text, re.M)
    return int(m.group(1)) if m else None


@contextmanager
def measured() -> Iterator[dict[str, Any]]:
    """Measure the block: the dict it yields is filled on exit with ``wall_s``, ``cpu_s``,
    ``peak_rss_mib`` (the process's peak during the block), ``rss_before_mib`` (what it held
    before: the peak's share the block added is the difference) and ``peak_rss_method``."""
    out: dict[str, Any] = {}
    before = status_kib("VmRSS")
    reset = reset_peak_rss()
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    try:
        yield out
    finally:
        r1, wall = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter() - t0
        hwm = status_kib("VmHWM") if reset else None
        unit = 1.0 if sys.platform == "darwin" else 1024.0  # ru_maxrss: bytes on macOS, else KiB
        out.update(
            wall_s=wall,
            cpu_s=(r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
            peak_rss_mib=hwm / 1024.0 if hwm is not None else r1.ru_maxrss * unit / 2**20,
            rss_before_mib=before / 1024.0 if before is not None else None,
            peak_rss_method="VmHWM reset before the run"
            if hwm is not None
            else "ru_maxrss, process peak (upper bound)",
        )
