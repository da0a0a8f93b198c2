"""Suites: a named, versioned list of scenarios x seeds, run as one sweep per entry, scored
with medians, bootstrap intervals and paired tests (slam/statistics.py).

A suite is a YAML file (``scenarios/suites/*.yaml``)::

    name: lidars
    version: 1
    description: the paper's scenario under two LIDARs
    seeds: "0:10"                       # default for the entries ("A:B" or N)
    variants: [dr, ekf, isam2]          # default for ``--variants``
    entries:
      - name: vlp16
        set: {sensors.lidar.preset: VLP-16}   # no ``file``: the paper's scenario
      - name: dense
        file: ../ci.yaml                     # relative to the suite file
        set: {site.rocks.count: 400}         # dotted overrides of the scenario's keys
        seeds: 3

Each entry is swept by ``roverslam.sweep.sweep`` into ``DIR/<entry>/`` (resumable: a finished
run is skipped), then every run's metrics.json is read back and ``DIR/suite.json`` written:
per entry, variant and metric the median, interquartile range and percentile-bootstrap 95 %
interval of the median; the variants ranked by ``ate_se2_rmse_m``; paired comparisons (wins
and the Wilcoxon signed-rank p-value) on ``PAIR_METRICS``; each run's peak resident memory,
measured around ``run_one`` in its worker process (``measure_call``: ``resources.json``).
Each entry folder records what its runs were made with (``suite-entry.json``: scenario
digest, setting, root seed, variants); a rerun that differs is refused, since the sweep would
reuse the finished runs as they are.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import math
import re
import zlib
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Executor, Future
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from roverslam.datasets.config import Scenario, scenario_from_dict
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.io import atomic_write_bytes

log = logging.getLogger(__name__)

SUITES_DIR = Path(__file__).resolve().parents[1] / "scenarios" / "suites"
RANKING_METRIC = "ate_se2_rmse_m"  # SE(2)-aligned ATE: no error of the start pose moves it
PAIR_METRICS = (RANKING_METRIC, "final_error_origin_m")
BOX_METRICS = (RANKING_METRIC, "final_error_origin_m", "runtime_s")
PRECISION = 0.10  # relative half-width of the median's interval the seed count aims at
RESOURCES = "resources.json"  # per run, beside its metrics.json: peak RSS and CPU time
ENTRY_RECORD = "suite-entry.json"  # per entry folder: what its runs were made with
MARKER = "roverslam suite"  # suite.json's "kind": a file this module wrote
DEFAULT_VARIANTS = "dr,ekf,ekf-all,ekf-fej,ekf-all-fej,isam2"  # as ``roverslam sweep``
_NAME = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"  # a folder name: no separators, no dot-dot


# -- the suite file -------------------------------------------------------------------------


def _check_seeds(spec: str | int | None) -> str | int | None:
    from roverslam.sweep import parse_seeds

    if spec is not None:
        try:
            parse_seeds(str(spec))
        except ConfigError as err:
            raise ValueError(str(err).removeprefix("--seeds: ")) from None
    return spec


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SuiteEntry(_Model):
    """One scenario of a suite: a scenario file (or the paper's), dotted overrides, seeds."""

    name: str | None = Field(None, pattern=_NAME, description="its folder (default: file stem)")
    file: str | None = Field(None, description="scenario YAML relative to the suite file")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key: value overrides")
    seeds: str | int | None = Field(None, description='"A:B" or N (default: the suite\'s)')
    root_seed: int | None = Field(None, ge=0, description="default: the scenario's seed")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: str | int | None) -> str | int | None:
        return _check_seeds(v)

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        return Path(self.file).stem if self.file else "paper"


