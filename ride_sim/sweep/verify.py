"""``ride-sim sweep report --verify K``: the K best designs again, through the real ROS co-simulation.

The best designs are the report's first K (:func:`ride_sim.sweep.report.best_designs`: within every
limit, lowest aggregate head a_w over the conditions), and of each its first case with status ``ok``
(its first condition's lowest realisation): the design is verified, not the luckiest road. Each case is run by
:func:`ride_sim.app.cosim.run` (passed in by ``ride-sim sweep report``: the co-simulation is a layer
above the sweep) in lockstep (road, plant, controller and recorder nodes over DDS on
this machine, recorded to a bag) with its scenario: the model with the case's overrides, the road
with the case's seed and speed, the controller with the case's gains (written to a controller
file), the rate, duration, delay and nonlinearities. The bag's outputs go through the same metric
code as the sweep (:func:`ride_sim.sweep.evaluate.metrics_rows`, with the row's start-up window
``settle_s``), and every metric column of the
row must equal the bag's to ``TOLERANCE`` (relative; absolute for values below 1).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any, Callable, Sequence


TOLERANCE = 1e-9


def best_case_ids(designs: Any, ranking: Sequence[int], k: int) -> list[int]:
    """The first ok case of each of the first ``k`` designs of the report's ``ranking``."""
    return [designs.case_ids[i][0] for i in list(ranking)[:k] if designs.case_ids[i]]


def _controller_file(name: str, settings: Sequence[tuple[str, float]], folder: Path) -> str:
    """A shipped controller by name, or (with gain overrides) a controller file with them applied."""
    if not settings:
        return name
    import yaml

    from ride_sim.core import config as cfg
    from ride_sim.core.model import apply_overrides

    data, path = cfg.load("controllers", name)
    data = apply_overrides(data, dict(settings), source=str(path))
    out = folder / f"{name}_case.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(out)


def verify_case(spec: Any, row: dict[str, Any], run_cosim: Callable[..., Any], work: Path,
                domain_id: int | None = None) -> dict[str, Any]:
    """One case through the co-simulation (``run_cosim``: :func:`ride_sim.app.cosim.run`, given by the
    command line, the layer above): the largest relative difference over the row's metrics."""
    from ride_sim.analysis.rundata import load_run
    from ride_sim.core.runconfig import RunConfig
    from ride_sim.sweep.evaluate import build_system, metrics_rows, settle_of

    scn = spec.scenario_for(spec.row_values(row), int(row["realisation"]))
    assert scn.road_seed == row["road_seed"]
    system = build_system(scn)
    config = RunConfig(model=scn.model, model_set=[f"{k}={v!r}" for k, v in scn.model_set], road=scn.road,
                       road_seed=scn.road_seed, road_speed_m_s=scn.speed_m_s or 0.0,
                       controller=_controller_file(scn.controller, scn.controller_set, work),
                       rate_hz=scn.rate_hz, duration_s=scn.duration_s, mode="lockstep",
                       actuator_delay_steps=scn.actuator_delay_steps, tyre_lift_off=scn.tyre_lift_off,
                       bump_stops=scn.bump_stops)
    bag = work / f"case_{row['case_id']}"
    outcome = run_cosim(config, bag, progress=False, domain_id=domain_id)
    if not outcome.complete:
        return {"case_id": row["case_id"], "ok": False, "max_difference": math.inf,
                "message": f"the co-simulation did not complete: {outcome.problems}", "bag": str(bag)}
    run = load_run(outcome.bag)
    import numpy as np

    y = np.column_stack([run.output(n) for n in system.outputs])
    settle = settle_of(scn)
    if settle != row["settle_s"]:
        return {"case_id": row["case_id"], "ok": False, "max_difference": math.inf, "worst_column": "settle_s",
                "message": f"the row's settle_s {row['settle_s']} s is not this version's {settle} s", "bag": str(bag)}
    mine = metrics_rows(system, [y], scn.rate_hz, settle)[0]  # the sweep's window (the row's settle_s)
    worst, where = 0.0, ""
    for key, value in mine.items():
        want = row.get(key)
        if isinstance(value, str) or value is None or want is None:
            if value != want:
                worst, where = math.inf, key
            continue
        diff = abs(value - want) / max(1.0, abs(want))
        if diff > worst:
            worst, where = diff, key
    return {"case_id": row["case_id"], "ok": worst <= TOLERANCE, "max_difference": worst, "worst_column": where,
            "bag": str(bag), "message": ""}


def verify(result: Path, case_ids: Sequence[int], run_cosim: Callable[..., Any], work: Path | None = None,
           domain_id: int | None = None) -> list[dict[str, Any]]:
    """:func:`verify_case` for the given cases of a sweep result (:func:`best_case_ids`), in ROS domain
    ``domain_id`` (None: a free one)."""
    from ride_sim.core.config import safe_load_text
    from ride_sim.sweep.results import read_metadata, read_result
    from ride_sim.sweep.spec import parse_sweep

    meta = read_metadata(result)
    spec = parse_sweep(safe_load_text(meta["ride_sim.sweep"], str(result)) or {}, source=str(result),
                       text=meta["ride_sim.sweep"])
    table = read_result(result)
    wanted = set(case_ids)
    rows = {r["case_id"]: r for r in table.to_pylist() if r["case_id"] in wanted}
    folder = Path(work) if work else Path(tempfile.mkdtemp(prefix="ride_sim_verify_"))
    folder.mkdir(parents=True, exist_ok=True)
    return [verify_case(spec, rows[i], run_cosim, folder, domain_id) for i in case_ids]
