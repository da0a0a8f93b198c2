"""Run every benchmark (``make bench``), or those named: ``python benchmarks/run.py terrain``.

Each ``bench_*.py`` is a script that prints its figures and its ratios against a baseline
measured in the same run (these machines are shared and noisy). Benchmarks are not tests.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(names: list[str]) -> int:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    scripts = sorted(HERE.glob("bench_*.py"))
    if names:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in names]
    rc = 0
    for script in scripts:
        print(f"== {script.stem} ==", flush=True)
        rc |= subprocess.call([sys.executable, str(script)], env=env)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
