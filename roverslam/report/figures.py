"""The page's figures: every ``.png`` path the results name, read only inside the output
folder (a symlink out of it is not followed), inlined as base64 ``data:`` URIs."""

from __future__ import annotations

import base64
import logging
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from roverslam.datasets.errors import DatasetError

from .values import MAX_DEPTH, _e

log = logging.getLogger(__name__)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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
