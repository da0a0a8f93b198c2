"""``roverslam sweep``: Monte Carlo over seeds, one run (generate, then bench) per seed.

Seeds come from ``numpy.random.SeedSequence(root).spawn(n)`` (run i gets child i, whatever the
range asked for), turned into a 32-bit integer seed for ``generate``. Runs go through a
``concurrent.futures.Executor``: a process pool by default, or Dask distributed's
``Client.get_executor()`` for a scheduler address or a local cluster, so the same code scales
from a laptop to a cluster. Each run writes ``DIR/seed-NNNN/metrics.json`` (the bench's schema)
and is skipped on restart once that file exists. The result is a table of mean, median and
spread (standard deviation, min, max) per variant and metric, and error against distance.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import math
from concurrent.futures import Executor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.io import atomic_write_bytes
from roverslam.executor import make_executor  # the sweep's executor, also imported from here
from roverslam.jsonio import read_json_object

log = logging.getLogger(__name__)
STATS = ("mean", "median", "std", "min", "max", "n")


def parse_seeds(spec: str) -> range:
    """``"A:B"`` -> runs A..B-1; ``"N"`` -> runs 0..N-1; ConfigError unless
    ``0 <= A < B <= 100,000`` (run i's seed is child i of ``SeedSequence(root).spawn(B)``,
    B children made whatever A is)."""
    max_runs = 100_000
    spec = str(spec).strip()
    parts = spec.split(":", 1) if ":" in spec else ["0", spec]
    if not all(p.strip().isascii() and p.strip().isdigit() for p in parts):
        raise ConfigError(f"--seeds: expected A:B or N (whole numbers), got {spec[:40]!r}")
    a, b = (int(p) for p in parts)
    if not a < b:
        raise ConfigError(f"--seeds: need 0 <= A < B, got {spec!r}")
    if b > max_runs:
        raise ConfigError(f"--seeds: B is {b:,}; at most {max_runs:,} runs in a sweep")
    return range(a, b)


def run_seeds(root: int, runs: range) -> list[int]:
    """The integer seed of each run: child i of ``SeedSequence(root).spawn(n)``."""
    children = np.random.SeedSequence(root).spawn(runs.stop)
    return [int(children[i].generate_state(1, dtype=np.uint32)[0]) for i in runs]


def run_dir(out: Path, index: int) -> Path:
    return Path(out) / f"seed-{index:04d}"


def read_metrics(path: Path) -> dict[str, Any] | None:
    """A finished run's metrics, or None when absent or unreadable (then it is redone)."""
    data = read_json_object(path)
    return data if data is not None and isinstance(data.get("variants"), dict) else None


def run_one(
    scenario: Scenario,
    index: int,
    seed: int,
    variants: list[str],
    out: Path,
    bench_options: dict[str, Any],
    keep_data: bool = False,
    paper_variants: list[str] | None = None,
    plugins: tuple[str, ...] = (),
) -> dict[str, Any]:
    """One Monte Carlo run: generate the dataset, bench the variants, write metrics.json and
    coverage.json (the extraction's recall against the ideal sensor, perception/evaluation.py);
    with ``paper_variants``, also bench those in the paper's setting into ``paper/``. The
    dataset is written without its scans (``generate(point_files=False)``: the same
    observations) unless it is kept or a variant registers scans (KISS-ICP). ``plugins``:
    the ``--plugin module:attr`` references, loaded in this process (a pool's or Dask's
    worker) before the variants are looked up; entry-point plug-ins load by themselves."""
    from roverslam.bench import PAPER_SETTING, run_bench
    from roverslam.perception.evaluation import dataset_coverage
    from roverslam.variants import load_plugins, spec

    load_plugins(plugins)
    rd = run_dir(out, index)
    done = read_metrics(rd / "metrics.json")
    paper = read_metrics(rd / "paper" / "metrics.json") if paper_variants else None
    coverage = read_json_object(rd / "coverage.json")
    if done is not None and (paper is not None or not paper_variants) and coverage is not None:
        return _result(index, seed, done, paper, coverage, skipped=True)
    data = rd / "dataset"
    scans = any("scans" in spec(n).needs for n in variants)
    ds, light = _open_generated(scenario, data, seed, scans, keep_data)
    if done is None:
        done = run_bench(ds, variants, rd, seed=seed, **({"figures": False} | bench_options))
        write_error_series(rd, done)
    if coverage is None:
        coverage = dataset_coverage(light)
        _write_json(rd / "coverage.json", coverage)
    if paper_variants and paper is None:
        paper = run_bench(
            light,
            paper_variants,
            rd / "paper",
            seed=seed,
            figures=False,
            **PAPER_SETTING,
        )
    if not keep_data:
        _clear_dataset(data)
    return _result(index, seed, done, paper, coverage, skipped=False)


