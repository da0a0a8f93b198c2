"""What ``bench`` and ``sweep`` print: a table a person reads at a glance, then where they
wrote and one verdict line per gate.

The printed tables lead with the metrics that rank the variants: the ATE after SE(2) and
after origin alignment and the segment drift (RPE per 10 m and 100 m of travel), which the
start uncertainty does not dominate as it does the unaligned final error; then the final
origin-aligned error, the map's RMSE, NEES and the run time. Columns are added in that
order while the table fits ``width`` characters; the full table stays in the files
(``metrics.md``, ``summary.csv``). Pure functions of the metrics: the CLI prints them.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from roverslam.slam.metric_names import CONSOLE_COLUMNS, label

WIDTH = 100  # characters a printed table fits
# (metrics.json key, header), in the order they are shown while they fit
COLUMNS: tuple[tuple[str, str], ...] = tuple((k, label(k)) for k in CONSOLE_COLUMNS)
LEGEND = (
    "[m] except nees, time-s, assoc: ate-se2 / ate-orig: position RMSE after SE(2) / origin "
    "alignment; rpe-10m / rpe-100m: drift per 10 m / 100 m travelled; final-orig: final "
    "origin-aligned error; map: landmark RMSE"
)
SEP = "  "


def cell(v: Any) -> str:
    """A figure as a table shows it: 3 significant figures, None as "-", NaN as "nan"."""
    if v is None:
        return "-"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if math.isnan(v):
        return "nan"
    return f"{v:.3g}"


def fit_table(
    header: Sequence[str], rows: Sequence[Sequence[str]], width: int = WIDTH
) -> list[str]:
    """Left-aligned first column, right-aligned others; trailing columns dropped until every
    line fits ``width`` (the first two are always kept)."""
    n = len(header)
    while True:
        cols = [[header[k], *(r[k] for r in rows)] for k in range(n)]
        widths = [max(len(c) for c in col) for col in cols]
        total = sum(widths) + len(SEP) * (n - 1)
        if total <= width or n <= 2:
            break
        n -= 1

    def line(cells: Sequence[str]) -> str:
        rest = (c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True))
        return SEP.join([cells[0].ljust(widths[0]), *rest]).rstrip()

    return [line(header[:n]), *(line(r[:n]) for r in rows)]


def _shown(variants: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, str]]:
    """The columns that some variant has a figure for."""
    return [(k, h) for k, h in COLUMNS if any(m.get(k) is not None for m in variants.values())]


def bench_table(metrics: Mapping[str, Any], width: int = WIDTH) -> str:
    """The run's setting, one row per variant (the ranking metrics first) fitting ``width``,
    and the legend (the CLI names the skipped and failed variants on stderr)."""
    variants = metrics.get("variants", {})
    setting = metrics.get("options", {}).get("setting")
    lines = [f"Setting: {setting}."] if setting else []
    if variants:
        cols = _shown(variants)
        rows = [[n, *(cell(m.get(k)) for k, _ in cols)] for n, m in variants.items()]
        lines += fit_table(["variant", *(h for _, h in cols)], rows, width)
        lines += textwrap.wrap(LEGEND, width)
    return "\n".join(lines)


def _median(st: Mapping[str, Any] | None) -> str:
    return cell(st.get("median")) if st and st.get("n") else "-"


def sweep_table(table: Mapping[str, Mapping[str, Mapping[str, Any]]], width: int = WIDTH) -> str:
    """One row per variant: the number of runs, the first ranking metric's median and
    standard deviation over the runs, then the other ranking metrics' medians; fits
    ``width`` (every metric's mean, median, std, min and max are in summary.csv)."""
    if not table:
        return "(no runs)"
    cols = _shown({v: {k: s.get("median") for k, s in per.items()} for v, per in table.items()})
    rows = []
    for variant, per in table.items():
        n = max((int(s.get("n") or 0) for s in per.values()), default=0)
        lead = per.get(cols[0][0]) if cols else None
        std = cell(lead.get("std")) if lead and lead.get("n") else "-"
        rows.append([variant, str(n), *(_median(per.get(k)) for k, _ in cols[:1]), std])
        rows[-1] += [_median(per.get(k)) for k, _ in cols[1:]]
    header = ["variant", "runs", *(h for _, h in cols[:1]), "std", *(h for _, h in cols[1:])]
    lines = fit_table(header, rows, width)
    legend = textwrap.wrap("median over the runs (std: of the first); " + LEGEND, width)
    return "\n".join([*lines, *legend])


def wrote_line(out: Path, names: Sequence[str]) -> str:
    """``wrote OUT: a, b, c`` (the folder resolved, so it can be pasted from anywhere)."""
    return f"wrote {Path(out).resolve()}: " + ", ".join(names)


def _f3(v: Any) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def landmarks_line(summary: Mapping[str, Any]) -> str:
    """``landmarks``' summary in two lines: the scored population named with its rule and its
    recall; when the rule leaves no sighting (a sparse LIDAR whose rocks never get
    ``min_returns`` returns), the recall of the sightings with any return instead of a bare
    "n/a" beside the detections; then the detections' precision and the centre error."""
    pop = summary["population"]
    rule = (
        f"rocks >= {pop['min_diameter_m']:g} m within {pop['max_range_m']:g} m with >= "
        f"{pop['min_returns']} returns"
    )
    head = f"{summary['scans']} scans; {pop['rocks']} rock sightings scored ({rule})"
    if pop["rocks"]:
        head += f": recall {_f3(summary['recall'])}"
    else:
        rows = [r for r in summary.get("by_range", []) if r["hi"] <= pop["max_range_m"]]
        seen = sum(r["rocks_any_return"] for r in rows)
        found = sum((r["recall_any_return"] or 0.0) * r["rocks_any_return"] for r in rows)
        recall = _f3(found / seen if seen else None)
        head += f": none; of the {seen} sightings with any return, recall {recall}"
    return (
        f"{head}\n{pop['detections']} detections within {pop['max_range_m']:g} m: precision "
        f"{_f3(summary['precision'])}; centre error median "
        f"{_f3(summary['centre_error_median_m'])} m, p95 {_f3(summary['centre_error_p95_m'])} m"
    )


def consistency_table(consistency: Mapping[str, Mapping[str, Any]], width: int = WIDTH) -> str:
    """The sweep's Monte Carlo consistency, one row per variant: the pose and position ANEES
    with the share of epochs inside their 95 % band, the pooled ANIS with its band."""
    rows = []
    for name, c in consistency.items():
        row = [name, str(c.get("runs", "-"))]
        for key in ("anees_pose", "anees_position"):
            a = c.get(key)
            row += [cell(a["average"]), f"{100 * a['fraction_inside']:.0f}%"] if a else ["-", "-"]
        a = c.get("anis")
        row += [cell(a["pooled"]), f"{a['pooled_lo']:.2f}-{a['pooled_hi']:.2f}"] if a else ["-"] * 2
        rows.append(row)
    header = ["consistency", "runs", "anees-pose", "in-band", "anees-pos", "in-band"]
    header += ["anis", "band"]
    legend = "in-band: epochs inside the 95 % band; band: of the pooled ANIS"
    return "\n".join([*fit_table(header, rows, width), legend]) if rows else ""
