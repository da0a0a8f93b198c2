"""Pairwise comparisons (suite): every ``pairs`` list of {a, b, metric, wins_a, wins_b,
p_value} in the results, one sortable table per place it was found."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from .stats import _children
from .values import MAX_DEPTH, _cell, _e, _json, _num, _Page, _scalar, _wrap


def _find_pairs(
    obj: Any, keys: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], list[Mapping]]]:
    """(key path, pairs) of every ``pairs`` list of dicts in ``obj``."""
    if len(keys) > MAX_DEPTH:
        return
    for k, v in _children(obj):
        path = (*keys, k)
        if k == "pairs" and isinstance(v, list) and v and all(isinstance(p, Mapping) for p in v):
            yield path, v
        elif isinstance(v, (Mapping, list, tuple)) and not (keys == () and k == "variants"):
            yield from _find_pairs(v, path)


def _pairs_section(page: _Page, found: list[tuple[tuple[str, ...], list[Mapping]]]) -> str:
    if not found:
        return ""
    first = ["a", "b", "metric", "wins_a", "wins_b", "p_value"]
    parts = ['<section id="pairs"><h2>Pairwise comparisons</h2>']
    for path, pairs in found:
        where = " / ".join(path[1:-1] if path[:1] == ("entries",) else path[:-1])
        cols = first + [
            str(k) for k in dict.fromkeys(k for p in pairs for k in p) if k not in first
        ]
        kinds = {c: "num" if any(_num(p.get(c)) for p in pairs) else "text" for c in cols}
        head = "".join(f'<th data-type="{kinds[c]}">{_wrap(c)}</th>' for c in cols)
        rows = "".join(
            "<tr>"
            + "".join(_cell(p.get(c) if _scalar(p.get(c)) else _json(p.get(c))) for c in cols)
            + "</tr>"
            for p in pairs
        )
        if where:
            parts.append(f"<h3>{_e(where)}</h3>")
        parts.append(
            f'<div class="scroll"><table class="sortable" id="{page.table_id()}"><thead><tr>'
            f"{head}</tr></thead><tbody>{rows}</tbody></table></div>"
        )
    parts.append('<p class="note">Wins and p-values as the results give them.</p></section>')
    return "".join(parts)
