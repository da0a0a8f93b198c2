"""Peak memory and CPU time around each run, in the worker process that runs it."""

from __future__ import annotations

import inspect
import json
import logging
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

from roverslam.datasets.errors import DatasetError
from roverslam.datasets.io import atomic_write_bytes

log = logging.getLogger(__name__)

RESOURCES = "resources.json"  # per run, beside its metrics.json: peak RSS and CPU time


def measure_call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` in the worker, measured: when ``fn`` is a sweep run (it takes
    ``out`` and ``index``) that was not already finished, ``resources.json`` is written beside
    its metrics.json with the process's peak RSS during the run [MiB] and its CPU time [s]
    (getrusage deltas). The peak is VmHWM after resetting it (Linux); elsewhere getrusage's
    ru_maxrss, the process's peak so far (an upper bound: an earlier run in the same worker
    counts), as ``peak_rss_method`` says. One process's figures: a worker running several
    runs in threads at once shares its peak among them."""
    from roverslam.resources import measured
    from roverslam.sweep import run_dir

    try:
        bound = inspect.signature(fn).bind(*args, **kwargs).arguments
        rd = run_dir(Path(bound["out"]), int(bound["index"]))
    except (TypeError, KeyError, ValueError):
        return fn(*args, **kwargs)
    existed = (rd / "metrics.json").exists()
    with measured() as cost:
        result = fn(*args, **kwargs)
    if existed or (isinstance(result, dict) and result.get("skipped")):
        return result
    record = {k: cost[k] for k in ("peak_rss_mib", "peak_rss_method", "cpu_s", "wall_s")}
    try:
        atomic_write_bytes(rd / RESOURCES, (json.dumps(record, indent=1) + "\n").encode())
    except DatasetError as err:  # the run's figures stand without it
        log.warning("%s", err)
    return result


class MeasuredExecutor(Executor):
    """Submits every call through ``measure_call`` on ``inner`` (a process pool or Dask's
    executor); shutting it down leaves ``inner`` to its owner."""

    def __init__(self, inner: Executor) -> None:
        self.inner = inner

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self.inner.submit(measure_call, fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, **kwargs: Any) -> None:
        return None
