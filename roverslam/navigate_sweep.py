"""``roverslam navigate-sweep``: a Monte Carlo of the closed loop (roverslam/navigate.py) over
seeds and scenario settings, scored by success rate with its Wilson 95 % interval.

The settings are the cartesian product of the ``--vary FIELD=V1,V2,...`` values, each a dotted
scenario field (``site.rocks.abundance_k``, the Golombek-Rapp cumulative fractional area k of
the rocks under ``site.rocks.model: golombek``; ``site.slope_deg``, the site's uniform slope)
set on the scenario as a suite entry's ``set`` is (roverslam/suite/file.py ``apply_overrides``)
and validated as a scenario file is. Every setting runs the same seeds, as ``roverslam sweep``
draws them (roverslam/sweep.py ``run_seeds``: child i of ``SeedSequence(root).spawn``), so the
settings differ in their configuration, not their draws. Each (setting, seed) run is one
``navigate(...)`` writing ``DIR/<setting>/seed-NNNN/`` (metrics.json last, and the files
navigate writes), on the executor of ``sweep`` (roverslam/executor.py ``make_executor``). A
run whose metrics.json is there is skipped on restart; one the loop cannot run (the planner
finds no rock-free path on the known map: an impassable site; the estimator stops) writes
error.json with the reason instead, is skipped on restart too (the same seed fails the same
way) and is counted under ``errors``, outside the rates.

Per setting: runs, successes, the success rate and its Wilson score interval (Wilson 1927;
slam/statistics.py ``wilson_interval``), collisions, the median arrival error [m], the median
path-length ratio (driven over the known-map optimal path) and the mean SPL (Anderson et al.
2018), written to ``DIR/summary.json`` and ``DIR/summary.csv``. Nothing is written over a file
roverslam did not write: a run folder holding anything else, a run of another mode, seed or
scenario, or a summary.json not of a navigate sweep is refused before any run starts.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import re
from collections.abc import Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roverslam.datasets.config import Scenario, load_scenario, scenario_from_dict
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.io import atomic_write_bytes, foreign_entries, inspect_output, names_of
from roverslam.jsonio import read_json_object, to_json
from roverslam.navigate_io import METRICS_NAME, SCENARIO_NAME
from roverslam.sweep import run_dir, run_seeds

KIND = "navigate-sweep"  # summary.json's mark: a file of ours
SUMMARY_NAME, CSV_NAME, ERROR_NAME = "summary.json", "summary.csv", "error.json"
MAX_SETTINGS = 1000
NOT_VARIED = {"seed": "the runs' seeds come from --seeds and --root-seed"}
# a field that only counts under another field's value: (that field, the value)
ONLY_UNDER = {
    "site.rocks.abundance_k": ("site.rocks.model", "golombek"),
    "site.rocks.count": ("site.rocks.model", "count"),
}
STATS_COLUMNS = (
    "runs",
    "successes",
    "success_rate",
    "wilson95_lo",
    "wilson95_hi",
    "collisions",
    "errors",
    "arrival_error_median_m",
    "path_length_ratio_median",
    "spl_mean",
)
_FIELD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*")


@dataclass(frozen=True)
class Setting:
    """One combination of the varied values: its folder name, the values by dotted field and
    the scenario they give."""

    slug: str
    values: dict[str, Any]
    scenario: Scenario


def parse_vary(specs: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``["FIELD=V1,V2", ...]`` as (dotted field, values) in the order given; each value read
    as a YAML scalar (``0.05`` a number, ``golombek`` a string, ``true`` a boolean) or a flow
    list of them for a list field (``mission.target_m=[5,12],[8,20]``: commas inside brackets
    belong to the value).
    ConfigError naming the ``--vary`` and the field for a malformed one, a field given twice
    or not to be varied, an empty or repeated value, or more than ``MAX_SETTINGS``
    combinations."""
    import yaml

    out: list[tuple[str, list[Any]]] = []
    for spec in specs:
        field, sep, rest = str(spec).partition("=")
        field, what = field.strip(), f"--vary {str(spec)[:80]!r}"
        if not sep or not _FIELD.fullmatch(field):
            raise ConfigError(f"{what}: expected FIELD=V1,V2,... with a dotted scenario field")
        if field in NOT_VARIED:
            raise ConfigError(f"--vary {field}: not varied here: {NOT_VARIED[field]}")
        if any(f == field for f, _ in out):
            raise ConfigError(f"--vary {field}: given twice; give its values in one --vary")
        values: list[Any] = []
        for text in _top_level_split(rest):
            try:
                v = yaml.safe_load(text) if text.strip() else None
            except yaml.YAMLError:
                v = None
            if not (_scalar(v) or (isinstance(v, list) and v and all(map(_scalar, v)))):
                raise ConfigError(
                    f"--vary {field}: {text.strip()!r} is not a value (a number, a word, "
                    "true/false or a [list] of them; values separated by commas)"
                )
            if any(_same(v, u) for u in values):
                raise ConfigError(f"--vary {field}: {text.strip()} given twice")
            values.append(v)
        out.append((field, values))
    if math.prod(len(v) for _, v in out) > MAX_SETTINGS:
        raise ConfigError(f"--vary: more than {MAX_SETTINGS} settings; vary fewer values")
    return out


