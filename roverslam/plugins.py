"""How roverslam finds plug-ins, for each registry of the composition root (SLAM variants,
``roverslam/variants.py``; perception methods, ``roverslam/perception_methods.py``).

A plug-in gives spec objects of the registry's type: the object an installed package's entry
point loads (pytest's and Gymnasium's way), or the ``module:attr`` named by ``--plugin``; either
may be a spec, a sequence of specs, or a function returning either. Each is registered with
its source (``plug-in DIST`` or ``--plugin REF``). A broken entry point is logged and left out,
so one user's package cannot stop the built-ins; a broken ``--plugin`` is a ConfigError, the
user having named it.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Callable, Iterable
from dataclasses import replace
from typing import Any, TypeVar

from roverslam.datasets.errors import ConfigError

log = logging.getLogger(__name__)
S = TypeVar("S")


def import_attr(ref: str, what: str) -> Any:
    """``module:attr`` (attr may be dotted) imported; ConfigError naming ``what`` and ``ref``."""
    mod, sep, attr = ref.partition(":")
    if not sep or not mod or not attr:
        raise ConfigError(f"{what}: {ref!r} is not of the form module:attr")
    try:
        obj: Any = importlib.import_module(mod)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except ImportError as err:
        raise ConfigError(f"{what}: cannot import {mod!r} ({err})") from None
    except AttributeError:
        raise ConfigError(f"{what}: {mod!r} has no attribute {attr!r}") from None
    return obj


def specs_of(obj: Any, kind: type[S], where: str) -> list[S]:
    """The specs ``obj`` gives (module doc); ConfigError naming ``where`` otherwise."""
    specs = obj() if callable(obj) and not isinstance(obj, kind) else obj
    specs = [specs] if isinstance(specs, kind) else specs
    if not isinstance(specs, (list, tuple)) or not all(isinstance(s, kind) for s in specs):
        raise ConfigError(f"{where}: expected a {kind.__name__} or a list of them")
    return list(specs)


def load_refs(refs: Iterable[str], kind: type[S], register: Callable[[S], S]) -> list[str]:
    """Register the specs of each ``--plugin module:attr``; the names registered."""
    names = []
    for ref in refs:
        where = f"--plugin {ref}"
        for s in specs_of(import_attr(ref, where), kind, where):
            source = s.source if s.source != "built-in" else where  # type: ignore[attr-defined]
            names.append(register(replace(s, source=source)).name)  # type: ignore[attr-defined]
    return names


def load_entry_points(group: str, kind: type[S], register: Callable[[S], S]) -> None:
    """Register the specs of every installed entry point of ``group``."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=group):
        where = f"entry point {ep.name} = {ep.value}"
        try:
            dist = getattr(ep, "dist", None)
            source = f"plug-in {dist.name}" if dist is not None else "plug-in"
            for s in specs_of(ep.load(), kind, where):
                register(replace(s, source=source))  # type: ignore[type-var]
        except Exception as err:  # a user's package must not stop the built-ins
            log.warning("%s: not loaded (%s: %s)", where, type(err).__name__, err)
