"""ride_sim.sweep.cluster: the allocator of workers whose nanny fixed glibc's malloc thresholds.

The effect is counted in page faults (not time): an array above glibc's mmap threshold that is
mapped afresh on every allocation faults each of its pages in again.
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def faults_of_reallocation(n: int = 200) -> int:
    """Minor page faults of allocating, touching and freeing a 1 MiB array ``n`` times (below
    numpy's 4 MiB huge-page hint, above glibc's 128 KiB start mmap threshold)."""
    import resource

    import numpy as np

    before = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
    for _ in range(n):
        a = np.ones(2**17)  # 1 MiB, every page written
        del a
    return resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - before


CHILD = inspect.getsource(faults_of_reallocation) + textwrap.dedent("""\
    import json
    from ride_sim.sweep.cluster import tune_allocator
    faults_of_reallocation(5)
    before = faults_of_reallocation()
    tuned = tune_allocator()
    faults_of_reallocation(5)
    print(json.dumps([before, tuned, faults_of_reallocation()]))
    """)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the allocator callback calls glibc's mallopt, which only Linux has")
@pytest.mark.parametrize("environ", [{"MALLOC_TRIM_THRESHOLD_": "65536"}, {}])
def test_tune_allocator_keeps_arrays_in_the_heap_where_the_nanny_fixed_the_thresholds(environ):
    import json

    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**env, **environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    before, tuned, after = json.loads(proc.stdout.strip().splitlines()[-1])
    if environ:  # fixed thresholds: every allocation mapped and faulted in (256 pages a time)
        assert tuned and before > 200 * 200 and after < 0.1 * before, (before, after)
    else:  # glibc's dynamic threshold: already in the heap, left alone
        assert not tuned and before < 200 * 50 and after < 200 * 50, (before, after)


def _faults_before_and_after_registering() -> tuple[int, int]:
    import logging

    from distributed import Client, LocalCluster

    from ride_sim.sweep.cluster import register_allocator

    with (
        LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        env = next(iter(client.run(lambda: dict(os.environ)).values()))
        assert env.get("MALLOC_TRIM_THRESHOLD_") == "65536"  # Dask's nanny default
        client.run(faults_of_reallocation, 5)
        before = next(iter(client.run(faults_of_reallocation).values()))
        register_allocator(client)
        client.run(faults_of_reallocation, 5)
        after = next(iter(client.run(faults_of_reallocation).values()))
    return before, after


def test_a_worker_under_dasks_own_nanny_settings_is_tuned_by_the_client():
    """A LocalCluster with Dask's default nanny environment (what `dask worker` gets): the client's
    registered callback runs on the worker and takes the faults away."""
    import cloudpickle

    module = sys.modules[faults_of_reallocation.__module__]
    cloudpickle.register_pickle_by_value(module)  # the workers need not import the tests
    try:
        before, after = _faults_before_and_after_registering()
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    assert before > 200 * 200 and after < 0.1 * before, (before, after)
