"""The run's other sections: the subtitle, skipped variants, the run's options and dataset,
and each variant's notes."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .values import _e, _json, _kv_table, _scalar, fmt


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