def _top_level_split(text: str) -> list[str]:
    """``text`` split at the commas outside brackets: ``"[5,12],[8,20]"`` -> two values."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [*parts, text[start:]]


def _scalar(v: Any) -> bool:
    return isinstance(v, (bool, int, float, str))


def _same(a: Any, b: Any) -> bool:
    """Equal values of one kind: 5 and 5.0 are, 1 and true are not; lists element by element."""
    if isinstance(a, list) or isinstance(b, list):
        return (
            isinstance(a, list) and isinstance(b, list) and len(a) == len(b)
            and all(map(_same, a, b))
        )  # fmt: skip

    def kind(v: Any) -> tuple[bool, bool]:
        return isinstance(v, bool), isinstance(v, str)

    return kind(a) == kind(b) and a == b


def make_settings(base: Scenario, vary: Sequence[tuple[str, list[Any]]]) -> list[Setting]:
    """Every combination of ``vary``'s values on ``base``, in product order (the first field
    slowest); one setting of ``base`` itself (folder ``scenario``) when nothing varies.
    ConfigError naming the field for an unknown field or a value the scenario refuses, for a
    field without effect in a setting (``ONLY_UNDER``), and for two settings that give the
    same scenario or the same folder name."""
    from roverslam.suite.file import apply_overrides

    fields = [f for f, _ in vary]
    names = short_names(fields)
    data = base.model_dump(mode="json")
    settings: list[Setting] = []
    seen: dict[str, dict[str, Any]] = {}
    for combo in itertools.product(*(v for _, v in vary)):
        values = dict(zip(fields, combo, strict=True))
        sc = scenario_from_dict(apply_overrides(data, values, "--vary"), "--vary")
        _check_effect(sc, values)
        twin = seen.setdefault(sc.model_dump_json(), values)
        if twin is not values:
            raise ConfigError(f"--vary: {values} gives the same scenario as {twin}")
        slug = "_".join(f"{n}={_text(v)}" for n, v in zip(names, combo, strict=True))
        settings.append(Setting(slug or "scenario", values, sc))
    slugs = [s.slug for s in settings]
    if len(set(slugs)) < len(slugs):
        raise ConfigError(f"--vary: two settings share a folder name ({slugs}); use plainer values")
    return settings


def short_names(fields: list[str]) -> list[str]:
    """Each dotted field by its shortest trailing part that no other field ends with."""
    out = []
    for f in fields:
        parts = f.split(".")
        for k in range(1, len(parts) + 1):
            tail = ".".join(parts[-k:])
            if not any(g != f and (g == tail or g.endswith("." + tail)) for g in fields):
                break
        out.append(tail)
    return out


def _text(v: Any) -> str:
    """A value as a folder name shows it: a number as Python writes it, a whole float as the
    integer (``5`` and ``5.0``, one setting, one name), a list's items joined by ``x``
    (``[5, 12]`` -> ``5x12``), words with anything but letters, digits, ``.``, ``+`` and ``-``
    as ``_``."""
    if isinstance(v, list):
        return "x".join(map(_text, v))
    if isinstance(v, bool):
        s = str(v).lower()
    elif isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        s = str(int(v))
    else:
        s = str(v)
    return re.sub(r"[^A-Za-z0-9.+-]", "_", s)


def _check_effect(sc: Scenario, values: dict[str, Any]) -> None:
    for field in values:
        if field in ONLY_UNDER:
            other, needed = ONLY_UNDER[field]
            node: Any = sc
            for part in other.split("."):
                node = getattr(node, part)
            if node != needed:
                raise ConfigError(
                    f"--vary {field}: without effect: it counts only under {other} {needed} "
                    f"(this setting's is {node!r}; add --vary {other}={needed})"
                )


def run_one(
    scenario: Scenario, rd: Path, map_: str, pose: str, seed: int, figure: bool
) -> dict[str, Any]:
    """One closed-loop run into ``rd`` (a pool's or Dask's worker runs it): navigate's
    metrics, or, when the loop cannot run (the planner's ConfigError, the estimator's
    EstimationError), the reason, also written to ``rd/error.json``."""
    from roverslam.navigate import navigate
    from roverslam.navigate_modes import pose_variant
    from roverslam.slam.estimate import EstimationError

    try:
        rd.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{rd}: cannot create folder: {err.strerror}") from None
    try:
        nav = navigate(scenario, rd, map=map_, pose=pose, seed=seed, figure=figure)
    except (ConfigError, EstimationError) as err:
        record = {
            "mode": {"map": map_, "pose": pose_variant(pose)[0]},
            "seed": seed,
            "error": f"{type(err).__name__}: {err}",
            "scenario": scenario.model_copy(update={"seed": seed}).model_dump(mode="json"),
        }
        atomic_write_bytes(rd / ERROR_NAME, to_json(record).encode())
        return {"metrics": None, "error": record["error"]}
    return {"metrics": nav.metrics, "error": None}


def run_entries() -> tuple[str, ...]:
    """What a run folder may hold: the entries navigate writes (the ones ``navigate --force``
    may remove, roverslam/navigate_io.py ``RESULT_ENTRIES``) and error.json."""
    from roverslam.navigate_io import RESULT_ENTRIES

    return (*RESULT_ENTRIES, ERROR_NAME)


def finished_run(rd: Path, scenario: Scenario, mode: dict[str, str], seed: int) -> dict | None:
    """The result of the run in ``rd`` when it is complete (metrics.json, or error.json, of
    this ``mode``, ``seed`` and ``scenario``), else None (it is to run). DatasetError when
    ``rd`` holds files roverslam did not write (a metrics.json or error.json not of a
    navigate run included); ConfigError when it holds a run of another mode, seed or
    scenario."""
    entries = inspect_output(rd)
    if entries is None:
        return None
    foreign = foreign_entries(entries, run_entries())
    if foreign:
        raise DatasetError(
            f"{rd}: holds files roverslam did not write ({names_of(foreign)}); "
            "nothing written there: move them away or choose another --out"
        )
    expected = scenario.model_copy(update={"seed": seed})
    for name in (METRICS_NAME, ERROR_NAME):
        if not (rd / name).exists():
            continue
        data = read_json_object(rd / name)
        if data is None or not isinstance(data.get("mode"), dict):
            raise DatasetError(
                f"{rd / name}: not written by roverslam navigate; nothing "
                "written there: move it away or choose another --out"
            )
        if data["mode"] == mode and data.get("seed") == seed and _ran(rd, data) == expected:
            return {"metrics": data if name == METRICS_NAME else None, "error": data.get("error")}
        raise ConfigError(
            f"{rd}: holds a run of another setting (--map {data['mode'].get('map')} --pose "
            f"{data['mode'].get('pose')}, seed {data.get('seed')}, or another scenario); "
            "choose another --out"
        )
    return None


def _ran(rd: Path, data: dict[str, Any]) -> Scenario | None:
    """The scenario a finished run drove: its scenario.yaml, or error.json's ``scenario``."""
    try:
        if "error" in data:
            return scenario_from_dict(data.get("scenario"), str(rd / ERROR_NAME))
        return load_scenario(rd / SCENARIO_NAME)
    except ConfigError:
        return None


