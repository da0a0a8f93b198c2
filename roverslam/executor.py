"""The executor a Monte Carlo sweep runs on (``make_executor``): a process pool, or Dask
distributed's ``Client.get_executor()`` on a scheduler address or a local cluster, so the same
code scales from a laptop to a cluster (``roverslam.sweep`` re-exports it)."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import re
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor

from roverslam.datasets.errors import ConfigError

log = logging.getLogger(__name__)
CONNECT_TIMEOUT_S = 5  # how long a Dask scheduler has to answer [s]
_ADDRESS = r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9A-Fa-f:.]+\]|[\w.-]+):(\d{1,5})"


@contextlib.contextmanager
def make_executor(
    workers: int = 1,
    scheduler: str | None = None,
    local_cluster: int | None = None,
    processes: bool = True,
) -> Iterator[Executor]:
    """A process pool, or Dask's executor on ``scheduler`` (``[tcp://]HOST:PORT``, also
    ``tls://``, ``ws://``, ``wss://``, ``ucx://``; ``inproc://`` for one in this process) or
    on a ``LocalCluster`` of ``local_cluster`` single-threaded workers. ConfigError on a
    malformed address or a scheduler that does not answer within 5 s. ``workers`` (and
    ``local_cluster``) above the CPUs this process may use are capped there, with a warning."""
    workers, local_cluster = _capped(workers, local_cluster)
    if scheduler is not None:
        _check_address(scheduler)
    if scheduler is not None or local_cluster is not None:
        with _dask_executor(scheduler, local_cluster, processes) as ex:
            yield ex
        return
    ctx = multiprocessing.get_context("spawn")  # Open3D/TBB threads do not survive fork
    with ProcessPoolExecutor(max(1, workers), mp_context=ctx) as pool:
        yield pool


def _capped(workers: int, local_cluster: int | None) -> tuple[int, int | None]:
    """``workers`` and ``local_cluster`` capped at the CPUs this process may use (a warning
    for each capped)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    if workers > cpus:
        log.warning("--workers %d: more than the %d CPUs here; capped at %d", workers, cpus, cpus)
        workers = cpus
    if local_cluster is not None and local_cluster > cpus:
        log.warning("--local-cluster %d: more than the %d CPUs here; capped", local_cluster, cpus)
        local_cluster = cpus
    return workers, local_cluster


def _check_address(scheduler: str) -> None:
    """ConfigError unless ``scheduler`` is a Dask address ``[proto://]HOST:PORT`` (port 1 to
    65535) or ``inproc://...`` (a scheduler in this process)."""
    m = re.fullmatch(_ADDRESS, scheduler)
    inproc = re.fullmatch(r"inproc://\S+", scheduler)
    if not inproc and (m is None or not 1 <= int(m.group(3)) <= 65535):
        raise ConfigError(
            f"--scheduler {scheduler[:80]!r}: expected a Dask scheduler address "
            "[tcp://]HOST:PORT (e.g. tcp://127.0.0.1:8786)"
        )


@contextlib.contextmanager
def _dask_executor(
    scheduler: str | None, local_cluster: int | None, processes: bool
) -> Iterator[Executor]:
    """Dask's executor on a client of ``scheduler``, or else of a ``LocalCluster`` of
    ``local_cluster`` single-threaded workers (``processes``: worker processes, not threads);
    ConfigError when the scheduler does not answer within ``CONNECT_TIMEOUT_S``."""
    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            try:
                client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT_S))
            except (OSError, TimeoutError) as err:
                raise ConfigError(
                    f"--scheduler {scheduler}: no Dask scheduler answered within "
                    f"{CONNECT_TIMEOUT_S} s ({type(err).__name__}: {str(err)[:120]})"
                ) from None
        else:
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=local_cluster,
                    threads_per_worker=1,
                    processes=processes,
                    dashboard_address=None,
                )
            )
            client = stack.enter_context(Client(cluster))
        yield client.get_executor()