def _open_generated(scenario: Scenario, data: Path, seed: int, scans: bool, keep_data: bool):
    """The run's dataset at ``data`` (generated, or resumed from what a killed run left) and
    its observations-only view (the same object without ``scans``)."""
    from roverslam.datasets.format import has_point_files, read_manifest, started_with_point_files
    from roverslam.datasets.loaders import open as open_dataset
    from roverslam.generate import extracted_otherwise, generate

    try:
        manifest = read_manifest(data)
    except DatasetError:  # absent or unfinished: generate (resuming what a killed run left)
        manifest = None
    stale = manifest is not None and extracted_otherwise(manifest)
    if manifest is None or stale or (scans and not has_point_files(manifest)):
        point_files = scans or keep_data or started_with_point_files(data)
        # a complete dataset lacking the scans a variant needs, or whose observations another
        # extractor made, is made again
        generate(
            scenario, data, seed=seed, workers=1, point_files=point_files, force=bool(manifest)
        )
    ds = open_dataset(data, verify="sizes", scans=scans)
    light = open_dataset(data, verify="sizes", scans=False) if scans else ds  # observations only
    return ds, light


def _clear_dataset(data: Path) -> None:
    """The files generate wrote at ``data``, removed; nothing else (a foreign file stays,
    named in a warning)."""
    from roverslam.datasets.format import DATASET_ENTRIES
    from roverslam.datasets.io import clear_output

    left = clear_output(data, DATASET_ENTRIES)
    if left:
        log.warning("%s: kept, it holds files roverslam did not write: %s", data, left)


def _write_json(path: Path, obj: Any) -> None:
    """``obj`` as valid JSON (numpy made plain, non-finite None), written atomically."""
    from roverslam.bench import clean_json

    atomic_write_bytes(path, (json.dumps(clean_json(obj), indent=1) + "\n").encode())


def _result(index, seed, metrics, paper, coverage, skipped: bool) -> dict[str, Any]:
    return {
        "index": index,
        "seed": seed,
        "metrics": metrics,
        "paper": paper,
        "coverage": coverage,
        "skipped": skipped,
    }


def _finished(out: Path, runs: range, seeds: list[int], paper_variants: list[str] | None):
    """(results of the runs already on disk, (index, seed) of those still to run)."""
    results: list[dict[str, Any]] = []
    todo = []
    for i, s in zip(runs, seeds, strict=True):
        rd = run_dir(out, i)
        m = read_metrics(rd / "metrics.json")
        p = read_metrics(rd / "paper" / "metrics.json") if paper_variants else None
        c = read_json_object(rd / "coverage.json")
        if m is not None and c is not None and (p is not None or not paper_variants):
            results.append(_result(i, s, m, p, c, skipped=True))
        else:
            todo.append((i, s))
    return results, todo


def _plots_and_consistency(out: Path, results: list[dict[str, Any]], summary: dict) -> None:
    """Monte Carlo consistency (``consistency.json``, ``anees.png``) and the error against
    distance (``error_vs_distance.png``) over the runs, named in ``summary``."""
    consistency = mc_consistency_table([run_dir(out, r["index"]) for r in results])
    if consistency:
        from roverslam.sweep_viz import plot_anees

        summary["consistency"] = {
            n: {k: (v if not isinstance(v, dict) else _scalars(v)) for k, v in c.items()}
            for n, c in consistency.items()
        }
        _write_json(out / "consistency.json", consistency)
        summary["consistency_plot"] = str(plot_anees(consistency, out / "anees.png"))
    series = error_series([run_dir(out, r["index"]) for r in results])
    if series:
        from roverslam.sweep_viz import plot_error_vs_distance

        summary["plot"] = str(plot_error_vs_distance(series, out / "error_vs_distance.png"))


