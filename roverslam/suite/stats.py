"""Statistics over a suite entry's runs: per variant and metric the median, IQR and bootstrap
interval, the ranking, paired comparisons, the seeds a precision needs, run time and memory
(slam/statistics.py)."""

from __future__ import annotations

import math
import zlib
from typing import Any

import numpy as np

RANKING_METRIC = "ate_se2_rmse_m"  # SE(2)-aligned ATE: no error of the start pose moves it
PAIR_METRICS = (RANKING_METRIC, "final_error_origin_m")
PRECISION = 0.10  # relative half-width of the median's interval the seed count aims at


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
