"""The page writer: ``render_report`` assembles the sections into one self-contained page,
``write_report`` writes it as ``out/report.html``, replacing only a page roverslam wrote."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.io import atomic_write_bytes

from .assets import CSS, JS
from .figures import _figures_section, _is_box, collect_figures
from .leaderboard import _leaderboard_section
from .notes import _notes_section, _run_section, _skipped_section, _subtitle
from .pairs import _find_pairs, _pairs_section
from .stats import _context, _find_stat_tables, _stats_section, _table_label
from .values import _e, _Page

KINDS = ("bench", "score", "sweep", "suite")
REPORT_NAME = "report.html"
GENERATOR = "roverslam report"  # marks a page this module wrote (the only one it overwrites)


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
    atomic_write_bytes(target, page.encode("utf-8"))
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
