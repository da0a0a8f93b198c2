"""Statistics tables (sweep, suite): {variant: {metric: {median, iqr, ci95, ...}}} found at any
depth of the results, each shown as a median leaderboard and per-variant rows."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from .leaderboard import DRIFT, RANKING, _ranked_table, column_order
from .values import MAX_DEPTH, _e, _finite, _kv_table, _num, _Page, _wrap, fmt

STAT_KEYS = ("median", "iqr", "ci95", "mean", "std", "min", "max", "n")
STAT_MARKERS = frozenset({"median", "mean", "iqr", "ci95"})


def _is_stats(d: Any) -> bool:
    return isinstance(d, Mapping) and bool(STAT_MARKERS & set(d))


def _is_stat_table(d: Any) -> bool:
    """{variant: {metric: {median|mean|iqr|ci95: ...}}}"""
    return (
        isinstance(d, Mapping)
        and bool(d)
        and all(
            isinstance(per, Mapping) and bool(per) and all(_is_stats(s) for s in per.values())
            for per in d.values()
        )
    )


def _children(obj: Any) -> Iterator[tuple[str, Any]]:
    """(label, value) of a dict's items or a list's items (an item named by its ``name``)."""
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            yield str(k), v
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            name = v.get("name") if isinstance(v, Mapping) else None
            yield (name if isinstance(name, str) and name else str(i)), v


def _find_stat_tables(
    obj: Any, keys: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], Mapping[str, Any]]]:
    """(key path, table) of every statistics table in ``obj``, outside bench's own keys."""
    if len(keys) > MAX_DEPTH:
        return
    for k, v in _children(obj):
        if keys == () and k in ("variants", "files", "options", "dataset"):
            continue
        path = (*keys, k)
        if _is_stat_table(v):
            yield path, v
        elif isinstance(v, (Mapping, list, tuple)):
            yield from _find_stat_tables(v, path)


def _context(metrics: Mapping[str, Any], path: tuple[str, ...]) -> dict[str, Any]:
    """What sits beside a nested statistics table (a suite entry's scenario, runs, resources),
    less other tables and pairs (shown in their own sections); nothing for a top-level one,
    whose neighbours the "Run" section shows."""
    parent: Any = metrics
    for key in path[:-1]:
        parent = dict(_children(parent)).get(key)
    if len(path) < 2:
        return {}
    return {
        k: v
        for k, v in _children(parent)
        if k != path[-1] and k != "pairs" and not _is_stat_table(v)
    }


def _table_label(path: tuple[str, ...]) -> str:
    names = {"table": "all runs", "table_paper": "the paper's setting"}
    if len(path) > 1 and path[0] == "entries":
        path = path[1:]
    shown = [names.get(p, p) for p in path]
    if len(shown) > 1 and path[-1] in ("table", "stats", "summary", "variants"):
        shown = shown[:-1]
    return " / ".join(shown)


def _stat_text(v: Any) -> tuple[str, str]:
    """(shown text, sort value) of one statistic: an interval [lo, hi] as "lo – hi"."""
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(_num(x) or x is None for x in v):
        lo = _finite(v[0])
        return f"{fmt(v[0])} – {fmt(v[1])}", repr(lo) if lo is not None else ""
    f = _finite(v)
    return fmt(v), repr(f) if f is not None else ""


def _stats_section(
    page: _Page, label: str, table: Mapping[str, Any], context: Mapping[str, Any]
) -> str:
    table = {str(n): per for n, per in table.items()}
    metrics = column_order([str(k) for per in table.values() for k in per])
    medians = {
        n: {
            k: (s.get("median") if s.get("median") is not None else s.get("mean"))
            for k, s in per.items()
        }
        for n, per in table.items()
    }
    counts = sorted(
        {s.get("n") for per in table.values() for s in per.values() if _num(s.get("n"))}
    )
    over = f" over {fmt(counts[0])}–{fmt(counts[-1])} runs" if counts else ""
    if len(counts) == 1:
        over = f" over {fmt(counts[0])} runs"
    kinds = dict.fromkeys(metrics, "num")
    lead = [m for m in metrics if m in RANKING or m in DRIFT] or metrics[:3]
    stats_present = [
        s for s in STAT_KEYS if any(s in st for per in table.values() for st in per.values())
    ]
    extra = sorted(
        {str(s) for per in table.values() for st in per.values() for s in st} - set(STAT_KEYS)
    )
    sid = page.section_id()
    return (
        f'<section id="{sid}" class="stats"><h2>Statistics: {_e(label)}</h2>'
        f"<h3>Leaderboard (median{_e(over)})</h3>"
        + _ranked_table(page, medians, metrics, kinds, "variant")
        + f"<h3>Per variant: {', '.join(f'<code>{_e(m)}</code>' for m in lead)}</h3>"
        + _stats_rows(page, table, lead, stats_present + extra)
        + "<details><summary>Every metric's statistics</summary>"
        + _stats_rows(page, table, metrics, stats_present + extra)
        + "</details>"
        + (
            f"<details><summary>About {_e(label)}</summary>{_kv_table(context, depth=1)}</details>"
            if context
            else ""
        )
        + "</section>"
    )


def _stats_rows(page: _Page, table: Mapping[str, Any], metrics: list[str], stats: list[str]) -> str:
    names = {"iqr": "IQR", "ci95": "95 % CI", "std": "std", "n": "n"}
    head = '<th data-type="text">variant</th><th data-type="text">metric</th>' + "".join(
        f'<th data-type="num">{_e(names.get(s, s))}</th>' for s in stats
    )
    rows = []
    for n, per in table.items():
        for m in metrics:
            st = per.get(m)
            if not isinstance(st, Mapping):
                continue
            cells = [
                f'<th scope="row" data-v="{_e(n)}">{_e(n)}</th>',
                f'<td class="t" data-v="{_e(m)}">{_wrap(m)}</td>',
            ]
            for s in stats:
                text, key = _stat_text(st.get(s))
                na = ' class="na"' if key == "" else ""
                cells.append(f'<td data-v="{_e(key)}"{na}>{_e(text)}</td>')
            rows.append(f'<tr data-variant="{_e(n)}">' + "".join(cells) + "</tr>")
    return (
        f'<div class="scroll"><table class="sortable" id="{page.table_id()}"><thead><tr>{head}'
        f"</tr></thead><tbody>{''.join(rows)}</tbody></table></div>"
    )
