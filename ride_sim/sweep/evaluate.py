"""Run a chunk of sweep cases where it lands (a Dask worker or this process); one row per case.

Models, controllers and road descriptions are built here and kept for the life of the process
(a worker meets the same few designs many times). The road of every realisation is generated
here too, so only case descriptions travel to a worker and only rows come back.

Cases of a chunk that share one closed loop (everything but the road seed) are run together:
one ``sample_batch`` call generates their roads, then

- a linear loop (no tyre lift-off, no bump stops) goes through ``engine.simulate_batch`` (the
  vectorised LTI engine); if the batch reaches an actuator's force or slew-rate limit the loop
  was not linear after all, and those cases are rerun per step (``engine`` column ``per_step``);
- a nonlinear loop (tyre lift-off, bump stops) and a controller without a state-space form go
  through the per-step ``engine.simulate``, on the same generated road.

Columns of a row (``None`` where a case has no value):

- ``case_id``, ``case_key`` (:func:`ride_sim.sweep.spec.case_key`), every axis value,
  ``realisation``, ``road_seed``;
- per body ``b`` (its vertical acceleration ``b.z.acc``; :func:`metrics_rows`, equal to
  :func:`ride_sim.analysis.metrics.segment_report`):
  ``seg.b.peak_m_s2`` (raw peak), ``seg.b.a_w_m_s2`` (Wk r.m.s.), ``seg.b.vdv_m_s1_75``,
  ``seg.b.mtvv_m_s2``, ``seg.b.comfort`` (ISO 2631-1 Annex C label);
- per suspension or seat link: ``link.<name>.travel_peak_m`` and ``link.<name>.travel_rms_m``
  (peak and r.m.s. of the deflection from static);
- per tyre: ``tyre.<name>.load_ratio_peak`` and ``tyre.<name>.load_ratio_rms`` (peak and r.m.s. of
  dynamic / static load), ``tyre.<name>.liftoff_s`` (time with total tyre force <= 0);
- per actuator: ``actuator.<name>.force_peak_n`` (peak |applied force|) and
  ``actuator.<name>.power_peak_w`` (peak |force x stroke rate|);
- summaries: ``head_a_w_m_s2`` (the head's a_w, else the last body's), ``suspension_travel_peak_m``
  and ``suspension_travel_rms_m`` (the largest over suspension links), ``tyre_load_ratio_peak``,
  ``tyre_load_ratio_rms`` and ``liftoff_s`` (worst tyre), ``actuator_force_peak_n`` and
  ``actuator_power_peak_w`` (over actuators; 0 when passive);
- ``settle_s``: the start-up window every metric above skips (:func:`settle_of`): the metrics are
  of t >= settle_s (the Wk weighting runs over the whole record, from rest, and a_w, VDV and MTVV
  are of its part after settle_s, so the weighting's own start is skipped too);
- ``status``: ``ok``; ``unstable`` (closed-loop spectral radius >= 1: not simulated);
  ``non_finite`` (the run diverged); ``error`` (``message`` says why); plus ``engine``
  (``batch`` or ``per_step``), ``spectral_radius``, and the CPU split ``road_s``, ``loop_s``,
  ``metrics_s`` (CPU s of the computing thread per case; a group's time shared equally).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ride_sim.core.errors import ConfigError, one_line
from ride_sim.sweep.results import EncodedPart, encode_part
from ride_sim.sweep.spec import SETTLE_ISO_S, Case, Scenario

_CACHE: dict[Any, Any] = {}
METRIC_BLOCK = 16  # cases whose metrics are computed together (bounded memory)
WINDOW_BLOCK = 2048  # samples per step of the MTVV window search
_BLAS_LIMITED: list[bool] = []


@dataclass
class System:
    """A model and controller built for one scenario, with what the sweep reads from them."""

    model: Any
    controller: Any
    spectral_radius: float | None
    outputs: list[str]
    bodies: list[str]
    travel_links: list[str]
    suspension_links: list[str]
    tyres: list[str]
    actuators: list[str]
    linear_controller: bool


def build_system(scn: Scenario) -> System:
    """The model and controller of ``scn`` (kept per process); ConfigError for a bad key or name."""
    key = ("system", scn.model, scn.model_set, scn.controller, scn.controller_set, scn.rate_hz,
           scn.actuator_delay_steps)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    from ride_controller.loader import build_controller

    from ride_sim.core import config as cfg
    from ride_sim.core.engine import linear_controller_ss
    from ride_sim.core.model import apply_overrides, load_model
    from ride_sim.core.stability import closed_loop_spectral_radius

    model = load_model(scn.model, overrides=dict(scn.model_set) or None)
    data, path = cfg.load("controllers", scn.controller)
    data = apply_overrides(data, dict(scn.controller_set) or None, source=str(path))
    controller = build_controller(data, model, scn.rate_hz, source=str(path),
                                  actuator_delay_steps=scn.actuator_delay_steps, check_stability=False)
    try:
        linear_controller_ss(controller, scn.rate_hz)
        linear = True
    except ConfigError:
        linear = False
    radius = closed_loop_spectral_radius(model, controller, scn.rate_hz, scn.actuator_delay_steps)
    bodies = [b.name for b in model.bodies]
    travel = [lk.name for lk in model.links if lk.kind in ("suspension", "seat")]
    suspension = [lk.name for lk in model.links if lk.kind == "suspension"]
    tyres = [lk.name for lk in model.links if lk.kind == "tyre"]
    actuators = [a.name for a in model.actuators]
    outputs = ([f"{b}.z.acc" for b in bodies] + [f"{n}.deflection" for n in travel]
               + [f"{n}.load_ratio" for n in tyres]
               + [f"actuator.{a}.{q}" for a in actuators for q in ("force", "stroke_rate")])
    system = System(model, controller, radius, outputs, bodies, travel, suspension, tyres, actuators, linear)
    if len(_CACHE) > 256:
        _CACHE.clear()
    _CACHE[key] = system
    return system


def build_road(scn: Scenario) -> Any:
    """The road description of ``scn`` (kept per process; realisations come from its seeds)."""
    key = ("road", scn.road, scn.speed_m_s)
    road = _CACHE.get(key)
    if road is None:
        from ride_road import load_road

        road = _CACHE[key] = load_road(scn.road, speed_m_s=scn.speed_m_s)
    return road


def settle_of(scn: Scenario) -> float:
    """The start-up window (s) the metrics of ``scn`` skip: its ``settle_s``, else
    :data:`~ride_sim.sweep.spec.SETTLE_ISO_S` on an ISO 8608 road that starts at its random height
    (no fade-in), else 0 (a deterministic road, or one faded in from z = 0, starts at rest)."""
    if scn.settle_s is not None:
        return float(scn.settle_s)
    from ride_road.iso8608 import RandomRoad

    road = build_road(scn)
    return SETTLE_ISO_S if isinstance(road, RandomRoad) and not road.fade_in_m > 0 else 0.0


def settle_samples(settle_s: float, rate_hz: float) -> int:
    """Samples skipped at the start: those before t = settle_s (sample k is at t = k / rate)."""
    return int(math.ceil(settle_s * rate_hz - 1e-9))


class _Generated:
    """Road realisations generated once; hands the engine the one (``sample``) or the run
    (``sample_batch``) of realisations it asks for."""

    def __init__(self, road: Any, z: np.ndarray, vz: np.ndarray, seed0: int):
        self.road, self.z, self.vz, self.seed0 = road, z, vz, seed0
        self.index = 0
        self.description = getattr(road, "description", "road")

    def sample(self, t_s: np.ndarray, contacts: Sequence, hold_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Realisation ``index``; a deterministic road sampled for a hold (``hold_s``, the per-step
        engine's zero-order hold: an ideal step's rise as a velocity pulse) is the road's own
        ``sample``, as ``engine.simulate`` would call it (it does not depend on the seed)."""
        from ride_road.iso8608 import RandomRoad

        if hold_s is not None and not isinstance(self.road, RandomRoad):
            return self.road.sample(t_s, contacts, hold_s=hold_s)
        return self.z[self.index], self.vz[self.index]

    def sample_batch(self, t_s: np.ndarray, contacts: Sequence, n: int, seed: int,
                     hold_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        i = seed - self.seed0
        return self.z[i:i + n], self.vz[i:i + n]


def _limit_threads() -> None:
    """Single-threaded BLAS in this process, once: one worker per core, threads only fight."""
    if not _BLAS_LIMITED:
        from ride_sim.core.blas import limit_threads

        limit_threads(1)
        _BLAS_LIMITED.append(True)


def metrics_rows(system: System, ys: Sequence[np.ndarray], rate_hz: float, settle_s: float = 0.0) -> list[dict[str, Any]]:
    """The metric columns of cases whose outputs are ``ys`` (each (n_samples, len(system.outputs))),
    of the samples at t >= ``settle_s`` (:func:`settle_samples`; the Wk weighting runs from t = 0).

    Only what a row holds, for every case and body at once: the Wk weighting of all the bodies'
    accelerations is one call (:func:`ride_sim.core.iso2631.weight` along the last axis, the
    method ``segment_report`` picks), and a_w, VDV and MTVV use the formulas of
    :mod:`ride_sim.analysis.metrics` that ``segment_report`` applies to one signal, so a row equals
    ``segment_report`` of each body to rounding (tested to 1e-9) when ``settle_s`` is 0. What
    ``segment_report`` adds (settling time, overshoot, crest factor, ratios) is not computed. The
    same function computes ``--verify``'s metrics of a bag (:mod:`ride_sim.sweep.verify`).
    """
    from ride_sim.core.iso2631 import weight
    from ride_sim.analysis.metrics import comfort_reaction

    n = len(ys)
    n_t = ys[0].shape[0] if n else 0
    col = {name: i for i, name in enumerate(system.outputs)}
    acc_cols = [col[f"{b}.z.acc"] for b in system.bodies]
    acc = np.empty((n, len(acc_cols), n_t))
    for i, y in enumerate(ys):
        acc[i] = y[:, acc_cols].T
    # the formulas of metrics.rms, vdv and mtvv (running_rms, tau 1 s) on the weighted signal,
    # in place and without whole-array temporaries (they cost more than the arithmetic)
    k0 = settle_samples(settle_s, rate_hz)
    if not 0 <= k0 < n_t or n == 0:
        if n == 0:
            return []
        raise ConfigError(f"settle_s {settle_s:g} s leaves no sample of the {n_t / rate_hz:g} s run", key="settle_s")
    sq = weight(acc, rate_hz, "Wk", "auto")
    if k0:  # the window: the weighted signal from k0 on, contiguous for the in-place steps below
        sq = np.ascontiguousarray(sq[..., k0:])
        acc = acc[..., k0:]
        n_t -= k0
    np.multiply(sq, sq, out=sq)
    a_w = np.sqrt(np.mean(sq, axis=-1))
    dose = (np.einsum("...i,...i->...", sq, sq) / rate_hz) ** 0.25
    m = max(1, round(1.0 * rate_hz))
    csum = np.cumsum(sq, axis=-1, out=sq)
    # the window ending at sample k holds csum[k] (k < m) or csum[k] - csum[k - m]; csum never falls
    window = csum[..., min(m, n_t) - 1].copy()
    for start in range(m, n_t, WINDOW_BLOCK):  # (blocks of samples: the difference stays in cache)
        stop = min(start + WINDOW_BLOCK, n_t)
        np.maximum(window, (csum[..., start:stop] - csum[..., start - m:stop - m]).max(axis=-1), out=window)
    max_tv = np.sqrt(np.maximum(window, 0.0) / m)
    peak = np.maximum(acc.max(axis=-1), -acc.min(axis=-1))
    head = system.bodies.index("head") if "head" in system.bodies else len(system.bodies) - 1
    travel_cols = [col[f"{x}.deflection"] for x in system.travel_links]
    ratio_cols = [col[f"{x}.load_ratio"] for x in system.tyres]
    force_cols = [col[f"actuator.{a}.force"] for a in system.actuators]
    rate_cols = [col[f"actuator.{a}.stroke_rate"] for a in system.actuators]
    susp = [system.travel_links.index(x) for x in system.suspension_links]
    rows = []
    for i, y in enumerate(ys):
        row: dict[str, Any] = {}
        for j, b in enumerate(system.bodies):
            row[f"seg.{b}.peak_m_s2"] = float(peak[i, j])
            row[f"seg.{b}.a_w_m_s2"] = float(a_w[i, j])
            row[f"seg.{b}.vdv_m_s1_75"] = float(dose[i, j])
            row[f"seg.{b}.mtvv_m_s2"] = float(max_tv[i, j])
            row[f"seg.{b}.comfort"] = comfort_reaction(float(a_w[i, j]))
        row["head_a_w_m_s2"] = float(a_w[i, head])
        y = y[k0:]
        deflection = y[:, travel_cols]
        travel = np.abs(deflection).max(axis=0)
        travel_rms = np.sqrt(np.mean(deflection * deflection, axis=0))
        for j, x in enumerate(system.travel_links):
            row[f"link.{x}.travel_peak_m"] = float(travel[j])
            row[f"link.{x}.travel_rms_m"] = float(travel_rms[j])
        row["suspension_travel_peak_m"] = float(travel[susp].max()) if susp else None
        row["suspension_travel_rms_m"] = float(travel_rms[susp].max()) if susp else None
        ratio = y[:, ratio_cols]
        ratio_peak = np.abs(ratio).max(axis=0)
        ratio_rms = np.sqrt(np.mean(ratio * ratio, axis=0))
        # total force = static (1 + ratio) <= 0, as ride-sim analyse counts lift-off
        liftoff = np.count_nonzero(ratio <= -1.0, axis=0) / rate_hz
        for j, x in enumerate(system.tyres):
            row[f"tyre.{x}.load_ratio_peak"] = float(ratio_peak[j])
            row[f"tyre.{x}.load_ratio_rms"] = float(ratio_rms[j])
            row[f"tyre.{x}.liftoff_s"] = float(liftoff[j])
        row["tyre_load_ratio_peak"] = float(ratio_peak.max()) if system.tyres else None
        row["tyre_load_ratio_rms"] = float(ratio_rms.max()) if system.tyres else None
        row["liftoff_s"] = float(liftoff.max()) if system.tyres else None
        force = y[:, force_cols]
        force_peak = np.abs(force).max(axis=0)
        power_peak = np.abs(force * y[:, rate_cols]).max(axis=0)
        for j, a in enumerate(system.actuators):
            row[f"actuator.{a}.force_peak_n"] = float(force_peak[j])
            row[f"actuator.{a}.power_peak_w"] = float(power_peak[j])
        row["actuator_force_peak_n"] = float(force_peak.max()) if system.actuators else 0.0
        row["actuator_power_peak_w"] = float(power_peak.max()) if system.actuators else 0.0
        rows.append(row)
    return rows


def _within_limits(system: System, y: np.ndarray, rate_hz: float) -> bool:
    """True when no actuator reached its force or slew-rate limit (the batch was exactly linear)."""
    col = {name: i for i, name in enumerate(system.outputs)}
    for act in system.model.actuators:
        f = y[..., col[f"actuator.{act.name}.force"]]
        if np.abs(f).max() >= act.force_limit_n * (1 - 1e-9):
            return False
        if math.isfinite(act.rate_limit_n_s) and f.shape[-1] > 1 and \
                np.abs(np.diff(f, axis=-1)).max() * rate_hz >= act.rate_limit_n_s * (1 - 1e-9):
            return False
    return True


def _base_row(case: Case) -> dict[str, Any]:
    return {"case_id": case.case_id, "case_key": case.key, **case.values, "road_seed": case.scenario.road_seed}


def _run_group(cases: list[Case]) -> list[dict[str, Any]]:
    """Cases that share one closed loop, sorted by road seed."""
    from ride_sim.core import engine

    scn = cases[0].scenario
    rows = [_base_row(c) for c in cases]
    try:
        system = build_system(scn)
    except ConfigError as exc:  # a combination the per-axis check could not see
        return [{**r, "status": "error", "message": one_line(exc)} for r in rows]
    settle = settle_of(scn)
    for r in rows:
        r["spectral_radius"] = system.spectral_radius
        r["settle_s"] = settle
    if system.spectral_radius is not None and not system.spectral_radius < 1.0:
        return [{**r, "status": "unstable",
                 "message": f"closed-loop spectral radius {system.spectral_radius:.6f} >= 1"} for r in rows]
    t = engine.time_vector(scn.duration_s, scn.rate_hz)
    seeds = [c.scenario.road_seed for c in cases]
    t0 = time.thread_time()  # CPU time of this thread: the split is not inflated by a busy host
    road = build_road(scn)
    # one call for the group: realisation i of sample_batch(seed0) is the road with seed seed0 + i
    seed0 = min(seeds)
    z, vz = engine.batch_road_inputs(road, t, system.model.contacts, max(seeds) - seed0 + 1, seed0, scn.rate_hz)
    generated = _Generated(road, z, vz, seed0)
    road_s = time.thread_time() - t0
    outputs: list[np.ndarray | None] = [None] * len(cases)
    engines = ["per_step"] * len(cases)
    t1 = time.thread_time()
    if not scn.nonlinear and system.linear_controller:
        contiguous = seeds == list(range(seed0, seed0 + len(seeds)))
        runs = [(seed0, len(seeds), 0)] if contiguous else [(s, 1, i) for i, s in enumerate(seeds)]
        for s, n, first in runs:
            try:
                batch = engine.simulate_batch(system.model, generated, n, seed=s, duration_s=scn.duration_s,
                                              rate_hz=scn.rate_hz, controller=system.controller,
                                              actuator_delay_steps=scn.actuator_delay_steps,
                                              outputs=system.outputs, chunk=4)
            except ConfigError:  # reached a force limit: not linear, per step below
                continue
            for j in range(n):
                y = batch.outputs[j]
                if _within_limits(system, y, scn.rate_hz):
                    outputs[first + j] = y
                    engines[first + j] = "batch"
    cols = [system.model.output_index(n) for n in system.outputs]
    for i, case in enumerate(cases):
        if outputs[i] is not None:
            continue
        generated.index = case.scenario.road_seed - seed0
        result = engine.simulate(system.model, generated, system.controller, duration_s=scn.duration_s,
                                 rate_hz=scn.rate_hz, actuator_delay_steps=scn.actuator_delay_steps,
                                 tyre_lift_off=scn.tyre_lift_off, bump_stops=scn.bump_stops)
        outputs[i] = result.outputs[:, cols]
    loop_s = time.thread_time() - t1
    t2 = time.thread_time()
    finite = []
    for i, r in enumerate(rows):
        r["engine"] = engines[i]
        if np.all(np.isfinite(outputs[i])):
            finite.append(i)
        else:
            r.update(status="non_finite", message="the run turned non-finite (diverged)")
    for start in range(0, len(finite), METRIC_BLOCK):
        block = finite[start:start + METRIC_BLOCK]
        for i, m in zip(block, metrics_rows(system, [outputs[i] for i in block], scn.rate_hz, settle)):
            rows[i].update(m)
            rows[i]["status"] = "ok"
    metrics_s = time.thread_time() - t2
    n = len(cases)
    for r in rows:
        r.update(road_s=road_s / n, loop_s=loop_s / n, metrics_s=metrics_s / n)
    return rows


def warm_up() -> float:
    """Import and first-call everything a chunk needs (a worker's start-up, not its first task's
    time); returns the seconds it took. Run on every worker before the first task."""
    t0 = time.perf_counter()
    _limit_threads()
    from ride_sim.core import engine
    from ride_sim.analysis.metrics import segment_report
    from ride_sim.core.controller import PassiveController
    from ride_sim.core.model import load_model

    model = load_model("quarter_car_2dof")
    road = build_road(Scenario("quarter_car_2dof", (), "iso8608_C", 1, None, "passive", (), 0.05, 1000.0, 1,
                               False, False))
    batch = engine.simulate_batch(model, road, 2, seed=1, duration_s=0.05, rate_hz=1000.0,
                                  controller=PassiveController(), outputs=["body.z.acc"])
    segment_report({"body": batch.outputs[0, :, 0]}, 1000.0)
    return time.perf_counter() - t0


def run_chunk(cases: Sequence[Case]) -> list[dict[str, Any]]:
    """Rows (dicts, see the module docstring) for ``cases``, in the order given.

    Never raises for a case: anything that goes wrong in one group of cases is that group's
    ``status`` ``error`` with the one-line ``message``.
    """
    _limit_threads()
    groups: dict[Any, list[Case]] = {}
    for c in cases:
        groups.setdefault(c.scenario.system_key, []).append(c)
    rows: dict[int, dict[str, Any]] = {}
    for members in groups.values():
        members.sort(key=lambda c: c.scenario.road_seed)
        try:
            group_rows = _run_group(members)
        except Exception as exc:  # noqa: BLE001 - recorded per case, the sweep carries on
            group_rows = [{**_base_row(c), "status": "error", "message": f"{type(exc).__name__}: {one_line(exc)}"}
                          for c in members]
        rows.update({r["case_id"]: r for r in group_rows})
    return [rows[c.case_id] for c in cases]


def run_chunk_encoded(cases: Sequence[Case], schema: Any, digest: str) -> EncodedPart:
    """:func:`run_chunk`'s rows as an encoded Parquet part (what a Dask task returns)."""
    return encode_part(run_chunk(cases), schema, digest)
