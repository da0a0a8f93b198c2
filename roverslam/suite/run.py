"""Running a suite: checking every entry, the variants, the pairs and the output folder before
the first run, sweeping each entry (resumable), and gathering the runs' statistics."""

from __future__ import annotations

import hashlib
import json
import logging
from concurrent.futures import Executor
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.io import atomic_write_bytes

from .file import Suite, SuiteEntry, entry_runs, entry_scenario, load_suite
from .measure import RESOURCES, MeasuredExecutor
from .output import BOX_METRICS, _write_outputs
from .stats import (
    PAIR_METRICS,
    RANKING_METRIC,
    _pair_totals,
    entry_pairs,
    entry_statistics,
    precision_table,
    ranking,
    resources,
    run_values,
)

log = logging.getLogger(__name__)

ENTRY_RECORD = "suite-entry.json"  # per entry folder: what its runs were made with
MARKER = "roverslam suite"  # suite.json's "kind": a file this module wrote
DEFAULT_VARIANTS = "dr,ekf,ekf-all,ekf-fej,ekf-all-fej,isam2"  # as ``roverslam sweep``


def parse_pairs(specs: list[str], variants: list[str], association: str) -> list[tuple[str, str]]:
    """``"A:B"`` pairs as run names; default: each variant against the first. A ConfigError
    names the pair when a side is unknown or not among ``variants``."""
    from roverslam.bench import parse_variants

    if not specs:
        return [(v, variants[0]) for v in variants[1:]]
    out = []
    for spec in specs:
        sides = [s.strip() for s in spec.split(":")]
        if len(sides) != 2 or not all(sides):
            raise ConfigError(f"--pair: expected A:B, got {spec!r}")
        a, b = (parse_variants([s], association)[0] for s in sides)
        for name in (a, b):
            if name not in variants:
                raise ConfigError(f"--pair {spec}: {name} is not among the variants run")
        if a == b:
            raise ConfigError(f"--pair {spec}: a variant against itself")
        out.append((a, b))
    return list(dict.fromkeys(out))


def _outputs(out: Path) -> list[Path]:
    return [out / "suite.json", out / "suite.md", *(out / f"box_{m}.png" for m in BOX_METRICS)]


def _check_outputs(out: Path, entries: list[str]) -> None:
    """Refuse before any run to overwrite what roverslam did not write: suite.json must be
    ours (``kind``), the others listed in its ``files``; no output or entry folder may be a
    symlink."""
    previous: dict[str, Any] = {}
    sj = out / "suite.json"
    if sj.is_symlink():
        raise DatasetError(f"{sj}: a symlink; refusing to write through it")
    if sj.exists():
        try:
            previous = json.loads(sj.read_text())
        except (OSError, ValueError):
            previous = {}
        if not isinstance(previous, dict) or previous.get("kind") != MARKER:
            raise DatasetError(f"{sj}: not a suite.json roverslam wrote; refusing to overwrite")
    ours = {str(f) for f in (previous.get("files") or {}).values()}
    for p in _outputs(out)[1:]:
        if p.is_symlink() or (p.exists() and p.name not in ours):
            raise DatasetError(f"{p}: not written by this suite's last run; refusing to overwrite")
    for name in entries:
        if (out / name).is_symlink():
            raise DatasetError(f"{out / name}: a symlink; refusing to follow it")


@dataclass(frozen=True)
class _Setup:
    """A suite run as checked before its first run: the suite, the variants' run names, the
    pairs, each entry's (label, scenario, runs, entry) and the bench options."""

    suite_file: Path
    suite: Suite
    names: list[str]
    pairs: list[tuple[str, str]]
    plan: list[tuple[str, Scenario, range, SuiteEntry]]
    opts: dict[str, Any]


