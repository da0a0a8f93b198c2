"""report.html: one self-contained static page of a run's results (bench, score, sweep, suite).

Presentation only: it reads the dict a run wrote as metrics.json or summary.json and the PNG
figures that dict names, and writes ``out/report.html`` with everything inline (CSS, a few lines
of JavaScript for sorting tables, the figures as base64 ``data:`` URIs), so the page opens from
a file, offline, and can be mailed or archived as one file.

Shapes read (every key optional, extra keys shown or ignored, None and non-finite numbers shown
as such):

- bench / score: ``variants`` {name: {metric: value, "notes": {...}}}, ``skipped`` {name:
  reason} (or a count), ``options``, ``dataset``, ``ratios``, ``files`` (figure paths, nested).
- sweep: ``table`` (and ``table_paper``) {variant: {metric: {mean, median, std, min, max, n}}},
  ``plot`` / ``consistency_plot`` figure paths.
- suite: the same statistics tables with ``median``, ``iqr`` and ``ci95`` ([lo, hi]), at any
  depth (one per entry), and ``pairs``: [{a, b, metric, wins_a, wins_b, p_value}].

The leaderboard ranks by ``ate_se2_rmse_m`` (the SE(2)-aligned ATE: no error of the
unobservable start pose can move it), then shows ``final_error_origin_m``,
``ate_origin_rmse_m``, segment drift, then the rest. Every string from the input is escaped
with ``html.escape`` (variant names and notes come from users' plug-ins); no input reaches the
script. Same input, same bytes: nothing is stamped unless ``stamp`` is passed.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
import numbers
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from roverslam.datasets.errors import ConfigError, DatasetError

log = logging.getLogger(__name__)

KINDS = ("bench", "score", "sweep", "suite")
REPORT_NAME = "report.html"
GENERATOR = "roverslam report"  # marks a page this module wrote (the only one it overwrites)
# the ranking metric first, then what follows it in the leaderboard (aliases: roverslam score's
# names for the same figures)
RANKING = (
    "ate_se2_rmse_m",
    "ate_se2_m",
    "final_error_origin_m",
    "ate_origin_rmse_m",
    "ate_origin_m",
)
DRIFT = ("drift_t_pct", "drift_r_deg_per_m")
STAT_KEYS = ("median", "iqr", "ci95", "mean", "std", "min", "max", "n")
STAT_MARKERS = frozenset({"median", "mean", "iqr", "ci95"})
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MAX_ITEMS = 24  # list items and dict entries shown inline before "… N more"
MAX_TEXT = 4000  # characters of a value shown as JSON before it is cut
MAX_DEPTH = 8  # how deep the page looks for figure paths, statistics and pairs


def write_report(
    out: Path,
    metrics: Mapping[str, Any],
    *,
    title: str,
    figures: Mapping[str, Path] | None = None,
    kind: str = "bench",
    stamp: str | None = None,
) -> Path:
    """Write ``out/report.html`` for ``metrics`` (a metrics.json or summary.json dict) and
    return its path.

    Figures: every ``.png`` path ``metrics`` names (in ``files`` or elsewhere), read only where
    it resolves inside ``out`` (symlinks out of it are not followed; a missing one is listed on
    the page), plus ``figures`` ({caption: path}, read wherever they are). ``stamp``: a line
    for the footer (e.g. the run's time), left out by default so the bytes depend only on the
    input.

    Raises ConfigError for an unknown ``kind``; DatasetError when a passed figure is not a
    readable PNG, when ``out/report.html`` is a symlink or a file roverslam did not write, or
    when the page cannot be written."""
    if kind not in KINDS:
        raise ConfigError(f"report kind: {kind!r} is not one of {', '.join(KINDS)}")
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create output folder: {err.strerror}") from None
    target = out / REPORT_NAME
    _check_overwrite(target)
    figs, missing = collect_figures(out, metrics, figures)
    page = render_report(
        metrics, title=title, kind=kind, figures=figs, missing=missing, stamp=stamp
    )
    _atomic_write(target, page.encode("utf-8"))
    return target


def render_report(
    metrics: Mapping[str, Any],
    *,
    title: str,
    kind: str = "bench",
    figures: list[tuple[str, str, bytes]] | None = None,
    missing: list[str] | None = None,
    stamp: str | None = None,
) -> str:
    """The page as a string (pure: no file read). ``figures``: (caption, file name, PNG
    bytes) in page order; ``missing``: figure paths named but not found."""
    metrics = metrics if isinstance(metrics, Mapping) else {}
    page = _Page()
    body: list[str] = []
    variants = metrics.get("variants")
    stat_tables = list(_find_stat_tables(metrics))
    boxes = [f for f in figures or [] if _is_box(f)]
    plain = [f for f in figures or [] if not _is_box(f)]
    if isinstance(variants, Mapping) and variants:
        body.append(_leaderboard_section(page, variants))
    elif not stat_tables:
        body.append(
            '<section id="leaderboard"><h2>Leaderboard</h2><p>No variant ran.</p></section>'
        )
    body.append(_skipped_section(metrics.get("skipped")))
    for path, table in stat_tables:
        body.append(_stats_section(page, _table_label(path), table, _context(metrics, path)))
    pairs = list(_find_pairs(metrics))
    body.append(_pairs_section(page, pairs))
    if boxes:
        body.append(_figures_section("boxplots", "Box plots", boxes, []))
    # the top-level keys holding tables or pairs are shown above, not again under "Run"
    body.append(_run_section(metrics, {p[0] for p, _ in stat_tables + pairs}))
    if isinstance(variants, Mapping) and variants:
        body.append(_notes_section(variants))
    body.append(_figures_section("figures", "Figures", plain, missing or []))
    subtitle = _subtitle(metrics, kind)
    foot = f"<p>{_e(stamp)}</p>" if stamp else ""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">\n'
        f'<meta name="generator" content="{GENERATOR}">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_e(title)}</title>\n<style>{CSS}</style></head>\n<body>\n"
        f'<header><h1>{_e(title)}</h1><p class="sub">{subtitle}</p></header>\n<main>\n'
        + "\n".join(b for b in body if b)
        + f"\n</main>\n<footer><p>Written by roverslam ({_e(kind)} report). Click a column "
        f"header to sort; click again to reverse.</p>{foot}</footer>\n"
        f"<script>{JS}</script>\n</body></html>\n"
    )


# -- figures ---------------------------------------------------------------------------------


def collect_figures(
    out: Path, metrics: Mapping[str, Any], figures: Mapping[str, Path] | None = None
) -> tuple[list[tuple[str, str, bytes]], list[str]]:
    """The figures of the page: (caption, file name, PNG bytes) for every ``.png`` path named
    in ``metrics`` that resolves inside ``out``, then ``figures``; and the named paths not
    found there. Each file once (by resolved path)."""
    root = Path(out).resolve()
    found: list[tuple[str, str, bytes]] = []
    missing: list[str] = []
    seen: set[Path] = set()
    for label, text in _png_paths(metrics):
        path = _inside(root, Path(out), text)
        if path is None:
            missing.append(text)
            continue
        if path in seen:
            continue
        data = _read_png(path)
        if data is None:
            missing.append(text)
            continue
        seen.add(path)
        found.append((label, path.name, data))
    for label, given in (figures or {}).items():
        path = Path(given)
        try:
            resolved = path.resolve()
        except OSError as err:
            raise DatasetError(f"{path}: cannot read figure: {err.strerror}") from None
        if resolved in seen:
            continue
        data = _read_png(path)
        if data is None:
            raise DatasetError(f"{path}: figure {label!r} is not a readable PNG file")
        seen.add(resolved)
        found.append((str(label), path.name, data))
    return found, missing


def _png_paths(obj: Any, keys: tuple[str, ...] = ()) -> Iterator[tuple[str, str]]:
    """(dotted key path, string) for every string ending in .png, in the dict's order."""
    if len(keys) > MAX_DEPTH:
        return
    if isinstance(obj, str):
        if obj.lower().endswith(".png"):
            shown = keys[1:] if keys[:1] == ("files",) and len(keys) > 1 else keys
            yield ".".join(shown) or "figure", obj
    elif isinstance(obj, Mapping):
        for k, v in obj.items():
            yield from _png_paths(v, (*keys, str(k)))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _png_paths(v, (*keys, str(i)))


def _inside(root: Path, out: Path, text: str) -> Path | None:
    """The file ``text`` names, resolved, if it lies inside ``root`` (the output folder): as
    written, then relative to ``out``, then by its name in ``out`` (a folder moved since)."""
    p = Path(text)
    candidates = [p] if p.is_absolute() else [p, out / p]
    candidates.append(out / p.name)
    for c in candidates:
        try:
            r = c.resolve()
        except (OSError, RuntimeError):
            continue
        if r.is_relative_to(root) and r.is_file():
            return r
    return None


def _read_png(path: Path) -> bytes | None:
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        log.warning("%s: cannot read figure: %s", path, err.strerror)
        return None
    return data if data.startswith(PNG_MAGIC) else None


def _is_box(fig: tuple[str, str, bytes]) -> bool:
    label, name, _ = fig
    return name.lower().startswith("box") or "box" in label.lower().split(".")[-1]


def _figures_section(
    sid: str, heading: str, figs: list[tuple[str, str, bytes]], missing: list[str]
) -> str:
    if not figs and not missing:
        return ""
    parts = [f'<section id="{sid}"><h2>{_e(heading)}</h2><div class="figs">']
    for label, name, data in figs:
        uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
        parts.append(
            f'<figure><img src="{uri}" alt="{_e(label)}" loading="lazy">'
            f"<figcaption><b>{_e(label)}</b> <span>{_e(name)}</span></figcaption></figure>"
        )
    parts.append("</div>")
    if missing:
        items = "".join(f"<li><code>{_e(m)}</code></li>" for m in missing)
        parts.append(
            f'<p class="note">Named in the results but not found inside the output folder '
            f"(not shown):</p><ul>{items}</ul>"
        )
    parts.append("</section>")
    return "".join(parts)


# -- leaderboard -----------------------------------------------------------------------------


def column_order(keys: list[str]) -> list[str]:
    """The leaderboard's columns: the ranking metrics present (``RANKING`` order), segment
    drift over every length, then the rest (per-length drift among them) in the order first
    seen."""
    seen = list(dict.fromkeys(keys))
    lead = [k for k in RANKING if k in seen] + [k for k in DRIFT if k in seen]
    return lead + [k for k in seen if k not in lead]


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, (str, bool, numbers.Real))


