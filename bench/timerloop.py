"""The machine's own ceiling for a realtime loop: a trivial loop, no ROS, no work, same rate.

``python -m bench.timerloop RATE DURATION_S sleep|spin`` prints one JSON line. Each tick k has
the deadline start + k / RATE; *sleep* waits for it in ``time.sleep`` under SCHED_FIFO (where
permitted, like the plant loop), *spin* busy-waits at normal priority (never idles the CPU). A
tick counts as missed when it starts more than one period late: the plant's definition. Whatever
this loop misses, a loop that also does work and talks to other processes misses too.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np


def run(rate_hz: float, duration_s: float, mode: str) -> dict:
    fifo = False
    if mode == "sleep":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
            fifo = True
        except (AttributeError, PermissionError, OSError):
            pass
    period = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz))
    late = np.empty(n)
    start = time.perf_counter() + 0.01
    for k in range(n):
        deadline = start + k * period
        if mode == "spin":
            while time.perf_counter() < deadline:
                pass
        else:
            remaining = deadline - time.perf_counter()
            if remaining > 0:
                time.sleep(remaining)
        late[k] = time.perf_counter() - deadline
    ms = late * 1e3
    return {"mode": mode, "fifo": fifo, "ticks": n, "miss_fraction": float(np.mean(late > period)),
            "lateness_ms_p50": float(np.percentile(ms, 50)), "lateness_ms_p99": float(np.percentile(ms, 99)),
            "lateness_ms_max": float(ms.max())}


if __name__ == "__main__":
    print(json.dumps(run(float(sys.argv[1]), float(sys.argv[2]), sys.argv[3])))
