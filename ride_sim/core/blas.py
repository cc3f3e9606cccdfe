"""How many threads the process's OpenBLAS pools use (numpy and scipy each bundle their own).

On a machine with few cores a woken OpenBLAS worker spins for a while after every threaded
product, competing with whatever runs next: the node's own loop, the middleware's threads, the
other pool. The nodes' products are small (a matrix-vector step, a road chunk), so the nodes run
their BLAS on the calling thread (:func:`limit_threads`); measured in bench/RESULTS.md
(``make bench``).
"""

from __future__ import annotations

import ctypes

# the names OpenBLAS builds export: plain, 64-bit-integer, and the scipy-openblas wheels'
# prefixed ones
_SETTERS = (
    "openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
)


def loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries mapped into this process (Linux; [] elsewhere)."""
    paths: list[str] = []
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                parts = line.rstrip("\n").split(maxsplit=5)  # the path (field 6) may hold spaces
                if len(parts) == 6 and "openblas" in parts[5].lower() and parts[5] not in paths:
                    paths.append(parts[5])
    except OSError:
        return []
    return paths


def limit_threads(n: int = 1) -> list[str]:
    """Set every loaded OpenBLAS pool to ``n`` threads; returns the libraries it changed.

    Import numpy and scipy.linalg first (a library loaded later keeps its default). Does nothing
    where no OpenBLAS is loaded or its setter is not exported.
    """
    import numpy  # noqa: F401 - loads numpy's OpenBLAS
    import scipy.linalg  # noqa: F401 - loads scipy's

    changed = []
    for path in loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter.argtypes = [ctypes.c_int]
                setter.restype = None
                setter(int(n))
                changed.append(path)
                break
    return changed