def sweep(
    scenario: Scenario,
    runs: range,
    variants: list[str],
    out: Path,
    *,
    root_seed: int | None = None,
    executor: Executor | None = None,
    bench_options: dict[str, Any] | None = None,
    keep_data: bool = False,
    progress: bool = False,
    paper_variants: list[str] | None = None,
    plugins: tuple[str, ...] | list[str] = (),
) -> dict[str, Any]:
    """Run every seed (skipping finished ones), then write ``summary.json``/``summary.csv``
    and the error-against-distance plot; returns the summary. ``paper_variants``: also bench
    these in the paper's setting (ideal observations, oracle association) on the same data,
    summarised apart (``table_paper``). ``plugins``: ``--plugin module:attr`` references,
    loaded here and in every worker."""
    from roverslam.variants import load_plugins, parse_variants

    plugins = tuple(plugins)
    load_plugins(plugins)

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create folder: {err.strerror}") from None
    root = scenario.seed if root_seed is None else root_seed
    seeds = run_seeds(root, runs)
    opts = dict(bench_options or {})
    variants = parse_variants(variants, opts.get("association", "jcbb"))  # names as run
    if paper_variants:
        paper_variants = parse_variants(paper_variants, "oracle")
    results, todo = _finished(out, runs, seeds, paper_variants)
    args = (variants, out, opts, keep_data, paper_variants, plugins)
    results += _run_todo(scenario, todo, args, executor, len(seeds), len(results), progress)
    results.sort(key=lambda r: r["index"])
    summary = _summary(results, root, runs, variants, plugins, paper_variants)
    (out / "summary.csv").write_text(table_csv(summary["table"]))
    _plots_and_consistency(out, results, summary)
    _write_json(out / "summary.json", summary)
    return summary


def _run_todo(scenario, todo, args, executor, total, done, progress) -> list[dict[str, Any]]:
    """``run_one`` of each (index, seed) in ``todo`` with ``args``, on ``executor`` (or a
    one-process pool), in the order they finish; a progress bar over ``total`` runs, ``done``
    of them already finished."""
    from tqdm import tqdm

    results: list[dict[str, Any]] = []
    bar = tqdm(total=total, initial=done, desc="sweep", unit="run", disable=not progress)
    try:
        if todo:
            with contextlib.ExitStack() as stack:
                ex = executor or stack.enter_context(make_executor(1))
                futs = [ex.submit(run_one, scenario, i, s, *args) for i, s in todo]
                for fut in as_completed(futs):
                    results.append(fut.result())
                    bar.update(1)
    finally:
        bar.close()
    return results


def _summary(results, root, runs, variants, plugins, paper_variants) -> dict[str, Any]:
    """summary.json's content over the runs' ``results`` (sorted by index)."""
    summary = {
        "root_seed": root,
        "runs": [runs.start, runs.stop],
        "variants": variants,
        "plugins": list(plugins),
        "seeds": {f"seed-{r['index']:04d}": r["seed"] for r in results},
        "skipped": sum(r["skipped"] for r in results),
        "setting": results[0]["metrics"]["options"].get("setting") if results else None,
        "table": summarise([r["metrics"] for r in results]),
        "coverage": summarise_coverage([r["coverage"] for r in results]),
    }
    if paper_variants:
        summary["paper_variants"] = paper_variants
        summary["table_paper"] = summarise([r["paper"] for r in results])
    return summary


def mc_consistency_table(run_dirs: list[Path]) -> dict[str, dict[str, Any]]:
    """Monte Carlo consistency per variant over the runs' ``consistency.json`` series
    (slam/metrics.py ``mc_consistency``): pose ANEES (3 dof), position ANEES (2 dof), ANIS;
    runs are aligned by epoch and cut to the shortest."""
    from roverslam.slam import metrics as M

    per: dict[str, list[dict[str, list[float]]]] = {}
    for rd in run_dirs:
        data = read_json_object(rd / "consistency.json") or {}
        for name, series in data.items():
            if series:
                per.setdefault(name, []).append(series)
    out: dict[str, dict[str, Any]] = {}
    for name, runs in per.items():
        entry: dict[str, Any] = {"runs": len(runs)}
        for key, dof in (("nees_pose", 3), ("nees_position", 2)):
            rows = [r[key] for r in runs if r.get(key)]
            if len(rows) >= 2:
                n = min(len(r) for r in rows)
                entry[f"a{key}"] = M.mc_consistency(
                    np.array([r[:n] for r in rows], dtype=float), dof
                )
        rows = [r for r in runs if r.get("nis_sum")]
        if len(rows) >= 2:
            n = min(len(r["nis_sum"]) for r in rows)
            sums = np.array([r["nis_sum"][:n] for r in rows], dtype=float)
            dofs = 2.0 * np.array([r["nis_count"][:n] for r in rows], dtype=float)
            entry["anis"] = M.mc_consistency(sums, dofs)
        if len(entry) > 1:
            out[name] = entry
    return out


