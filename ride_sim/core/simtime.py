"""Sim time: step k of a run at ``rate_hz`` is stamped t_k = k / rate in integer nanoseconds.

Every node and the bags use these stamps; a stamp maps back to its step exactly when the rate
divides 1e9.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def stamp_ns(step: int, rate_hz: float) -> int:
    """Sim-time stamp of step k in integer nanoseconds (exact for rates dividing 1e9)."""
    return int(round(step * NS_PER_S / rate_hz))


def step_of(ns: int, rate_hz: float) -> int:
    """The step nearest to stamp ``ns`` at ``rate_hz``, rounded (inverse of :func:`stamp_ns`).

    Args:
        ns: a sim-time stamp in integer nanoseconds.
        rate_hz: the loop rate in Hz.

    Returns:
        round(ns * rate / 1e9); use :func:`measurement_step` to know whether ``ns`` is exactly a
        step's stamp.
    """
    return int(round(ns * rate_hz / NS_PER_S))


def measurement_step(ns: int, rate_hz: float) -> int | None:
    """The step whose measurement carries stamp ``ns``, or None when ``ns`` is no step's stamp."""
    if ns < 0:
        return None
    k = step_of(ns, rate_hz)
    return k if stamp_ns(k, rate_hz) == ns else None
