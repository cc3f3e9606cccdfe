"""The Dask client of a sweep or a tuning run: an existing scheduler, or a LocalCluster on 127.0.0.1.

A LocalCluster has one worker process per core (or ``n_workers``), one thread each; Dask's nanny
sets ``OMP/MKL/OPENBLAS_NUM_THREADS=1`` before a worker starts, and the tasks pin the loaded
OpenBLAS pools to one thread as well (:func:`ride_sim.core.blas.limit_threads`), also on workers
started by hand.

Every client registers :func:`tune_allocator` as a worker setup callback (run on the workers there
and on every worker that joins later): a worker whose nanny fixed glibc's malloc thresholds
(``MALLOC_TRIM_THRESHOLD_``, as ``dask worker`` does) gets thresholds that keep a case's arrays in
the heap (bench/DESIGN_NOTES.md, "Dask workers without Dask's MALLOC_TRIM_THRESHOLD_").
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any, Iterator

from ride_sim.core.errors import ConfigError


#: Dask settings of the sweep's own LocalCluster (an existing cluster keeps its own). Dask's
#: defaults poll for an interactive session: every process checks its event loop every 20 ms, each
#: nanny measures its worker's memory every 100 ms, each worker samples its task's stack every
#: 10 ms for the dashboard's profile page. On two cores that polling is CPU taken from the cases
#: (bench/DESIGN_NOTES.md, "The sweep's driver shares its core with the workers"). The memory limits
#: still act, at most a second late; the dashboard shows the task stream and progress, not the
#: per-task profile.
LOCAL_CLUSTER_CONFIG = {
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.profile.enabled": False,
}


#: Seconds to reach a scheduler (connect and Dask's handshake) before ``--scheduler`` is refused.
CONNECT_TIMEOUT_S = 20.0
#: Seconds a scheduler may have no worker before the run is refused (``dask worker ADDRESS`` joins).
WORKER_WAIT_S = 60.0


def probe_scheduler(address: str, timeout_s: float | None = None) -> None:
    """Connect to ``address`` and complete Dask's handshake within ``timeout_s`` (CONNECT_TIMEOUT_S), or
    ConfigError on ``--scheduler``. ``distributed.Client``'s own timeout covers the TCP connect but not
    the handshake that follows (``distributed.comm.connect`` then reads the peer's reply without a
    deadline), so a silent listener or an HTTP server held it for good; this deadline covers both."""
    import asyncio

    from distributed.comm import connect

    limit = CONNECT_TIMEOUT_S if timeout_s is None else float(timeout_s)

    async def handshake() -> None:
        comm = await connect(address, timeout=limit)
        await comm.close()

    async def bounded() -> None:
        await asyncio.wait_for(handshake(), limit)

    try:
        asyncio.run(bounded())
    except (asyncio.TimeoutError, TimeoutError):
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: no Dask handshake within {limit:g} s "
                          "(is a Dask scheduler listening there?)", key="--scheduler") from None
    except Exception as exc:  # noqa: BLE001 - whatever the peer sent that is not Dask's handshake
        detail = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise ConfigError(f"cannot reach the Dask scheduler at {address} ({detail})", key="--scheduler") from None


def wait_for_workers(client: Any, address: str, timeout_s: float | None = None) -> None:
    """At least one worker within ``timeout_s`` (WORKER_WAIT_S), else ConfigError on ``--scheduler``."""
    limit = WORKER_WAIT_S if timeout_s is None else float(timeout_s)
    try:
        client.wait_for_workers(1, timeout=limit)
    except (TimeoutError, OSError) as exc:
        if isinstance(exc, OSError) and not isinstance(exc, TimeoutError):
            raise SchedulerLost(f"the Dask scheduler at {address} went away ({exc})") from None
        if address.startswith("tcp://"):
            raise ConfigError(f"the Dask scheduler at {address} has no worker after {limit:g} s (start one with "
                              f"`dask worker {address}`)", key="--scheduler") from None
        raise ConfigError(f"{address}: no worker started within {limit:g} s", key="--workers") from None


#: mallopt parameters (glibc's malloc.h).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: The largest mmap threshold glibc's dynamic threshold reaches on a 64-bit machine
#: (DEFAULT_MMAP_THRESHOLD_MAX, bytes); the trim threshold follows it at twice that, as glibc does.
MMAP_THRESHOLD_MAX = 32 * 1024**2
#: Variables that make glibc fix its thresholds at process start (its dynamic threshold then stays off).
MALLOC_VARIABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_")


def tune_allocator() -> bool:
    """Give this process glibc thresholds that keep a case's arrays in the heap, if they were fixed.

    glibc serves an allocation above its mmap threshold (128 KiB at start) by ``mmap`` and returns
    it by ``munmap`` on free; by default it raises the threshold to the size of a freed block (up to
    :data:`MMAP_THRESHOLD_MAX`), so arrays freed and allocated again come from the heap. Any of
    :data:`MALLOC_VARIABLES` in the environment (Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536``)
    turns that off: every array of a case above 128 KiB is then mapped, faulted in page by page and
    unmapped again. This sets the thresholds that adaptation would reach (mmap
    :data:`MMAP_THRESHOLD_MAX`, trim twice that) with ``mallopt``; a worker keeps at most that much
    freed memory. Without those variables (the sweep's LocalCluster, ``dask worker --no-nanny``) or
    without glibc it does nothing.

    Returns:
        True when the thresholds were set.
    """
    import ctypes
    import os

    if not any(os.environ.get(name) for name in MALLOC_VARIABLES):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX)) and bool(mallopt(M_TRIM_THRESHOLD,
                                                                              2 * MMAP_THRESHOLD_MAX))


def register_allocator(client: Any) -> None:
    """Run :func:`tune_allocator` on every worker of ``client``'s cluster, now and when one joins."""
    client.register_worker_callbacks(setup=tune_allocator)


class SchedulerLost(RuntimeError):
    """The scheduler stopped answering during a run (killed, its machine gone)."""


@dataclass
class Connection:
    """A connected client and where it computes (for the progress lines)."""

    client: Any
    where: str


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None) -> Iterator[Connection]:
    """A client of ``scheduler`` (``tcp://HOST:PORT``), else of a new LocalCluster; closed on exit.

    An unreachable scheduler is a ConfigError on ``--scheduler``.
    """
    import logging
    import os

    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S:g}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler} ({exc})", key="--scheduler") from None
        where = f"scheduler {scheduler}"
    else:
        workers = n_workers or os.cpu_count() or 1
        import dask

        # Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, so that freed memory
        # goes back to the OS at once; a case allocates and frees numpy arrays of megabytes,
        # which then fault their pages in again every time. Workers keep glibc's own (adaptive)
        # threshold, as a serial run does (bench/DESIGN_NOTES.md, "Dask workers without Dask's
        # MALLOC_TRIM_THRESHOLD_").
        environ = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
                   if k != "MALLOC_TRIM_THRESHOLD_"}
        with dask.config.set({"distributed.nanny.pre-spawn-environ": environ, **LOCAL_CLUSTER_CONFIG}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
        client = Client(cluster)
        where = f"LocalCluster, {workers} worker(s) x 1 thread"
    try:
        register_allocator(client)
        yield Connection(client, where)
    finally:
        client.close(timeout=CONNECT_TIMEOUT_S)
        if cluster is not None:
            cluster.close()
