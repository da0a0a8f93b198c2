"""Loading a written page in a real browser: Debian's Chromium, headless, its flags, and a
runner with a fresh profile (the tests and benchmarks/bench_report.py use it)."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from typing import Any

# Debian's headless Chromium as the tests and benchmarks/bench_report.py load a page: no GPU,
# no network of its own (the closed network refuses its background connections)
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def run_chromium(url: str, *extra: str, timeout_s: float = 60.0) -> tuple[Any, float]:
    """Headless Chromium (``CHROMIUM``, ``CHROMIUM_FLAGS``) on ``url`` with a fresh profile,
    removed afterwards: (the finished ``subprocess.CompletedProcess``, wall time [s])."""
    profile = tempfile.mkdtemp(prefix="roverslam-chromium-")
    try:
        t0 = time.perf_counter()
        res = subprocess.run(
            [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *extra, url],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            env={**os.environ, "HOME": profile},
        )
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return res, wall