class Suite(_Model):
    """A named, versioned list of scenario entries (module notes)."""

    name: str = Field(pattern=_NAME)
    version: int | str
    description: str = ""
    seeds: str | int = "0:10"
    variants: list[str] | None = None
    pairs: list[str] = Field(default_factory=list, description='"A:B": A against B')
    entries: list[SuiteEntry] = Field(min_length=1)

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: str | int) -> str | int:
        return _check_seeds(v)

    @model_validator(mode="after")
    def _unique(self) -> Suite:
        seen: set[str] = set()
        for i, e in enumerate(self.entries):
            if e.label in seen:
                raise ValueError(f"entries.{i}: a second entry named {e.label!r} (give it a name)")
            seen.add(e.label)
        return self


class _SuiteLoader(yaml.SafeLoader):
    """Safe YAML where ``2:5`` is the string "2:5", not YAML 1.1's base-60 integer 125."""


_SuiteLoader.yaml_implicit_resolvers = {
    k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
for _c in "0123456789":
    _SuiteLoader.yaml_implicit_resolvers.setdefault(_c, []).insert(
        0, ("tag:yaml.org,2002:str", re.compile(r"^\d+:\d+$"))
    )


def _read_yaml(path: Path, what: str) -> Any:
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {what}: {err.strerror}") from None
    try:
        return yaml.load(text, Loader=_SuiteLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None


def _format_errors(err: ValidationError, source: str) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown field (misspelled key?)"
        inp = e.get("input")
        got = "" if e["type"] == "extra_forbidden" or isinstance(inp, dict) else f" (got {inp!r})"
        lines.append(f"{source}: {loc + ': ' if loc else ''}{msg}{got}")
    return "\n".join(lines)


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite YAML; a ConfigError names the file and each bad field."""
    path = Path(path)
    data = _read_yaml(path, "suite")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping, got {type(data).__name__}")
    try:
        return Suite.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_errors(err, str(path))) from None


def find_suite(name_or_file: str | Path, folder: Path = SUITES_DIR) -> Path:
    """A suite file: ``name_or_file`` itself when it is a file, else ``folder/NAME.yaml``."""
    p = Path(name_or_file)
    if p.is_file():
        return p
    if re.match(_NAME, str(name_or_file)) and (folder / f"{name_or_file}.yaml").is_file():
        return folder / f"{name_or_file}.yaml"
    known = ", ".join(sorted(q.stem for q in folder.glob("*.yaml"))) or "none"
    raise ConfigError(f"suite {name_or_file!r}: no such file, nor in {folder} (known: {known})")


def list_suites(folder: Path = SUITES_DIR) -> list[dict[str, Any]]:
    """Name, version, description, entries and runs of every suite in ``folder``; a file
    that does not validate (the suite or an entry's scenario) is listed with its error."""
    out = []
    for path in sorted(folder.glob("*.yaml")):
        try:
            s = load_suite(path)
            for i in range(len(s.entries)):
                entry_scenario(path, s, i)
        except ConfigError as err:
            out.append({"file": str(path), "error": str(err)})
            continue
        runs = sum(len(entry_runs(s, e)) for e in s.entries)
        out.append(
            {
                "file": str(path),
                "name": s.name,
                "version": s.version,
                "description": s.description,
                "entries": [e.label for e in s.entries],
                "runs": runs,
            }
        )
    return out


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], source: str) -> dict:
    """``data`` (a scenario mapping) with each dotted ``key: value`` set, intermediate
    mappings created; a ConfigError names ``source`` and the key when a step is not a
    mapping."""
    out = json.loads(json.dumps(data))  # a deep copy of plain YAML data
    for key, value in overrides.items():
        parts = str(key).split(".")
        node = out
        for i, p in enumerate(parts[:-1]):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                where = ".".join(parts[: i + 1])
                raise ConfigError(f"{source}: set.{key}: {where} is not a mapping")
        if not all(parts):
            raise ConfigError(f"{source}: set.{key}: empty key part")
        node[parts[-1]] = value
    return out


def entry_scenario(suite_file: Path, suite: Suite, index: int) -> Scenario:
    """The scenario of entry ``index``: its file (relative to the suite file; none: the
    paper's scenario) with its overrides; a ConfigError names the suite file, the entry and
    the field."""
    e = suite.entries[index]
    source = f"{suite_file}: entries.{index} ({e.label})"
    data: Any = {}
    if e.file is not None:
        path = Path(suite_file).parent / e.file
        try:
            data = _read_yaml(path, "scenario")
        except ConfigError as err:
            raise ConfigError(f"{source}: file: {err}") from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: file: {path}: the top level must be a mapping")
        source = f"{source} {path}"
    return scenario_from_dict(apply_overrides(data, e.set, source), source)


def entry_runs(suite: Suite, entry: SuiteEntry, override: str | None = None) -> range:
    """The runs of ``entry``: ``override`` (``--seeds``), else its seeds, else the suite's."""
    from roverslam.sweep import parse_seeds

    spec = override if override is not None else entry.seeds
    return parse_seeds(str(spec if spec is not None else suite.seeds))


# -- peak memory around each run ------------------------------------------------------------


def measure_call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` in the worker, measured: when ``fn`` is a sweep run (it takes
    ``out`` and ``index``) that was not already finished, ``resources.json`` is written beside
    its metrics.json with the process's peak RSS during the run [MiB] and its CPU time [s]
    (getrusage deltas). The peak is VmHWM after resetting it (Linux); elsewhere getrusage's
    ru_maxrss, the process's peak so far (an upper bound: an earlier run in the same worker
    counts), as ``peak_rss_method`` says. One process's figures: a worker running several
    runs in threads at once shares its peak among them."""
    from roverslam.resources import measured
    from roverslam.sweep import run_dir

    try:
        bound = inspect.signature(fn).bind(*args, **kwargs).arguments
        rd = run_dir(Path(bound["out"]), int(bound["index"]))
    except (TypeError, KeyError, ValueError):
        return fn(*args, **kwargs)
    existed = (rd / "metrics.json").exists()
    with measured() as cost:
        result = fn(*args, **kwargs)
    if existed or (isinstance(result, dict) and result.get("skipped")):
        return result
    record = {k: cost[k] for k in ("peak_rss_mib", "peak_rss_method", "cpu_s", "wall_s")}
    try:
        atomic_write_bytes(rd / RESOURCES, (json.dumps(record, indent=1) + "\n").encode())
    except DatasetError as err:  # the run's figures stand without it
        log.warning("%s", err)
    return result


class MeasuredExecutor(Executor):
    """Submits every call through ``measure_call`` on ``inner`` (a process pool or Dask's
    executor); shutting it down leaves ``inner`` to its owner."""

    def __init__(self, inner: Executor) -> None:
        self.inner = inner

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self.inner.submit(measure_call, fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, **kwargs: Any) -> None:
        return None


# -- statistics over the runs ---------------------------------------------------------------


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def run_values(
    metrics: list[dict[str, Any] | None], variants: list[str]
) -> dict[str, dict[str, np.ndarray]]:
    """{variant: {metric: values, one per run (NaN where a run lacks it)}} over the scalar
    metrics of the runs' metrics.json (None: a run that has none)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for v in variants:
        rows = [((m or {}).get("variants") or {}).get(v) or {} for m in metrics]
        keys = list(dict.fromkeys(k for r in rows for k, x in r.items() if _number(x)))
        out[v] = {
            k: np.array([float(r[k]) if _number(r.get(k)) else math.nan for r in rows])
            for k in keys
        }
    return out


def _rng(seed: int, *names: str) -> np.random.Generator:
    """A generator of its own for each (entry, variant, metric): adding a variant to a suite
    leaves every other interval's bits as they were."""
    return np.random.default_rng([seed, zlib.crc32("\0".join(names).encode())])


def entry_statistics(
    entry: str,
    values: dict[str, dict[str, np.ndarray]],
    seed: int,
    resamples: int,
) -> dict[str, dict[str, dict[str, Any]]]:
    """{variant: {metric: {median, iqr, ci95: [lo, hi], n}}} (slam/statistics.py)."""
    from roverslam.slam.statistics import median_summary

    table: dict[str, dict[str, dict[str, Any]]] = {}
    for v, per in values.items():
        for k, x in per.items():
            s = median_summary(x, _rng(seed, entry, v, k), resamples)
            table.setdefault(v, {})[k] = {
                "median": s.median,
                "iqr": s.iqr,
                "ci95": list(s.ci95),
                "n": s.n,
            }
    return table


def entry_pairs(
    values: dict[str, dict[str, np.ndarray]], pairs: list[tuple[str, str]], n_runs: int
) -> list[dict[str, Any]]:
    """[{a, b, metric, n, wins_a, wins_b, ties, dropped, median_difference, statistic,
    p_value}] for each pair on ``PAIR_METRICS``, paired by run (lower is better)."""
    from roverslam.slam.statistics import compare_paired

    out = []
    missing = np.full(n_runs, math.nan)
    for a, b in pairs:
        for metric in PAIR_METRICS:
            c = compare_paired(values[a].get(metric, missing), values[b].get(metric, missing))
            out.append(
                {
                    "a": a,
                    "b": b,
                    "metric": metric,
                    "n": c.n,
                    "wins_a": c.wins,
                    "wins_b": c.losses,
                    "ties": c.ties,
                    "dropped": c.dropped,
                    "median_difference": c.median_difference,
                    "statistic": c.statistic,
                    "p_value": c.p_value,
                }
            )
    return out


def ranking(table: dict[str, dict[str, dict[str, Any]]], metric: str = RANKING_METRIC) -> list:
    """Variants by the median of ``metric``, lowest first; those without it last."""

    def key(v: str) -> tuple[int, float]:
        m = table[v].get(metric, {}).get("median", math.nan)
        return (0, m) if m is not None and math.isfinite(m) else (1, 0.0)

    return sorted(table, key=key)


def precision_table(
    entry: str, values: dict[str, dict[str, np.ndarray]], seed: int, resamples: int
) -> dict[str, dict[str, Any]]:
    """Per variant: the seeds that would pin the ranking metric's median to ``PRECISION`` of
    itself (slam/statistics.py ``seeds_for_precision``), with the present half-width."""
    from roverslam.slam.statistics import median_summary, relative_half_width, seeds_for_precision

    out = {}
    for v, per in values.items():
        x = per.get(RANKING_METRIC)
        if x is None:
            continue
        out[v] = {
            "metric": RANKING_METRIC,
            "rel_half_width": relative_half_width(
                median_summary(x, _rng(seed, entry, v, RANKING_METRIC), resamples)
            ),
            "target": PRECISION,
            "seeds_needed": seeds_for_precision(
                x, PRECISION, _rng(seed, entry, v, RANKING_METRIC), resamples
            ),
        }
    return out


def resources(
    values: dict[str, dict[str, np.ndarray]], records: list[dict[str, Any] | None]
) -> dict[str, Any]:
    """Run time per variant (its ``runtime_s``: median and total [s]) and the runs' peak RSS
    [MiB] (one figure per run, every variant together; ``missing`` where no run has one)."""
    runtime = {}
    for v, per in values.items():
        x = per.get("runtime_s")
        if x is not None and np.isfinite(x).any():
            runtime[v] = {"median": float(np.nanmedian(x)), "total": float(np.nansum(x))}
    peaks = [r["peak_rss_mib"] for r in records if r and _number(r.get("peak_rss_mib"))]
    methods = sorted({r.get("peak_rss_method") for r in records if r and "peak_rss_mib" in r})
    rss: dict[str, Any] = (
        {
            "median": float(np.median(peaks)),
            "max": float(np.max(peaks)),
            "n": len(peaks),
            "method": ", ".join(str(m) for m in methods),
        }
        if peaks
        else {"missing": "no run recorded it (runs finished before measuring began)"}
    )
    return {"runtime_s": runtime, "peak_rss_mib": rss}


# -- the run --------------------------------------------------------------------------------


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
    from roverslam.slam.statistics import BOOTSTRAP_RESAMPLES, CONFIDENCE
    from roverslam.sweep import make_executor, read_metrics, run_dir, sweep
    from roverslam.variants import load_plugins, parse_variants

    load_plugins(plugins)
    suite_file = Path(suite_file)
    suite = load_suite(suite_file)
    resamples = resamples or BOOTSTRAP_RESAMPLES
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
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create folder: {err.strerror}") from None
    _check_outputs(out, [p[0] for p in plan])
    records = {
        label: {
            "kind": MARKER,
            "scenario_digest": sc.digest(),
            "root_seed": sc.seed if e.root_seed is None else e.root_seed,
            "setting": opts,
            "variants": names,
        }
        for label, sc, _, e in plan
    }
    for label, rec in records.items():
        _check_entry(out / label, rec)
    for label, rec in records.items():
        _write_json_file(out / label / ENTRY_RECORD, rec)
    entries: dict[str, Any] = {}
    box: dict[str, dict[str, dict[str, np.ndarray]]] = {m: {} for m in BOX_METRICS}
    setting = None
    with ExitStack() as stack:
        ex = executor or stack.enter_context(make_executor(1))
        measured = MeasuredExecutor(ex)
        for label, sc, runs, e in plan:
            log.info("suite %s: entry %s, runs %d:%d", suite.name, label, runs.start, runs.stop)
            summary = sweep(
                sc,
                runs,
                names,
                out / label,
                root_seed=e.root_seed,
                executor=measured,
                bench_options=opts,
                keep_data=keep_data,
                progress=progress,
                plugins=tuple(plugins),
            )
            setting = setting or summary.get("setting")
            dirs = [run_dir(out / label, i) for i in runs]
            metrics = [read_metrics(d / "metrics.json") for d in dirs]
            usage = [_read_record(d / RESOURCES) for d in dirs]
            values = run_values(metrics, summary["variants"])
            table = entry_statistics(label, values, bootstrap_seed, resamples)
            entries[label] = {
                "scenario": sc.name,
                "scenario_digest": sc.digest(),
                "file": e.file,
                "set": e.set,
                "runs": [runs.start, runs.stop],
                "root_seed": summary["root_seed"],
                "skipped": summary["skipped"],
                "ranking": ranking(table),
                "stats": table,
                "pairs": entry_pairs(values, pair_list, len(runs)),
                "precision": precision_table(label, values, bootstrap_seed, resamples),
                "resources": resources(values, usage),
            }
            for m in BOX_METRICS:
                box[m][label] = {v: per[m] for v, per in values.items() if m in per}
    result = {
        "kind": MARKER,
        "suite": {
            "name": suite.name,
            "version": suite.version,
            "description": suite.description,
            "file": str(suite_file),
            "digest": hashlib.sha256(suite_file.read_bytes()).hexdigest(),
        },
        "variants": names,
        "setting": setting,
        "ranking_metric": RANKING_METRIC,
        "lower_is_better": True,
        "pair_metrics": list(PAIR_METRICS),
        "bootstrap": {
            "method": "percentile (Efron & Tibshirani 1993)",
            "statistic": "median",
            "resamples": resamples,
            "confidence": CONFIDENCE,
            "seed": bootstrap_seed,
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


def _pair_totals(entries: dict[str, Any]) -> list[dict[str, Any]]:
    """Wins, losses and ties of each pair and metric summed over the entries (no test: the
    entries' scales differ)."""
    totals: dict[tuple[str, str, str], dict[str, Any]] = {}
    for e in entries.values():
        for p in e["pairs"]:
            t = totals.setdefault(
                (p["a"], p["b"], p["metric"]),
                {"a": p["a"], "b": p["b"], "metric": p["metric"], "wins_a": 0, "wins_b": 0}
                | {"ties": 0, "dropped": 0, "entries": 0},
            )
            for k in ("wins_a", "wins_b", "ties", "dropped"):
                t[k] += p[k]
            t["entries"] += 1
    return list(totals.values())


def _write_outputs(out: Path, result: dict[str, Any], box: dict[str, dict]) -> None:
    from roverslam.bench import clean_json
    from roverslam.suite_viz import plot_boxes

    for metric, per_entry in box.items():
        if any(per_entry.values()):
            path = plot_boxes(per_entry, metric, out / f"box_{metric}.png")
            result["files"][f"box_{metric}"] = path.name
    result["files"]["suite_md"] = "suite.md"
    atomic_write_bytes(out / "suite.md", markdown(result).encode())
    atomic_write_bytes(
        out / "suite.json", (json.dumps(clean_json(result), indent=1) + "\n").encode()
    )


# -- the readable table ---------------------------------------------------------------------


def _f(v: Any) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def _ci(st: dict[str, Any] | None) -> str:
    if not st:
        return "–"
    lo, hi = st["ci95"]
    return f"{_f(st['median'])} [{_f(lo)}, {_f(hi)}]"


def _lines(result: dict[str, Any]) -> Iterator[str]:
    s, b = result["suite"], result["bootstrap"]
    yield f"# Suite {s['name']} (version {s['version']})\n"
    if s["description"]:
        yield f"{s['description']}\n"
    if result["setting"]:
        yield f"Setting: {result['setting']}.\n"
    yield (
        f"Ranked by `{result['ranking_metric']}` (median over the seeds, lower is better). "
        f"Intervals: {100 * b['confidence']:g} % percentile bootstrap of the median "
        f"({b['resamples']} resamples, seed {b['seed']}). Pairs: wins over the same runs and "
        "the two-sided Wilcoxon signed-rank p-value (ties dropped, counted; k differing runs "
        "cannot give a p below 2 / 2^k).\n"
    )
    cols = (RANKING_METRIC, "final_error_origin_m")
    for name, e in result["entries"].items():
        yield f"## {name}\n"
        yield (
            f"Scenario `{e['scenario']}`, runs {e['runs'][0]}:{e['runs'][1]} "
            f"({e['skipped']} found finished).\n"
        )
        yield (
            "| rank | variant | "
            + " | ".join(f"{c} median [95 % CI] | IQR" for c in cols)
            + " | runtime_s median | n | seeds for ±10 % |"
        )
        yield "|---" * (5 + 2 * len(cols)) + "|"
        for k, v in enumerate(e["ranking"], 1):
            st = e["stats"][v]
            cells = []
            for c in cols:
                cells += [_ci(st.get(c)), _f((st.get(c) or {}).get("iqr"))]
            need = e["precision"].get(v, {}).get("seeds_needed")
            n = (st.get(RANKING_METRIC) or {}).get("n", 0)
            yield (
                f"| {k} | {v} | "
                + " | ".join(cells)
                + f" | {_f((st.get('runtime_s') or {}).get('median'))} | {n} | "
                + f"{need if need is not None else '–'} |"
            )
        if e["pairs"]:
            yield ""
            yield "| A | B | metric | wins A / B / ties | dropped | median A − B | p |"
            yield "|---|---|---|---|---|---|---|"
            for p in e["pairs"]:
                yield (
                    f"| {p['a']} | {p['b']} | {p['metric']} | {p['wins_a']} / {p['wins_b']} / "
                    f"{p['ties']} | {p['dropped']} | {_f(p['median_difference'])} | "
                    f"{_f(p['p_value'])} |"
                )
        rss = e["resources"]["peak_rss_mib"]
        if "median" in rss:
            yield (
                f"\nPeak memory per run (all variants): median {rss['median']:.0f} MiB, "
                f"max {rss['max']:.0f} MiB over {rss['n']} runs ({rss['method']}).\n"
            )
        else:
            yield f"\nPeak memory: {rss['missing']}.\n"


def markdown(result: dict[str, Any]) -> str:
    """suite.md: per entry the ranked table (the ranking metric first), the pairs, memory."""
    return "\n".join(_lines(result)) + "\n"