def _num(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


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
    lower_better = (
        set(RANKING)
        | set(DRIFT)
        | {c for c in cols if c.startswith(("drift_t_pct_", "drift_r_deg_per_m_"))}
    )
    best = {}
    for c in cols:
        if c in lower_better:
            vals = [_finite(rows[n].get(c)) for n in names]
            vals = [v for v in vals if v is not None]
            if vals:
                best[c] = min(vals)
    if rank is not None:
        note = (
            f"Ranked by <code>{_e(rank)}</code>"
            + (" (SE(2)-aligned ATE: no error of the unobservable start pose can move it)")
            * rank.startswith("ate_se2")
            + "; lower is better, the best of each error column in bold."
        )
    else:
        note = "No ranking metric (<code>ate_se2_rmse_m</code>) in these results: input order."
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


# -- statistics (sweep, suite) ---------------------------------------------------------------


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


# -- the run, skipped variants, notes --------------------------------------------------------


def _subtitle(metrics: Mapping[str, Any], kind: str) -> str:
    bits = [_e(kind)]
    ds = metrics.get("dataset")
    if isinstance(ds, Mapping):
        if ds.get("scenario"):
            bits.append("scenario " + _e(str(ds["scenario"])))
        if ds.get("frames") is not None:
            bits.append(_e(fmt(ds["frames"])) + " frames")
    elif isinstance(ds, str) and ds:
        bits.append("dataset " + _e(ds))
    for where in (metrics.get("options"), metrics):
        if isinstance(where, Mapping) and isinstance(where.get("setting"), str):
            bits.append("setting: " + _e(where["setting"]))
            break
    return " · ".join(bits)


def _skipped_section(skipped: Any) -> str:
    if not skipped:
        return ""
    if isinstance(skipped, Mapping):
        items = "".join(
            f"<li><b>{_e(str(n))}</b>: {_e(fmt(why) if _scalar(why) else _json(why))}</li>"
            for n, why in skipped.items()
        )
        return f'<section id="skipped"><h2>Skipped</h2><ul>{items}</ul></section>'
    if isinstance(skipped, (list, tuple)):
        items = "".join(f"<li>{_e(fmt(s) if _scalar(s) else _json(s))}</li>" for s in skipped)
        return f'<section id="skipped"><h2>Skipped</h2><ul>{items}</ul></section>'
    return f'<section id="skipped"><h2>Skipped</h2><p>{_e(fmt(skipped))} skipped.</p></section>'


def _run_section(metrics: Mapping[str, Any], shown: set[str]) -> str:
    shown = shown | {"skipped"}
    rest = {
        str(k): v
        for k, v in metrics.items()
        if str(k) not in shown and not (k == "variants" and isinstance(v, Mapping))
    }
    if not rest:
        return ""
    # the options and the setting first: what a reader needs to know what ran
    order = sorted(rest, key=lambda k: k not in ("setting", "options", "dataset"))
    return (
        '<section id="run"><h2>Run</h2>'
        + _kv_table(
            {k: rest[k] for k in order}, depth=0, open_keys={"options", "dataset", "ratios"}
        )
        + "</section>"
    )


def _notes_section(variants: Mapping[str, Any]) -> str:
    parts = []
    for n, m in variants.items():
        if not isinstance(m, Mapping):
            continue
        extra = {str(k): v for k, v in m.items() if k != "notes" and not _scalar(v)}
        notes = m.get("notes")
        if not notes and not extra:
            continue
        body = ""
        if isinstance(notes, Mapping) and notes:
            body += _kv_table(notes, depth=1)
        elif notes:
            body += f"<pre>{_e(_json(notes))}</pre>"
        if extra:
            body += "<h4>Other fields</h4>" + _kv_table(extra, depth=1)
        count = len(notes) if isinstance(notes, Mapping) else int(bool(notes))
        what = [f"{count} note{'s' * (count != 1)}"] * bool(count)
        what += [f"{len(extra)} other field{'s' * (len(extra) != 1)}"] * bool(extra)
        parts.append(
            f'<details data-variant="{_e(str(n))}"><summary><b>{_e(str(n))}</b> '
            f'<span class="note">{", ".join(what)}</span></summary>{body}</details>'
        )
    if not parts:
        return ""
    return '<section id="notes"><h2>Variant notes</h2>' + "".join(parts) + "</section>"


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


# -- helpers ---------------------------------------------------------------------------------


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


def _check_overwrite(target: Path) -> None:
    """Refuse a symlink or a file roverslam did not write at ``target``."""
    if target.is_symlink():
        raise DatasetError(f"{target}: is a symlink; not replaced")
    if not target.exists():
        return
    try:
        with open(target, "rb") as f:
            head = f.read(512)
    except OSError as err:
        raise DatasetError(f"{target}: cannot read: {err.strerror}") from None
    if f'<meta name="generator" content="{GENERATOR}">'.encode() not in head:
        raise DatasetError(f"{target}: not written by roverslam; not replaced")


def _atomic_write(path: Path, data: bytes) -> None:
    """Write through a unique temporary name in the same folder and ``os.replace``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # a page to share (mkstemp makes it private)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise DatasetError(f"{path}: cannot write: {err.strerror or err}") from None


CSS = """
:root{--fg:#1d2330;--mut:#5b6475;--bg:#fbfbfd;--card:#fff;--line:#e2e5ec;--acc:#2f6fdb;
--best:#0b7a3b;--zebra:#f5f7fa;font-family:system-ui,-apple-system,"Segoe UI",Roboto,
"Helvetica Neue",Arial,sans-serif;color:var(--fg);background:var(--bg)}
@media (prefers-color-scheme:dark){:root{--fg:#e6e9ef;--mut:#9aa3b5;--bg:#14171d;--card:#1b1f27;
--line:#2c3240;--acc:#7aa7ff;--best:#5fd08a;--zebra:#1f242d}}
body{margin:0;line-height:1.45}
header,main,footer{max-width:1240px;margin:0 auto;padding:0 24px}
header{padding-top:28px}h1{font-size:1.7rem;margin:0 0 4px}
.sub{color:var(--mut);margin:0 0 8px}
h2{font-size:1.2rem;margin:0 0 10px}h3{font-size:1rem;margin:18px 0 8px}h4{margin:12px 0 6px}
section{background:var(--card);border:1px solid var(--line);border-radius:10px;padding:18px 20px;
margin:18px 0}
.note{color:var(--mut);font-size:.9rem}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.88rem}
table.sortable th,table.sortable td{padding:5px 9px;border-bottom:1px solid var(--line);
text-align:right;white-space:nowrap}
table.sortable thead th{position:sticky;top:0;background:var(--card);cursor:pointer;
user-select:none;vertical-align:bottom;white-space:normal;min-width:4.5em;max-width:9em;
font-weight:600;border-bottom:2px solid var(--line)}
table.sortable thead th:hover,table.sortable thead th:focus{color:var(--acc);outline:none}
table.sortable thead th[aria-sort=ascending]::after{content:" \\25B2";font-size:.7em}
table.sortable thead th[aria-sort=descending]::after{content:" \\25BC";font-size:.7em}
table.sortable tbody th,table.sortable td.t,table.sortable th[data-type=text]{text-align:left}
table.sortable tbody th{font-weight:600}
table.sortable .name{position:sticky;left:0;background:var(--card);z-index:1}
table.sortable thead th.name{z-index:2;text-align:left}
table.sortable tbody tr:nth-child(even),
table.sortable tbody tr:nth-child(even) .name{background:var(--zebra)}
table.sortable tbody tr:hover{outline:1px solid var(--acc)}
th.rank{color:var(--acc)}
td{font-variant-numeric:tabular-nums}
td.best{font-weight:700;color:var(--best)}
td.na,span.na{color:var(--mut)}
table.kv th{text-align:left;vertical-align:top;padding:3px 12px 3px 0;font-weight:600;
color:var(--mut)}
table.kv td{padding:3px 0}
details{margin:6px 0}summary{cursor:pointer}
details>table.kv,details>pre{margin:6px 0 6px 18px}
pre{white-space:pre-wrap;word-break:break-all;font-size:.8rem;max-height:24em;overflow:auto;
background:var(--zebra);padding:8px;border-radius:6px}
.figs{display:grid;grid-template-columns:repeat(auto-fill,minmax(460px,1fr));gap:16px}
figure{margin:0}figure img{width:100%;height:auto;border:1px solid var(--line);
border-radius:6px;background:#fff}
figcaption{font-size:.85rem;color:var(--mut);margin-top:4px}
footer{color:var(--mut);font-size:.85rem;padding-bottom:32px}
code{font-size:.9em}
@media print{section{break-inside:avoid;border:none}table.sortable thead th{position:static}}
"""

# sorts a table.sortable by the clicked header: numbers by value (data-v), text by locale;
# empty values (missing, NaN) last either way; marks each table data-ready once wired
JS = """
(function(){
function val(c,num){var v=c?c.getAttribute('data-v'):null;if(v===null||v==='')return null;
return num?parseFloat(v):v;}
function sortBy(t,i,th){var asc=th.getAttribute('aria-sort')!=='ascending';
var hs=t.tHead.rows[0].cells;for(var k=0;k<hs.length;k++)hs[k].removeAttribute('aria-sort');
th.setAttribute('aria-sort',asc?'ascending':'descending');
var num=th.getAttribute('data-type')==='num',b=t.tBodies[0];
var rows=Array.prototype.slice.call(b.rows);
rows.sort(function(p,q){var x=val(p.cells[i],num),y=val(q.cells[i],num);
if(x===null||y===null)return (x===null)-(y===null);
var c=num?(x<y?-1:x>y?1:0):x.localeCompare(y);return asc?c:-c;});
for(var r=0;r<rows.length;r++)b.appendChild(rows[r]);}
var ts=document.querySelectorAll('table.sortable');
for(var n=0;n<ts.length;n++)(function(t){var hs=t.tHead.rows[0].cells;
for(var i=0;i<hs.length;i++)(function(th,i){th.tabIndex=0;
th.addEventListener('click',function(){sortBy(t,i,th);});
th.addEventListener('keydown',function(e){if(e.key==='Enter'||e.key===' '){
e.preventDefault();sortBy(t,i,th);}});})(hs[i],i);
t.setAttribute('data-ready','1');})(ts[n]);
})();
"""


# Debian's headless Chromium as the tests and benchmarks/bench_report.py load a page: no GPU,
# no network of its own (the closed network refuses its background connections)
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def run_chromium(url: str, *extra: str, timeout_s: float = 60.0) -> tuple[Any, float]:
    """Headless Chromium (``CHROMIUM``, ``CHROMIUM_FLAGS``) on ``url`` with a fresh profile,
    removed afterwards: (the finished ``subprocess.CompletedProcess``, wall time [s])."""
    import os
    import shutil
    import subprocess
    import tempfile
    import time

    profile = tempfile.mkdtemp(prefix="roverslam-chromium-")
    try:
        t0 = time.perf_counter()
        res = subprocess.run(
            [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *extra, url],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            env={**os.environ, "HOME": profile},
        )
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return res, wall
