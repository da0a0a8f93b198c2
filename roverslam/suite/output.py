"""What a suite run writes beside its entries: the box plots, suite.md (the readable table)
and suite.json."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from roverslam.datasets.io import atomic_write_bytes

from .stats import RANKING_METRIC

BOX_METRICS = (RANKING_METRIC, "final_error_origin_m", "runtime_s")


def _write_outputs(out: Path, result: dict[str, Any], box: dict[str, dict]) -> None:
    from roverslam.bench import clean_json

    from .viz import plot_boxes

    for metric, per_entry in box.items():
        if any(per_entry.values()):
            path = plot_boxes(per_entry, metric, out / f"box_{metric}.png")
            result["files"][f"box_{metric}"] = path.name
    result["files"]["suite_md"] = "suite.md"
    atomic_write_bytes(out / "suite.md", markdown(result).encode())
    atomic_write_bytes(
        out / "suite.json", (json.dumps(clean_json(result), indent=1) + "\n").encode()
    )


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
    for name, e in result["entries"].items():
        yield from _entry_lines(name, e)


def _entry_lines(name: str, e: dict[str, Any]) -> Iterator[str]:
    """One entry of suite.md: the ranked table, the pairs, the peak memory."""
    cols = (RANKING_METRIC, "final_error_origin_m")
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