def _scalars(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if not isinstance(v, np.ndarray)}


def summarise_coverage(covs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and range over the runs of the extraction's recall figures."""
    out: dict[str, Any] = {}
    keys = {"recall": lambda c: c["recall"], "recall_near_big": lambda c: c["recall_near_big"]}
    for row in covs[0]["by_range"] if covs else []:
        name = f"recall_{row['lo']:g}_{row['hi']:g}m"
        keys[name] = lambda c, lo=row["lo"]: next(
            r["recall"] for r in c["by_range"] if r["lo"] == lo
        )
    for name, get in keys.items():
        a = _finite([v for v in (get(c) for c in covs) if v is not None])
        out[name] = {
            "median": float(np.median(a)) if a.size else None,
            "min": float(a.min()) if a.size else None,
            "max": float(a.max()) if a.size else None,
            "n": int(a.size),
        }
    return out


def _finite(values: list[float]) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    return a[np.isfinite(a)]


def summarise(metrics: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """{variant: {metric: {mean, median, std, min, max, n}}} over the runs' scalar metrics
    (non-finite values are left out and counted by ``n``)."""
    collected: dict[str, dict[str, list[float]]] = {}
    for m in metrics:
        for variant, vals in m["variants"].items():
            for key, v in vals.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    collected.setdefault(variant, {}).setdefault(key, []).append(float(v))
    table: dict[str, dict[str, dict[str, float]]] = {}
    for variant, per in collected.items():
        for key, values in per.items():
            a = _finite(values)
            stats = dict.fromkeys(STATS, math.nan)
            if a.size:
                stats.update(
                    mean=float(a.mean()),
                    median=float(np.median(a)),
                    std=float(a.std(ddof=1)) if a.size > 1 else 0.0,
                    min=float(a.min()),
                    max=float(a.max()),
                )
            stats["n"] = int(a.size)
            table.setdefault(variant, {})[key] = stats
    return table


def table_csv(table: dict[str, dict[str, dict[str, float]]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["variant", "metric", *STATS])
    for variant, per in table.items():
        for key, stats in per.items():
            w.writerow([variant, key, *(repr(stats[s]) for s in STATS)])
    return buf.getvalue()


def format_table(
    table: dict[str, dict[str, dict[str, float]]],
    metrics: list[str] | None = None,
) -> str:
    """A fixed-width text table (variant, metric, mean, median, std, min, max, n)."""
    lines = [
        f"{'variant':24s} {'metric':22s} {'mean':>10s} {'median':>10s} {'std':>10s} "
        f"{'min':>10s} {'max':>10s} {'n':>4s}"
    ]
    for variant, per in table.items():
        for key, st in per.items():
            if metrics is not None and key not in metrics:
                continue
            lines.append(
                f"{variant:24s} {key:22s} {st['mean']:10.4g} {st['median']:10.4g} "
                f"{st['std']:10.4g} {st['min']:10.4g} {st['max']:10.4g} {st['n']:4d}"
            )
    return "\n".join(lines)


SERIES = "error_vs_distance.json"


def write_error_series(rd: Path, metrics: dict[str, Any]) -> Path:
    """``DIR/seed-NNNN/error_vs_distance.json``: per variant, the origin-aligned position
    error [m] (the estimate moved so its first pose is the true first pose) against the distance
    travelled [m], every 10 m: the bench's ``error_vs_distance`` (slam/metrics.py)."""
    out = {
        v: {
            "distance_m": m["error_vs_distance"]["distance_m"],
            "error_m": m["error_vs_distance"]["error_origin_m"],
        }
        for v, m in metrics["variants"].items()
        if "error_vs_distance" in m
    }
    path = rd / SERIES
    path.write_text(json.dumps(out) + "\n")
    return path


def error_series(dirs: list[Path]) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """{variant: [(distance [m], origin-aligned error [m]) per run]} from the runs' files."""
    series: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for d in dirs:
        try:
            curves = json.loads((d / SERIES).read_text())
        except (OSError, ValueError):
            continue
        for variant, c in curves.items():
            series.setdefault(variant, []).append(
                (np.asarray(c["distance_m"], float), np.asarray(c["error_m"], float))
            )
    return series
