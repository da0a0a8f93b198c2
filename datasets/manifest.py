"""Reading a dataset folder's manifest and resume markers, and checking its files against
the manifest (sizes, SHA-256, paths inside the folder). Layout: ``datasets/layout.py``."""

from __future__ import annotations

import hashlib
import json
import logging
import re
from pathlib import Path
from typing import Any

from . import validate
from .errors import DatasetError
from .io import path_inside
from .layout import FORMAT_NAME, FORMAT_VERSION, MANIFEST, OPTIONAL_FILES, TEXT_FILES

log = logging.getLogger(__name__)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read: {err.strerror}") from None
    return h.hexdigest()


def file_table(root: Path, names: list[str]) -> dict[str, dict[str, Any]]:
    """{relative path: {"bytes", "sha256"}} for the named files under ``root``."""
    out = {}
    for name in names:
        path = Path(root) / name
        out[name] = {"bytes": path.stat().st_size, "sha256": sha256_file(path)}
    return out


def read_manifest(root: Path) -> dict[str, Any]:
    """The manifest of a complete dataset; DatasetError naming the file otherwise, and naming
    any file entry that leaves ``root`` (``io.path_inside``)."""
    path = Path(root) / MANIFEST
    if path.is_symlink():
        path_inside(root, MANIFEST, source=path)  # a link within the folder is read
    if not path.exists() and not path.is_symlink():
        raise DatasetError(f"{path}: missing (not a roverslam dataset folder?)")
    manifest = _read_json(path)
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise DatasetError(f"{path}: not a {FORMAT_NAME} manifest")
    major = str(manifest.get("format_version", "0")).split(".")[0]
    if major != FORMAT_VERSION.split(".")[0]:
        raise DatasetError(
            f"{path}: format version {manifest.get('format_version')} is not readable by this "
            f"roverslam (reads {FORMAT_VERSION})"
        )
    if not manifest.get("complete"):
        raise DatasetError(
            f"{path}: the dataset is incomplete (generation was interrupted); run the same "
            "`roverslam generate` again to resume it"
        )
    files = manifest.get("files")
    if not isinstance(files, dict) or not all(
        isinstance(v, dict) and {"bytes", "sha256"} <= v.keys() for v in files.values()
    ):
        raise DatasetError(f"{path}: corrupt (no valid file table)")
    for name, entry in files.items():
        if not validate.is_count(entry["bytes"]):
            raise DatasetError(
                f"{path}: corrupt (files.{name[:80]}.bytes is {_short(entry['bytes'])}, not a "
                "byte count)"
            )
        if not (isinstance(entry["sha256"], str) and _SHA256.fullmatch(entry["sha256"])):
            raise DatasetError(
                f"{path}: corrupt (files.{name[:80]}.sha256 is not 64 hexadecimal digits)"
            )
    if "n_frames" in manifest and not validate.is_count(manifest["n_frames"]):
        raise DatasetError(
            f"{path}: corrupt (n_frames is {_short(manifest['n_frames'])}, not a count)"
        )
    for name in files:
        path_inside(root, name, source=path)
    absent = [name for name in TEXT_FILES if name not in files and name not in OPTIONAL_FILES]
    if absent:
        raise DatasetError(f"{path}: lists no entry for {', '.join(absent)}")
    if not isinstance(manifest.get("point_files", True), bool):
        raise DatasetError(f"{path}: corrupt (point_files is not true or false)")
    return manifest


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _short(value: object) -> str:
    """``repr(value)`` cut to 40 characters (a corrupt file's value in a message)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _read_json(path: Path) -> Any:
    """A JSON file of at most ``validate.MAX_JSON_BYTES`` (a regular file, UTF-8) nested at
    most 64 deep; DatasetError naming it otherwise."""
    text = validate.read_text_file(path, validate.MAX_JSON_BYTES)
    try:
        data = json.loads(text)
    except ValueError as err:
        raise DatasetError(f"{path}: corrupt (not valid JSON: {str(err)[:80]})") from None
    except RecursionError:
        raise DatasetError(f"{path}: corrupt (JSON nested too deeply)") from None
    if not validate.json_depth_ok(data):
        raise DatasetError(f"{path}: corrupt (JSON nested too deeply)")
    return data


def _marker_rows(rows: Any) -> bool:
    return isinstance(rows, list) and all(
        isinstance(r, list) and len(r) == 7 and all(validate.finite_number(v) for v in r)
        for r in rows
    )


def _marker_ids(ids: Any, n: int) -> bool:
    return (
        isinstance(ids, list)
        and len(ids) == n
        and all(i is None or validate.is_count(i) for i in ids)
    )


def read_marker(path: Path) -> dict[str, Any] | None:
    """A frame's resume marker ``.partial/NNNNNN.json``, checked whole: its ``index`` that of
    its name, its observations rows of 7 finite numbers (t, range, bearing, covariance), their
    ids as many as they (ints or null), ``points`` a count or null, ``slip`` a number or null.
    A damaged marker gives None with a warning naming it (the frame is then made again)."""
    path = Path(path)
    try:
        index = int(path.stem) if re.fullmatch(r"\d{6}", path.stem) else None
        rec = _read_json(path) if index is not None else None
    except DatasetError as err:
        log.warning("%s; the frame is made again", err)
        return None
    ok = (
        isinstance(rec, dict)
        and validate.is_count(rec.get("index"))
        and rec["index"] == index
        and _marker_rows(rec.get("observations"))
        and _marker_rows(rec.get("ideal_observations"))
        and _marker_ids(rec.get("observation_ids"), len(rec["observations"]))
        and _marker_ids(rec.get("ideal_observation_ids"), len(rec["ideal_observations"]))
        and (rec.get("points") is None or validate.is_count(rec.get("points")))
        and (rec.get("slip") is None or validate.finite_number(rec.get("slip")))
    )
    if not ok:
        log.warning("%s: damaged resume marker; the frame is made again", path)
        return None
    return rec


def started_with_point_files(root: Path) -> bool:
    """Whether ``root`` holds an unfinished dataset whose run writes point files (a resumed
    run must keep to that); False when it holds none."""
    try:
        head = json.loads((Path(root) / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(head, dict) and not head.get("complete") and has_point_files(head)


def has_point_files(manifest: dict[str, Any]) -> bool:
    """Whether the dataset holds its scans (velodyne/labels/rings); absent in folders written
    before the key existed, which always do."""
    return bool(manifest.get("point_files", True))


def check_file(root: Path, name: str, entry: dict[str, Any], *, hash_it: bool) -> None:
    """Missing, truncated or corrupt (checksum mismatch) files raise DatasetError naming them;
    so does ``name`` leaving ``root`` (absolute, ``..``, a link out: ``io.path_inside``)."""
    path = path_inside(root, name, source=Path(root) / MANIFEST)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (listed in {MANIFEST})") from None
    if size < entry["bytes"]:
        raise DatasetError(f"{path}: truncated ({size} bytes, expected {entry['bytes']})")
    if size != entry["bytes"]:
        raise DatasetError(f"{path}: corrupt ({size} bytes, expected {entry['bytes']})")
    if hash_it and sha256_file(path) != entry["sha256"]:
        raise DatasetError(f"{path}: corrupt (SHA-256 does not match {MANIFEST})")
