"""Validity warnings of a run: where the model leaves the range it is valid in.

Today one: a linear tyre in tension (:class:`~ride_sim.analysis.metrics.TyreTension`: total
tyre force < 0, the tyre pulls the wheel to the road), with the time spent there in s and in %
of the run. Runs with ``tyre_lift_off`` cannot be in tension (the wheel leaves the road) and get
no warning. The same lines are printed by ``ride-sim simulate`` (from the offline result),
``ride-sim run`` (from the bag, after the run's summary) and ``ride-sim analyse`` (and in its
report's summary).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any, TextIO

from ride_sim.analysis.metrics import TyreTension, tyre_tensions


def simulated_lines(result: Any, model: Any, *, tyre_lift_off: bool) -> list[str]:
    """The warnings of an offline run (:class:`~ride_sim.core.engine.SimResult`)."""
    if tyre_lift_off:
        return []
    ratios = {
        link.name: result.output(f"{link.name}.load_ratio")
        for link in model.links
        if link.kind == "tyre" and f"{link.name}.load_ratio" in model.output_names
    }
    return [w for t in tyre_tensions(model, ratios, result.rate_hz) if (w := t.warning())]


class _TensionConsumer:
    def __init__(self, info):
        model = info.model()
        self.lift_off = bool((info.document.get("run") or {}).get("tyre_lift_off"))
        self.tensions = {
            link.name: TyreTension(link.name, model.static_tyre_load_n(link.name), info.rate_hz)
            for link in model.links
            if link.kind == "tyre"
        }

    def add(self, chunk) -> None:
        for name, tension in self.tensions.items():
            ratio = chunk.signals.get(f"{name}.load_ratio")
            if ratio is not None:
                tension.add(ratio)


def recorded_lines(bag: str | os.PathLike) -> list[str]:
    """The validity warnings of a recorded run, read from its bag chunk by chunk.

    A bag that cannot be read gives none here (its problems are the run's own lines).
    """
    from ride_sim.bagio import BagDamagedError
    from ride_sim.core.errors import ConfigError
    from ride_sim.analysis.rundata import StampsOutOfOrder, stream_run

    try:
        _, consumer = stream_run(bag, _TensionConsumer)
    except (ConfigError, StampsOutOfOrder, BagDamagedError, OSError):
        return []
    if consumer.lift_off:
        return []
    return [w for t in consumer.tensions.values() if (w := t.warning())]


def print_lines(lines: Sequence[str], file: TextIO | None = None, indent: str = "") -> None:
    """Print each line as ``<indent>validity warning: <line>`` to ``file`` (stdout)."""
    file = sys.stdout if file is None else file
    for line in lines:
        print(f"{indent}validity warning: {line}", file=file)


def print_simulated(
    result: Any, model: Any, *, tyre_lift_off: bool, file: TextIO | None = None
) -> None:
    """``ride-sim simulate``: the validity warnings of its run, one line each."""
    print_lines(simulated_lines(result, model, tyre_lift_off=tyre_lift_off), file)


def warn_analysed(analyses: Sequence[Any]) -> None:
    """``ride-sim analyse``: each run's validity warnings on stderr (the report has them too)."""
    from ride_sim.core import console

    for a in analyses:
        for line in a.warnings:
            console.warning(f"{a.label} ({a.run.bag}): {line}")
