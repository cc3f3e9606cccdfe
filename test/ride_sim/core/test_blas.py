"""ride_sim.core.blas: the process's OpenBLAS pools can be limited to one thread at run time."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import textwrap

from ride_sim.core import blas


def test_limit_threads_sets_every_loaded_pool_and_products_stay_on_the_calling_thread():
    # a fresh process: the pools of the test process are left alone
    code = textwrap.dedent("""
        import ctypes, json, os, time
        import numpy as np
        from ride_sim.core import blas
        changed = blas.limit_threads(1)
        getters = []
        for path in changed:
            lib = ctypes.CDLL(path)
            for name in ("openblas_get_num_threads", "openblas_get_num_threads64_",
                         "scipy_openblas_get_num_threads", "scipy_openblas_get_num_threads64_"):
                fn = getattr(lib, name, None)
                if fn is not None:
                    getters.append(fn())
                    break
        def cpu_by_thread():
            out = {}
            for tid in os.listdir("/proc/self/task"):
                fields = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
                out[tid] = int(fields[11]) + int(fields[12])
            return out
        a = np.random.default_rng(0).standard_normal((600, 600))
        before = cpu_by_thread()
        for _ in range(20):
            a @ a  # far above OpenBLAS's threading threshold
        after = cpu_by_thread()
        me = str(__import__("threading").get_native_id())
        others = sum(after[t] - before.get(t, 0) for t in after if t != me)
        print(json.dumps({"changed": changed, "loaded": blas.loaded_openblas(), "threads": getters, "others_ticks": others,
                          "mine_ticks": after[me] - before[me]}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    import json

    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["changed"], "no OpenBLAS found in a numpy + scipy process"
    assert sorted(result["changed"]) == sorted(result["loaded"])  # numpy's and scipy's pools, each once
    assert len(result["threads"]) == len(result["changed"]) and all(n == 1 for n in result["threads"])
    # the 20 products ran on the calling thread: no other thread did measurable work
    assert result["mine_ticks"] > 0
    assert result["others_ticks"] <= 2, result


def test_loaded_openblas_lists_mapped_libraries_only():
    paths = blas.loaded_openblas()
    for path in paths:
        assert os.path.exists(path) and "openblas" in os.path.basename(path).lower()
        ctypes.CDLL(path)  # loadable
