"""How the page shows a value: numbers to 4 significant figures, table cells with their
sort keys, nested mappings as key-value tables, everything escaped with ``html.escape``."""

from __future__ import annotations

import html
import json
import math
import numbers
from collections.abc import Mapping
from typing import Any

MAX_ITEMS = 24  # list items and dict entries shown inline before "… N more"
MAX_TEXT = 4000  # characters of a value shown as JSON before it is cut
MAX_DEPTH = 8  # how deep the page looks for figure paths, statistics and pairs


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, (str, bool, numbers.Real))


def _num(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _sort_value(v: Any) -> tuple[int, float]:
    f = _finite(v)
    return (0, f) if f is not None else (1, 0.0)


def _finite(v: Any) -> float | None:
    if _num(v):
        f = float(v)
        return f if math.isfinite(f) else None
    return None


def _cell(v: Any, cls: str = "") -> str:
    c = [cls] if cls else []
    if v is None or (_num(v) and not math.isfinite(float(v))):
        c.append("na")
    elif not _num(v):
        c.append("t")  # text: left-aligned
    f = _finite(v)
    data = repr(f) if f is not None else ("" if _num(v) or v is None else str(v))
    attr = f' class="{" ".join(c)}"' if c else ""
    return f'<td data-v="{_e(data)}"{attr}>{_e(fmt(v))}</td>'


def fmt(v: Any) -> str:
    """A value as the page shows it: floats to 4 significant figures, None as "–", NaN and
    infinities by name."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        f = float(v)
        if math.isnan(f):
            return "NaN"
        if math.isinf(f):
            return "∞" if f > 0 else "−∞"
        return f"{f:.4g}"
    return str(v)


def _kv_table(d: Mapping[str, Any], depth: int, open_keys: set[str] = frozenset()) -> str:
    rows = []
    items = list(d.items())
    for k, v in items[: MAX_ITEMS * 4]:
        rows.append(
            f"<tr><th>{_wrap(str(k))}</th><td>{_value(v, depth, str(k) in open_keys)}</td></tr>"
        )
    if len(items) > MAX_ITEMS * 4:
        rows.append(
            f'<tr><td colspan="2" class="note">… {len(items) - MAX_ITEMS * 4} more</td></tr>'
        )
    return f'<table class="kv">{"".join(rows)}</table>'


def _value(v: Any, depth: int, open_: bool = False) -> str:
    if isinstance(v, (Mapping, list, tuple)) and not v:
        return '<span class="na">–</span>'
    if _scalar(v):
        return f'<span class="{"na" if v is None else "v"}">{_e(fmt(v))}</span>'
    if isinstance(v, (list, tuple)) and all(_scalar(x) for x in v):
        shown = ", ".join(fmt(x) for x in v[:MAX_ITEMS])
        more = f" … ({len(v) - MAX_ITEMS} more)" if len(v) > MAX_ITEMS else ""
        return f"[{_e(shown)}{_e(more)}]"
    if isinstance(v, Mapping) and depth < 3 and v:
        inner = _kv_table(v, depth + 1)
        if len(v) <= 6 and not open_ and depth > 0:
            return inner
        return f"<details{' open' * open_}><summary>{len(v)} entries</summary>{inner}</details>"
    return f"<details><summary>data</summary><pre>{_e(_json(v))}</pre></details>"


def _json(v: Any) -> str:
    try:
        text = json.dumps(v, default=str, allow_nan=True)
    except (TypeError, ValueError):  # keys JSON cannot hold, a cycle
        text = repr(v)
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT] + f" … ({len(text)} characters)"


def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _wrap(name: str) -> str:
    """A metric name, escaped, with break opportunities after its underscores."""
    return _e(name).replace("_", "_<wbr>")


class _Page:
    """Counters for the page's element ids (deterministic)."""

    def __init__(self) -> None:
        self.tables = 0
        self.sections = 0

    def table_id(self) -> str:
        self.tables += 1
        return f"table-{self.tables}"

    def section_id(self) -> str:
        self.sections += 1
        return f"stats-{self.sections}"