def check_summary(out: Path) -> None:
    """DatasetError when ``out`` holds a summary.json not of a navigate sweep, or a
    summary.csv without our summary.json: they would be written over."""
    data = read_json_object(out / SUMMARY_NAME)
    ours = data is not None and data.get("kind") == KIND
    for name in (SUMMARY_NAME, CSV_NAME):
        if (out / name).exists() and not ours:
            raise DatasetError(
                f"{out / name}: not written by roverslam navigate-sweep; "
                "nothing written there: choose another --out"
            )


def navigate_sweep(
    settings: Sequence[Setting],
    runs: range,
    out: Path,
    *,
    map_: str = "known",
    pose: str = "truth",
    root_seed: int | None = None,
    executor: Executor | None = None,
    figure: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Run every (setting, seed) not yet finished, then write ``summary.json`` and
    ``summary.csv``; returns the summary. The seeds are ``run_seeds(root, runs)``, root the
    first setting's scenario seed unless ``root_seed``. ``executor`` None: the runs go one
    after another in this process. Every run folder is checked (``finished_run``) and the
    summary's files (``check_summary``) before any run starts."""
    from roverslam.navigate_modes import check_modes, pose_variant

    check_modes(map_, pose)
    if not settings:
        raise ConfigError("navigate-sweep: no setting to run")
    out = Path(out)
    inspect_output(out)  # not the current folder, no links inside
    check_summary(out)
    mode = {"map": map_, "pose": pose_variant(pose)[0]}
    root = settings[0].scenario.seed if root_seed is None else root_seed
    seeds = run_seeds(root, runs)
    results: dict[tuple[str, int], dict[str, Any]] = {}
    todo = []
    for st in settings:
        for i, s in zip(runs, seeds, strict=True):
            rd = run_dir(out / st.slug, i)
            done = finished_run(rd, st.scenario, mode, s)
            if done is None:
                todo.append((st, i, s, rd))
            else:
                results[st.slug, i] = done
    skipped = len(results)
    results |= _run_todo(
        todo, (map_, pose, figure), executor, len(settings) * len(runs), skipped, progress
    )
    summary = {
        "kind": KIND,
        "scenario": settings[0].scenario.name,
        "mode": mode,
        "root_seed": root,
        "runs": [runs.start, runs.stop],
        "seeds": {f"seed-{i:04d}": s for i, s in zip(runs, seeds, strict=True)},
        "vary": _varied(settings),
        "settings": [_setting_row(st, runs, results) for st in settings],
        "ran": len(todo),
        "skipped": skipped,
    }
    atomic_write_bytes(out / CSV_NAME, summary_csv(summary).encode())
    atomic_write_bytes(out / SUMMARY_NAME, (to_json(summary) + "\n").encode())
    return summary


def _run_todo(todo, args, executor, total, done, progress) -> dict[tuple[str, int], dict]:
    """``run_one`` of each (setting, index, seed, folder) in ``todo`` with ``args`` (map,
    pose, figure), on ``executor`` or in this process, keyed (setting's folder, index); a
    progress bar over ``total`` runs, ``done`` of them finished already."""
    from tqdm import tqdm

    out: dict[tuple[str, int], dict[str, Any]] = {}
    bar = tqdm(total=total, initial=done, desc="navigate-sweep", unit="run", disable=not progress)
    try:
        if executor is None:
            for st, i, s, rd in todo:
                out[st.slug, i] = run_one(st.scenario, rd, args[0], args[1], s, args[2])
                bar.update(1)
        else:
            futs = {
                executor.submit(run_one, st.scenario, rd, args[0], args[1], s, args[2]): (
                    st.slug,
                    i,
                )
                for st, i, s, rd in todo
            }
            for fut in as_completed(futs):
                out[futs[fut]] = fut.result()
                bar.update(1)
    finally:
        bar.close()
    return out


def _varied(settings: Sequence[Setting]) -> dict[str, list[Any]]:
    """{field: its values in the order first met} over the settings."""
    out: dict[str, list[Any]] = {}
    for st in settings:
        for f, v in st.values.items():
            if v not in out.setdefault(f, []):
                out[f].append(v)
    return out


def _setting_row(st: Setting, runs: range, results: dict) -> dict[str, Any]:
    """summary.json's entry of one setting: its folder, values, statistics and the reasons of
    the runs the loop could not run, by run."""
    recs = [results[st.slug, i] for i in runs]
    errors = {f"seed-{i:04d}": r["error"] for i, r in zip(runs, recs, strict=True) if r["error"]}
    stats = summarise([r["metrics"] for r in recs if r["metrics"] is not None], len(errors))
    return {"slug": st.slug, "values": st.values, **stats, "run_errors": errors}


def summarise(metrics: Sequence[dict[str, Any]], errors: int = 0) -> dict[str, Any]:
    """The statistics of one setting over its runs' metrics (navigate's metrics.json):
    ``STATS_COLUMNS``, the success rate None and its interval (0, 1) without a run, a
    median or mean None without a finite value."""
    from roverslam.slam.statistics import wilson_interval

    n = len(metrics)
    k = sum(bool(m["success"]) for m in metrics)
    lo, hi = wilson_interval(k, n)
    return {
        "runs": n,
        "successes": k,
        "success_rate": k / n if n else None,
        "wilson95_lo": lo,
        "wilson95_hi": hi,
        "collisions": sum(bool(m["collision"]) for m in metrics),
        "errors": errors,
        "arrival_error_median_m": _stat(np.median, [m["arrival_error_m"] for m in metrics]),
        "path_length_ratio_median": _stat(np.median, [m["path_length_ratio"] for m in metrics]),
        "spl_mean": _stat(np.mean, [m["spl"] for m in metrics]),
    }


def _stat(fn, values: list[Any]) -> float | None:
    a = np.asarray([v for v in values if v is not None], dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(fn(a)) if a.size else None


def summary_csv(summary: dict[str, Any]) -> str:
    """summary.csv: one row per setting, its folder, the varied fields' values and
    ``STATS_COLUMNS`` (``_csv_cell``)."""
    fields = list(summary["vary"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["setting", *fields, *STATS_COLUMNS])
    for row in summary["settings"]:
        cells = [row["values"][f] for f in fields] + [row[c] for c in STATS_COLUMNS]
        w.writerow([row["slug"], *(_csv_cell(c) for c in cells)])
    return buf.getvalue()


def _csv_cell(v: Any) -> str:
    """Floats as Python writes them (every bit), words as they are, a list as its YAML flow
    form (``[5, 12.5]``), None as nothing."""
    if isinstance(v, list):
        return "[" + ", ".join(map(_csv_cell, v)) + "]"
    return "" if v is None else repr(v) if isinstance(v, float) else str(v)