def _setup(
    suite_file: Path,
    variants: list[str],
    bench_options: dict[str, Any] | None,
    seeds: str | None,
    pairs: list[str] | None,
) -> _Setup:
    """Read the suite, its variants, pairs and every entry's scenario; a ConfigError names the
    file, entry and field."""
    from roverslam.variants import parse_variants

    suite = load_suite(suite_file)
    opts = dict(bench_options or {})
    names = parse_variants(variants, opts.get("association", "jcbb"))
    try:
        pair_list = parse_pairs(list(pairs or suite.pairs), names, opts.get("association", "jcbb"))
    except ConfigError as err:
        if pairs:
            raise
        raise ConfigError(f"{suite_file}: pairs: {err}") from None
    plan = [
        (e.label, entry_scenario(suite_file, suite, i), entry_runs(suite, e, seeds), e)
        for i, e in enumerate(suite.entries)
    ]
    return _Setup(suite_file, suite, names, pair_list, plan, opts)


def _prepare(out: Path, s: _Setup) -> None:
    """Create ``out``, refuse outputs and entry folders roverslam did not write, then record
    what each entry's runs are made with (``ENTRY_RECORD``)."""
    from roverslam.generate import extraction_stamp

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create folder: {err.strerror}") from None
    _check_outputs(out, [p[0] for p in s.plan])
    records = {
        label: {
            "kind": MARKER,
            "scenario_digest": sc.digest(),
            "root_seed": sc.seed if e.root_seed is None else e.root_seed,
            "setting": s.opts,
            "variants": s.names,
            "extraction": extraction_stamp(),  # runs made by another extractor are not reused
        }
        for label, sc, _, e in s.plan
    }
    for label, rec in records.items():
        _check_entry(out / label, rec)
    for label, rec in records.items():
        _write_json_file(out / label / ENTRY_RECORD, rec)


def _entry_result(
    s: _Setup,
    item: tuple[str, Scenario, range, SuiteEntry],
    folder: Path,
    summary: dict[str, Any],
    bootstrap: tuple[int, int],
) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    """suite.json's record of one swept entry (``summary``: the sweep's) and its runs' values;
    ``bootstrap``: (seed, resamples)."""
    from roverslam.sweep import read_metrics, run_dir

    label, sc, runs, e = item
    seed, resamples = bootstrap
    dirs = [run_dir(folder, i) for i in runs]
    metrics = [read_metrics(d / "metrics.json") for d in dirs]
    usage = [_read_record(d / RESOURCES) for d in dirs]
    values = run_values(metrics, summary["variants"])
    table = entry_statistics(label, values, seed, resamples)
    record = {
        "scenario": sc.name,
        "scenario_digest": sc.digest(),
        "file": e.file,
        "set": e.set,
        "runs": [runs.start, runs.stop],
        "root_seed": summary["root_seed"],
        "skipped": summary["skipped"],
        "ranking": ranking(table),
        "stats": table,
        "pairs": entry_pairs(values, s.pairs, len(runs)),
        "precision": precision_table(label, values, seed, resamples),
        "resources": resources(values, usage),
    }
    return record, values


def _suite_result(
    s: _Setup, setting: Any, entries: dict[str, Any], bootstrap: tuple[int, int]
) -> dict[str, Any]:
    """suite.json: the suite, the variants, the methods of the statistics, every entry."""
    from roverslam.slam.statistics import CONFIDENCE

    seed, resamples = bootstrap
    return {
        "kind": MARKER,
        "suite": {
            "name": s.suite.name,
            "version": s.suite.version,
            "description": s.suite.description,
            "file": str(s.suite_file),
            "digest": hashlib.sha256(s.suite_file.read_bytes()).hexdigest(),
        },
        "variants": s.names,
        "setting": setting,
        "ranking_metric": RANKING_METRIC,
        "lower_is_better": True,
        "pair_metrics": list(PAIR_METRICS),
        "bootstrap": {
            "method": "percentile (Efron & Tibshirani 1993)",
            "statistic": "median",
            "resamples": resamples,
            "confidence": CONFIDENCE,
            "seed": seed,
        },
        "wilcoxon": {
            "test": "scipy.stats.wilcoxon, two-sided, paired by run",
            "zero_differences": "ties: dropped before the test (Wilcoxon 1945), counted",
            "nan_pairs": "dropped and counted",
        },
        "entries": entries,
        "overall": {"pairs": _pair_totals(entries)},
        "files": {},
    }


