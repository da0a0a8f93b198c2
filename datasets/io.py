"""File I/O shared by every writer: atomic writes, and the one guard of output folders.

Writes: ``atomic_write_bytes`` writes to a unique temporary name beside the target, created
with ``O_CREAT | O_EXCL | O_NOFOLLOW`` (so a planted file or link at that name is never opened),
then ``os.replace``-s it into place; a target that is a symbolic link is refused.

Output folders: ``prepare_output`` is what every command that writes a folder (``generate``,
``export``, ``bench --out``) calls first. ``--force`` replaces only a folder roverslam wrote (a
``Marker`` file proves it: a manifest, a bag's ``metadata.yaml``) and in it only the entries
roverslam would write (``ours``); anything else is refused, named, and nothing is removed.
Nothing is ever removed with ``shutil.rmtree``: files are unlinked one by one and folders
removed with ``rmdir``, which fails on anything left in them. The current folder, the folders
above it and ``/`` are refused as output folders; symbolic links, as the output folder or
anywhere inside it, are refused, named.

Readers use ``path_inside`` for every path a manifest names: absolute paths, ``..`` and
links that lead out of the folder are refused.
"""

from __future__ import annotations

import errno
import itertools
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

from .errors import DatasetError

_FLAGS = (
    os.O_WRONLY
    | os.O_CREAT
    | os.O_EXCL
    | getattr(os, "O_NOFOLLOW", 0)
    | getattr(os, "O_CLOEXEC", 0)
    | getattr(os, "O_BINARY", 0)
)
_COUNTER = itertools.count()  # temporary names: pid and counter, no random draw
_SHOWN = 8  # entries named in a refusal before "and N more"

# what ``ours`` may be: fnmatch patterns of relative POSIX paths (a trailing "/" matches a
# folder, any other pattern a regular file), or a test of (relative path, is a folder)
Ours = Iterable[str] | Callable[[str, bool], bool]


def _open_unique(folder: Path, name: str) -> tuple[int, Path]:
    """A new file ``folder/.name.<pid>-<n>.tmp`` opened for writing, never an existing one."""
    for _ in range(10_000):
        tmp = folder / f".{name}.{os.getpid()}-{next(_COUNTER)}.tmp"
        try:
            return os.open(tmp, _FLAGS, 0o666), tmp  # the umask applies, as to open()
        except FileExistsError:
            continue  # a leftover of a killed process that had our pid: take the next name
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(folder / name))


