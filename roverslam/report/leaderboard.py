"""The leaderboard: one sortable row per variant, ranked by the SE(2)-aligned ATE, the best
value of each error column marked."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from roverslam.slam.metric_names import DRIFT, RANKING

from .values import _cell, _e, _finite, _num, _Page, _scalar, _sort_value, _wrap


def column_order(keys: list[str]) -> list[str]:
    """The leaderboard's columns: the ranking metrics present (``RANKING`` order), segment
    drift over every length, then the rest (per-length drift among them) in the order first
    seen."""
    seen = list(dict.fromkeys(keys))
    lead = [k for k in RANKING if k in seen] + [k for k in DRIFT if k in seen]
    return lead + [k for k in seen if k not in lead]


def _leaderboard_section(page: _Page, variants: Mapping[str, Any]) -> str:
    rows = {str(n): (m if isinstance(m, Mapping) else {}) for n, m in variants.items()}
    seen = [str(k) for m in rows.values() for k, v in m.items() if k != "notes" and _scalar(v)]
    seen = list(dict.fromkeys(seen))
    text = [
        k
        for k in seen
        if any(v is not None and not _num(v) for v in (m.get(k) for m in rows.values()))
    ]
    cols = column_order([k for k in seen if k not in text]) + text
    # a column only of None is kept only where a ranking metric was expected
    cols = [c for c in cols if c in RANKING or any(m.get(c) is not None for m in rows.values())]
    kinds = {c: "text" if c in text else "num" for c in cols}
    return (
        '<section id="leaderboard"><h2>Leaderboard</h2>'
        + _ranked_table(page, rows, cols, kinds, "variant")
        + "</section>"
    )


def _rank_key(cols: list[str]) -> str | None:
    return next((c for c in RANKING if c in cols), None)


def _best_values(rows: Mapping[str, Mapping[str, Any]], cols: list[str]) -> dict[str, float]:
    """The lowest finite value of each error column (ranking metrics and segment drift)."""
    lower_better = (
        set(RANKING)
        | set(DRIFT)
        | {c for c in cols if c.startswith(("drift_t_pct_", "drift_r_deg_per_m_"))}
    )
    best = {}
    for c in cols:
        if c in lower_better:
            vals = [_finite(m.get(c)) for m in rows.values()]
            vals = [v for v in vals if v is not None]
            if vals:
                best[c] = min(vals)
    return best


def _rank_note(rank: str | None) -> str:
    """The line above a ranked table: what ranks it, or that nothing does."""
    if rank is None:
        return "No ranking metric (<code>ate_se2_rmse_m</code>) in these results: input order."
    return (
        f"Ranked by <code>{_e(rank)}</code>"
        + (" (SE(2)-aligned ATE: no error of the unobservable start pose can move it)")
        * rank.startswith("ate_se2")
        + "; lower is better, the best of each error column in bold."
    )


def _ranked_table(
    page: _Page,
    rows: Mapping[str, Mapping[str, Any]],
    cols: list[str],
    kinds: Mapping[str, str],
    first: str,
    caption: str = "",
) -> str:
    """A sortable table, one row per name, ranked by the first ranking metric present
    (ascending; missing and non-finite values last), best value of each error column marked."""
    rank = _rank_key(cols)
    names = list(rows)
    if rank is not None:
        names.sort(key=lambda n: _sort_value(rows[n].get(rank)))
    best = _best_values(rows, cols)
    note = _rank_note(rank)
    head = [
        '<th data-type="num" title="rank">#</th>',
        f'<th data-type="text" class="name">{_e(first)}</th>',
    ]
    for c in cols:
        cls = ' class="rank"' if c == rank else ""
        head.append(f'<th data-type="{kinds[c]}"{cls} title="{_e(c)}">{_wrap(c)}</th>')
    body = []
    for i, n in enumerate(names, 1):
        cells = [
            f'<td data-v="{i}">{i}</td>',
            f'<th scope="row" class="name" data-v="{_e(n)}">{_e(n)}</th>',
        ]
        for c in cols:
            v = rows[n].get(c)
            cls = "best" if c in best and _finite(v) == best[c] else ""
            cells.append(_cell(v, cls))
        body.append(f'<tr data-variant="{_e(n)}">' + "".join(cells) + "</tr>")
    cap = f"<caption>{caption}</caption>" if caption else ""
    return (
        f'<p class="note">{note}</p><div class="scroll"><table class="sortable" '
        f'id="{page.table_id()}">{cap}<thead><tr>{"".join(head)}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table></div>"
    )