def run_suite(
    suite_file: Path,
    variants: list[str],
    out: Path,
    *,
    executor: Executor | None = None,
    bench_options: dict[str, Any] | None = None,
    seeds: str | None = None,
    pairs: list[str] | None = None,
    keep_data: bool = False,
    progress: bool = False,
    bootstrap_seed: int = 0,
    resamples: int | None = None,
    plugins: tuple[str, ...] | list[str] = (),
) -> dict[str, Any]:
    """Sweep every entry of the suite in ``suite_file`` into ``out/<entry>/`` (finished runs
    skipped), then write ``out/suite.json``, ``out/suite.md`` and the box plots; returns the
    suite.json dict. ``seeds`` replaces every entry's; ``pairs``: ``"A:B"`` (default: each
    variant against the first). Every entry's scenario, the variants and the pairs are
    checked before the first run: a ConfigError names the file, entry and field.
    ``bootstrap_seed`` seeds the intervals (same seed, same bits). ``plugins``: ``--plugin
    module:attr`` references, loaded here and in every worker (``sweep``)."""
    from roverslam.slam.statistics import BOOTSTRAP_RESAMPLES
    from roverslam.sweep import make_executor, sweep
    from roverslam.variants import load_plugins

    load_plugins(plugins)
    s = _setup(Path(suite_file), variants, bench_options, seeds, pairs)
    bootstrap = (bootstrap_seed, resamples or BOOTSTRAP_RESAMPLES)
    out = Path(out)
    _prepare(out, s)
    entries: dict[str, Any] = {}
    box: dict[str, dict[str, dict[str, np.ndarray]]] = {m: {} for m in BOX_METRICS}
    setting = None
    with ExitStack() as stack:
        measured = MeasuredExecutor(executor or stack.enter_context(make_executor(1)))
        for item in s.plan:
            label, sc, runs, e = item
            log.info("suite %s: entry %s, runs %d:%d", s.suite.name, label, runs.start, runs.stop)
            summary = sweep(
                sc,
                runs,
                s.names,
                out / label,
                root_seed=e.root_seed,
                executor=measured,
                bench_options=s.opts,
                keep_data=keep_data,
                progress=progress,
                plugins=tuple(plugins),
            )
            setting = setting or summary.get("setting")
            entries[label], values = _entry_result(s, item, out / label, summary, bootstrap)
            for m in BOX_METRICS:
                box[m][label] = {v: per[m] for v, per in values.items() if m in per}
    result = _suite_result(s, setting, entries, bootstrap)
    _write_outputs(out, result, box)
    return result


def _check_entry(folder: Path, record: dict[str, Any]) -> None:
    """An entry's folder holds only runs of this scenario, setting, root seed and variants
    (sweep resumes any finished run it finds, whatever made it): its ``suite-entry.json``
    must match ``record``; a folder with runs and no record is refused."""
    path = folder / ENTRY_RECORD
    if path.is_symlink():
        raise DatasetError(f"{path}: a symlink; refusing to follow it")
    previous = _read_record(path)
    if previous is None:
        if path.exists() or (folder.is_dir() and any(folder.glob("seed-*"))):
            raise DatasetError(
                f"{folder}: holds runs this suite did not record ({ENTRY_RECORD}); "
                "write the suite into another --out"
            )
        return
    plain = json.loads(json.dumps(record))
    for key, want in plain.items():
        if previous.get(key) != want:
            raise DatasetError(
                f"{path}: {key} was {previous.get(key)!r}, now {want!r}: its finished runs "
                "would be reused as they are; write the suite into another --out"
            )


def _write_json_file(path: Path, obj: Any) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{path.parent}: cannot create folder: {err.strerror}") from None
    atomic_write_bytes(path, (json.dumps(obj, indent=1) + "\n").encode())


def _read_record(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