def atomic_write_bytes(path: Path, data: bytes, *, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` through a unique temporary file in the same folder and an
    ``os.replace``; ``fsync`` flushes it to disk before the rename. A reader sees the old file
    or the new one, never part of one. Raises DatasetError naming the file when it cannot be
    written, and when ``path`` is a symbolic link (never written through)."""
    path = Path(path)
    if path.is_symlink():
        raise DatasetError(f"{path}: is a symbolic link; roverslam does not write through links")
    tmp: Path | None = None
    try:
        fd, tmp = _open_unique(path.parent, path.name)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        raise DatasetError(f"{path}: cannot write: {err.strerror or err}") from None


# --- output folders --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Marker:
    """The file that proves roverslam wrote a folder: ``name`` (relative to the folder), a
    regular file, and when ``test`` is given, one whose bytes it accepts (e.g. a manifest whose
    ``format`` is ours)."""

    name: str
    test: Callable[[bytes], bool] | None = None

    def found(self, folder: Path) -> bool:
        """Whether ``folder`` holds this marker (never through a link; unreadable: False)."""
        path = Path(folder) / self.name
        if path.is_symlink() or not path.is_file():
            return False
        if self.test is None:
            return True
        try:
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
            with os.fdopen(fd, "rb") as f:
                data = f.read()
        except OSError:
            return False
        try:
            return bool(self.test(data))
        except Exception:  # a corrupt marker proves nothing
            return False


def names_of(entries: list[str]) -> str:
    """Entries for a message: the first few, comma-separated, and how many more."""
    shown = ", ".join(entries[:_SHOWN])
    return shown + (f" and {len(entries) - _SHOWN} more" if len(entries) > _SHOWN else "")


def _refuse_special(out: Path) -> None:
    """The current folder, a folder above it and ``/`` are never output folders."""
    here = Path.cwd().resolve()
    target = out.resolve()
    if target == here or target in here.parents:
        where = "the current folder" if target == here else "a folder above the current one"
        raise DatasetError(
            f"{out}: is {where}; roverslam writes into a folder of its own: name a new one"
        )


def _walk(out: Path) -> tuple[list[tuple[str, bool]], list[str]]:
    """Every entry under ``out`` as (relative POSIX path, is a folder), folders before what
    they hold, and the symbolic links among them (not followed)."""
    entries: list[tuple[str, bool]] = []
    links: list[str] = []

    def visit(folder: Path, prefix: str) -> None:
        try:
            with os.scandir(folder) as it:
                items = sorted(it, key=lambda e: e.name)
        except OSError as err:
            raise DatasetError(f"{folder}: cannot read: {err.strerror or err}") from None
        for e in items:
            rel = prefix + e.name
            if e.is_symlink():
                links.append(rel)
            elif e.is_dir(follow_symlinks=False):
                entries.append((rel, True))
                visit(Path(e.path), rel + "/")
            else:
                entries.append((rel, False))

    visit(out, "")
    return entries, links


def _matcher(ours: Ours) -> Callable[[str, bool], bool]:
    """``ours`` as a test of (relative path, is a folder). Patterns also match the temporary
    files their writes leave when killed (``.NAME.tmp``, ``.NAME.*.tmp`` beside ``NAME``)."""
    if callable(ours):
        return ours
    patterns = list(ours)
    folders = [p[:-1] for p in patterns if p.endswith("/")]
    files = [p for p in patterns if not p.endswith("/")]
    for p in list(files):
        head, _, base = p.rpartition("/")
        pre = f"{head}/" if head else ""
        files += [f"{pre}.{base}.tmp", f"{pre}.{base}.*.tmp"]

    def match(rel: str, is_dir: bool) -> bool:
        return any(fnmatchcase(rel, p) for p in (folders if is_dir else files))

    return match


def inspect_output(out: Path) -> list[tuple[str, bool]] | None:
    """What an output folder holds, as (relative path, is a folder), or None when ``out`` does
    not exist. Raises DatasetError for the current folder or one above it, for ``out`` a
    symbolic link or not a folder, and for symbolic links inside it, naming them."""
    out = Path(out)
    _refuse_special(out)
    if out.is_symlink():
        raise DatasetError(
            f"{out}: is a symbolic link (to {os.readlink(out)}); roverslam writes only into a "
            "real folder: name one"
        )
    if not out.exists():
        return None
    if not out.is_dir():
        raise DatasetError(f"{out}: exists and is not a folder")
    entries, links = _walk(out)
    if links:
        raise DatasetError(
            f"{out}: holds symbolic links ({names_of(links)}); roverslam does not write through "
            "links: remove them or choose another folder"
        )
    return entries


def foreign_entries(entries: list[tuple[str, bool]], ours: Ours) -> list[str]:
    """The entries roverslam would not write (folders with a trailing ``/``), in order."""
    match = _matcher(ours)
    return [rel + ("/" if d else "") for rel, d in entries if not match(rel, d)]


def _top(entries: list[tuple[str, bool]]) -> list[str]:
    return [rel + ("/" if d else "") for rel, d in entries if "/" not in rel]


def _remove(out: Path, entries: list[tuple[str, bool]]) -> None:
    """Unlink the files, then ``rmdir`` the folders, deepest first (never a whole tree)."""
    for rel, is_dir in [*[e for e in entries if not e[1]], *reversed([e for e in entries if e[1]])]:
        path = out / rel
        try:
            path.rmdir() if is_dir else path.unlink()
        except FileNotFoundError:
            continue
        except OSError as err:
            raise DatasetError(f"{path}: cannot remove: {err.strerror or err}") from None


def clear_output(folder: Path, ours: Ours) -> list[str]:
    """Remove the entries of ``folder`` that match ``ours`` and ``folder`` itself when that
    leaves it empty; returns the entries left (not ours). Links are refused as by
    ``inspect_output``."""
    entries = inspect_output(folder)
    if entries is None:
        return []
    match = _matcher(ours)
    foreign = foreign_entries(entries, ours)
    left = {f.rstrip("/") for f in foreign}
    # a folder of ours that holds something foreign stays, with what it holds
    keep = {rel for rel, d in entries if d and any(x.startswith(rel + "/") for x in left)}
    _remove(folder, [(r, d) for r, d in entries if match(r, d) and r not in keep])
    if not foreign:
        try:
            Path(folder).rmdir()
        except OSError as err:
            raise DatasetError(f"{folder}: cannot remove: {err.strerror or err}") from None
    return foreign


def prepare_output(
    out: Path,
    *,
    force: bool,
    ours: Ours,
    marker: Marker,
    create: bool = True,
) -> Path:
    """Make ``out`` ready for a command to write its output into; returns ``out``.

    ``out`` absent: its parent folders are made (and ``out`` when ``create``). ``out`` an empty
    folder: kept. ``out`` holding anything: without ``force`` refused ("exists already, use
    --force" only when ``force`` would succeed); with ``force`` its entries are removed, but only
    when ``marker`` is found in it (roverslam wrote the folder) and every entry matches ``ours``
    (see ``Ours``: the files and folders this command writes); otherwise refused, naming the
    foreign entries, with nothing removed. ``out`` itself stays, an empty folder.

    Raises DatasetError naming the folder and the entries, also for the cases of
    ``inspect_output`` (the current folder or one above it, symbolic links) and for a file or
    folder that cannot be made or removed (e.g. a read-only folder)."""
    out = Path(out)
    entries = inspect_output(out)
    if entries is None:
        try:
            if create:
                out.mkdir(parents=True)
            else:
                out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise DatasetError(f"{out}: cannot create folder: {err.strerror or err}") from None
        return out
    if not entries:
        return out
    foreign = foreign_entries(entries, ours)
    written = marker.found(out)
    if foreign:
        raise DatasetError(
            f"{out}: holds files roverslam did not write ({names_of(foreign)}); nothing "
            "removed: move them away or choose another folder"
        )
    if not written:
        raise DatasetError(
            f"{out}: not written by roverslam (no {marker.name} of ours) and not empty "
            f"({names_of(_top(entries))}); nothing removed: choose another folder"
        )
    if not force:
        raise DatasetError(f"{out}: exists already (use --force to replace it)")
    _remove(out, entries)
    return out


def path_inside(root: Path, name: str, *, source: Path | str) -> Path:
    """``root / name`` for a relative path ``name`` read from ``source`` (a manifest), checked
    to stay inside ``root``: an absolute path, a ``..`` component, or a link that leads out of
    ``root`` raises DatasetError naming ``source`` and the entry."""
    if not isinstance(name, str) or not name or "\\" in name or "\0" in name:
        raise DatasetError(f"{source}: bad file entry {name!r}")
    parts = Path(name).parts
    if Path(name).is_absolute() or ".." in parts or name.startswith("/"):
        raise DatasetError(f"{source}: file entry {name!r} leaves the dataset folder")
    root = Path(root)
    path = root / name
    try:
        inside = path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError):  # a link loop
        inside = False
    if not inside:
        raise DatasetError(
            f"{source}: file entry {name!r} leads out of the dataset folder (a symbolic link)"
        )
    return path
