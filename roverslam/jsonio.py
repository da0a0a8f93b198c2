"""JSON text of the pipelines' results: numpy arrays and scalars, and paths, as JSON values
(NaN and infinities kept as JavaScript's literals, as Python's json module writes them)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def _default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def to_json(obj: Any) -> str:
    """``obj`` as indented JSON text; raises TypeError naming a type JSON cannot hold."""
    return json.dumps(obj, indent=2, default=_default, allow_nan=True)
