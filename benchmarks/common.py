"""Helpers shared by the benchmarks: best-of-N wall time, a ratio line, and the figure gate.

A benchmark's figures live in ``benchmarks/results/NAME.json`` under a top-level ``"figures"``
mapping (key -> number); the docs quote them from there (``benchmarks/docs.py``). A run checks
what it measured against the committed figures (``gate_figures``: exit 1 on a miss) and, with
``--update``, rewrites them (``update_figures``).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the repository: the benchmarks run from here
RESULTS = ROOT / "benchmarks" / "results"


def roverslam(args: list[str], echo: bool = True, env: dict[str, str] | None = None) -> str:
    """``roverslam ARGS`` (the console script's ``roverslam.cli``, run by this interpreter as
    ``python -m roverslam.cli``) in a child process from the repository root, echoed first
    unless ``echo`` is False, in ``env`` (None: this process's environment); its standard
    output. A failure exits (``SystemExit``) naming the command, its exit status and its
    standard error."""
    if echo:
        print("  $ roverslam " + " ".join(args), flush=True)
    cmd = [sys.executable, "-m", "roverslam.cli", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    if done.returncode != 0:
        raise SystemExit(f"roverslam {' '.join(args)}: exit {done.returncode}\n{done.stderr}")
    return done.stdout


def timed_roverslam(
    args: list[str], echo: bool = True, env: dict[str, str] | None = None
) -> tuple[float, float, str]:
    """``roverslam(args, echo, env)`` timed as a user runs it: its wall time [s], the CPU time
    [s] of the command and its children, and its standard output."""
    import resource

    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = roverslam(args, echo=echo, env=env)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime), out


def generated(
    scenario: Path | None,
    seed: int,
    out: Path,
    workers: int | None = None,
    point_files: bool = False,
) -> Path:
    """``out``: the dataset of ``scenario`` (None: the paper's) at ``seed``, without point
    files unless ``point_files``, made by ``roverslam generate`` unless its manifest says it
    is complete, made by this extractor and with the scans' files where they are asked for (a
    killed run's folder is resumed by the same command; a complete one made by another
    extractor, ``generate.extracted_otherwise``, or without the point files asked for, is made
    again with ``--force``, which replaces only what roverslam wrote). Returns ``out``."""
    from roverslam.generate import extracted_otherwise

    try:
        head = json.loads((Path(out) / "manifest.json").read_text())
    except (OSError, ValueError):
        head = {}
    complete = head.get("complete") is True
    lacking = point_files and head.get("point_files") is not True
    stale = complete and (extracted_otherwise(head) or lacking)
    if not complete or stale:
        args = ["generate", *([str(scenario)] if scenario is not None else [])]
        args += ["--seed", str(seed), *([] if point_files else ["--no-point-files"])]
        args += ["--out", str(out)]
        args += ["--force"] if stale else []
        roverslam([*args, *(["-j", str(workers)] if workers else [])])
    return Path(out)


def earlier_rows(path: Path) -> list[dict]:
    """The ``rows`` of an earlier run's results file at ``path`` (what ``--keep-rows`` keeps
    from); none when there is no such file."""
    path = Path(path)
    return json.loads(path.read_text()).get("rows", []) if path.exists() else []


def landmark_walk(text: str) -> float:
    """A landmark walk [m] read from ``text``, in [0, 1) m as ``roverslam bench --landmark-walk``
    takes it; ValueError naming ``text`` otherwise."""
    try:
        m = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a walk in m") from None
    if not 0.0 <= m < 1.0:
        raise ValueError(f"{text!r} m is not in [0, 1)")
    return m


def walk_mm(m: float) -> str:
    """A walk ``m`` [m] in millimetres for a figure key, with no dot (keys are dotted paths):
    0.002 -> ``2``, 0.0025 -> ``2p5``."""
    return f"{m * 1e3:g}".replace(".", "p")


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


def results_path(name: str) -> Path:
    """``benchmarks/results/NAME.json``."""
    return RESULTS / f"{name}.json"


def committed_figures(name: str) -> dict[str, float]:
    """The ``"figures"`` mapping of ``results/NAME.json``; empty when the file or the mapping
    is missing. Raises ``SystemExit`` naming the file when it is not JSON."""
    path = results_path(name)
    if not path.exists():
        return {}
    try:
        figures = json.loads(path.read_text()).get("figures", {})
    except (ValueError, AttributeError) as err:
        raise SystemExit(f"{path}: not a results file ({err})") from None
    return {k: float(v) for k, v in figures.items()}


def gate_figures(
    name: str,
    measured: Mapping[str, float],
    tolerance: float = 0.10,
    atol: float = 0.0,
    select: Callable[[str], bool] | None = None,
) -> list[str]:
    """Each committed figure of ``results/NAME.json`` (those whose key ``select`` accepts)
    against ``measured[KEY]``: a hit when ``|got - committed| <= tolerance * |committed| +
    atol``. Prints a line per figure; returns the misses (a figure not measured is one)."""
    misses = []
    for key, claim in committed_figures(name).items():
        if select is not None and not select(key):
            continue
        got = measured.get(key)
        good = got is not None and math.isfinite(got)
        good = good and abs(got - claim) <= tolerance * abs(claim) + atol
        shown = "-" if got is None else f"{got:.4g}"
        print(f"  results/{name}.json {key:40s} {shown:>9s} vs {claim:<9.4g} {_verdict(good)}")
        if not good:
            misses.append(f"results/{name}.json {key} = {claim:.4g}, this run {shown}")
    return misses


def _verdict(good: bool) -> str:
    return "OK" if good else "MISSED"


def write_json(
    path: Path, obj: object, indent: int = 1, dumps: Callable[[object], str] | None = None
) -> Path:
    """``obj`` as JSON text (``json.dumps`` with ``indent``, or ``dumps``; a final newline) at
    ``path``, its folder made, whole or not at all (``datasets.io.atomic_write_bytes``).
    Returns the path."""
    from roverslam.datasets.io import atomic_write_bytes

    path = Path(path)
    text = dumps(obj) if dumps is not None else json.dumps(obj, indent=indent)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, (text + "\n").encode())
    return path


def finish(path: Path, obj: object, misses: list[str], **write: object) -> int:
    """The end of a run: its results file written (``write_json(path, obj, **write)``), named,
    each miss printed (``MISSED ...``) and a verdict; the exit status, 1 on a miss."""
    print(f"wrote {write_json(path, obj, **write)}")
    for miss in misses:
        print(f"MISSED {miss}")
    print(f"{len(misses)} target(s) missed" if misses else "OK", flush=True)
    return 1 if misses else 0


def update_figures(name: str, measured: Mapping[str, float], **extra: object) -> Path:
    """Rewrite ``results/NAME.json`` with ``measured`` as its ``"figures"`` (all of them: the
    old figures go; non-finite values are left out), ``extra`` and the run's ``source`` beside
    them; the file's other keys are kept. Returns the path."""
    path = results_path(name)
    old = json.loads(path.read_text()) if path.exists() else {}
    old.update(extra)
    when = time.strftime("%Y-%m-%d", time.gmtime())
    module = f"python -m benchmarks.{Path(sys.argv[0]).stem}"  # the module run (``-m``)
    old["source"] = f"measured by {module} --update on {when} (UTC)"
    old["figures"] = {
        k: float(v) for k, v in sorted(measured.items()) if v is not None and math.isfinite(v)
    }
    write_json(path, old)
    print(f"wrote {path.relative_to(RESULTS.parents[1])} ({len(old['figures'])} figures)")
    return path
