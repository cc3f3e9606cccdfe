"""Everything ``ride-sim analyse`` says about a recorded run, computed from its bag alone.

:func:`analyse_run` turns a :class:`~ride_sim.analysis.rundata.RunData` into a
:class:`RunAnalysis`; :func:`run_tables` and :func:`comparison_tables` lay one or several of
them out as :class:`~ride_sim.analysis.report_tables.Table` s. Definitions (printed with the
tables, see :data:`DEFINITIONS`):

- segments: every body's vertical acceleration ``<body>.z.acc`` (m/s^2), and for a rigid body its
  pitch / roll acceleration (rad/s^2). ISO 2631-1 weighting Wk on vertical, Wd on horizontal
  (x, y) and We on rotational axes. a_w, VDV (m/s^1.75), MTVV (1 s linear running r.m.s.) and the
  crest factor are of the weighted signal; peak and r.m.s. of the raw one. The Annex C comfort
  label is of a_w (translational axes only). ISO 2631-1 defines the weightings for the seated
  person; on the wheel and vehicle body they are given for comparison only.
- settling time: from the start of the excitation (the first sample with a non-zero road input)
  to the last instant |a| exceeds the band max(2 % of peak |a|, 1e-3 m/s^2 or rad/s^2), found by
  linear interpolation; "not settled" when the last sample is still outside the band.
- maximum overshoot: max |a(t) - a_final| with a_final = 0, the static equilibrium every run
  starts from and returns to: the seed's "maximum overshoot", equal to the peak |a|.
- suspension / seat travel: the link deflection (upper minus lower end, extension positive) from
  static, m.
- tyres: dynamic load ratio = dynamic tyre force / static load; total tyre force = static load *
  (1 + ratio); a lift-off event is a maximal run of consecutive samples with total force <= 0.
- actuators: the force the plant applied (after limits), N; power P = F * stroke rate (W), positive
  when the actuator does work on the vehicle; "mean P" is the net mean over the record (negative:
  the actuator absorbed energy), "mean P+" the mean of max(P, 0), what an actuator that cannot
  regenerate has to supply.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from . import metrics as mt
from .iso2631 import weight
from .report_tables import Table, percent_decrease
from .rundata import RunData

SETTLE_REL_BAND = mt.SETTLING_REL_BAND
SETTLE_FLOOR = mt.SETTLING_FLOOR_M_S2
ROTATIONS = ("pitch", "roll", "yaw")

DEFINITIONS = [
    ("Segments: vertical acceleration <body>.z.acc in m/s^2; rotational rows (pitch, roll) in rad/s^2. "
    "ISO 2631-1 weighting Wk vertical, Wd horizontal, We rotational. a_w, VDV (m/s^1.75), MTVV (1 s "
    "linear running r.m.s., maximum) and crest factor (peak |a_w| / a_w) are of the weighted signal; "
    "peak |a| and RMS a of the raw signal. Comfort: ISO 2631-1 Annex C label of a_w (translational only). "
    "The weightings are defined for the seated person; on the wheel and body they are for comparison only."),
    (f"Settling time: from the start of the excitation (first sample with a non-zero road input) until |a| "
    f"stays inside the band max({100 * SETTLE_REL_BAND:g} % of peak |a|, {SETTLE_FLOOR:g} m/s^2 or rad/s^2) "
    "for good (last crossing, linear interpolation); 'not settled' if the record ends outside the band."),
    ("Maximum overshoot: max |a(t) - a_final| with a_final = 0 (static equilibrium, where every run starts "
    "and ends): the seed's 'maximum overshoot', equal to the peak |a|."),
    ("Travel: link deflection from static (upper minus lower end, extension positive), m. Tyres: load ratio = "
    "dynamic force / static load; total force = static load * (1 + ratio); lift-off event = a run of "
    "consecutive samples with total force <= 0."),
    ("Actuators: applied force (after limits), N; P = F * stroke rate, W, positive when the actuator does "
    "work on the vehicle. 'mean P' is the NET mean (negative = absorbed); 'mean P+' is the mean of the "
    "positive part max(P, 0), the power a non-regenerative actuator must supply."),
]


def weighting_for(coord: str) -> str:
    if coord == "z":
        return "Wk"
    if coord in ("x", "y"):
        return "Wd"
    return "We"


@dataclass
class RunAnalysis:
    run: RunData
    label: str
    model: Any
    excitation_start_s: float
    segments: list[dict] = field(default_factory=list)
    links: list[dict] = field(default_factory=list)
    tyres: list[dict] = field(default_factory=list)
    actuators: list[dict] = field(default_factory=list)
    angular: list[dict] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    faults: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def fs(self) -> float:
        return self.run.rate_hz

    @property
    def t_s(self) -> np.ndarray:
        return self.run.t_s

    @property
    def document(self) -> dict:
        return self.run.document

    @property
    def road_spec(self) -> dict:
        return self.run.document.get("road_spec") or {}

    @property
    def controller_spec(self) -> dict:
        return self.run.document.get("controller_spec") or {}

    def segment(self, key: str) -> dict | None:
        for s in self.segments:
            if s["key"] == key:
                return s
        return None


def excitation_start(run: RunData) -> float:
    """Time of the first sample with a non-zero road input (z or dz/dt at any contact)."""
    t = run.t_s
    first = t.size
    for name, values in run.signals.items():
        if name.startswith("road.") and name.endswith((".z", ".vz")):
            nz = np.flatnonzero(values != 0.0)
            if nz.size:
                first = min(first, int(nz[0]))
    return float(t[first]) if first < t.size else float(t[0])


def _segment_metrics(key: str, label: str, coord: str, x: np.ndarray, t: np.ndarray, fs: float,
                     start_s: float) -> dict:
    w = weighting_for(coord)
    aw = weight(x, fs, w)
    a_w = float(mt.rms(aw))
    peak_w = float(mt.peak_abs(aw))
    dose = float(mt.vdv(aw, fs, weighting=None))
    max_tv = float(mt.mtvv(aw, fs, weighting=None))
    duration = x.size / fs
    with np.errstate(invalid="ignore", divide="ignore"):
        crest = float(np.divide(peak_w, a_w))
        r_mtvv = float(np.divide(max_tv, a_w))
        r_vdv = float(np.divide(dose, a_w * duration ** 0.25))
    rotational = coord in ROTATIONS
    return {
        "key": key, "label": label, "coord": coord, "unit": "rad/s^2" if rotational else "m/s^2",
        "weighting": w, "peak": float(mt.peak_abs(x)), "rms": float(mt.rms(x)), "a_w": a_w, "vdv": dose,
        "mtvv": max_tv, "crest": crest, "mtvv_ratio": r_mtvv, "vdv_ratio": r_vdv,
        "advised": bool(mt.additional_methods_advised(r_mtvv, r_vdv)) or crest > mt.CREST_FACTOR_LIMIT,
        "comfort": None if rotational else mt.comfort_reaction(a_w),
        "settling_s": float(mt.settling_time(t, x, rel_band=SETTLE_REL_BAND, abs_floor=SETTLE_FLOOR,
                                             t_start_s=start_s)) if np.max(np.abs(x)) > 0 else 0.0,
        "overshoot": float(mt.max_overshoot(x)),
    }


def _runs(mask: np.ndarray) -> int:
    """Number of maximal runs of True."""
    if not mask.size:
        return 0
    m = mask.astype(np.int8)
    return int(m[0]) + int(np.count_nonzero(np.diff(m) == 1))


def analyse_run(run: RunData, label: str | None = None) -> RunAnalysis:
    """Every metric of the module docstring for one run."""
    t = run.t_s
    if t.size < 2:
        raise ConfigError(f"only {t.size} sample(s) could be read: nothing to analyse"
                          + (f" ({'; '.join(run.problems)})" if run.problems else ""), source=str(run.bag))
    model = run.model()
    fs = run.rate_hz
    start = excitation_start(run)
    out = RunAnalysis(run, label or run.label, model, start, problems=list(run.problems))
    missing: list[str] = []

    def get(name: str) -> np.ndarray | None:
        values = run.signals.get(name)
        if values is None:
            missing.append(name)
        return values

    for body in model.bodies:
        for coord in body.coordinates:
            x = get(f"{body.name}.{coord}.acc")
            if x is None:
                continue
            label_ = body.label if coord == "z" else f"{body.label} {coord}"
            out.segments.append(_segment_metrics(f"{body.name}.{coord}", label_, coord, x, t, fs, start))
            if coord in ROTATIONS:
                angle, rate = get(f"{body.name}.{coord}.pos"), get(f"{body.name}.{coord}.vel")
                seg = out.segments[-1]
                out.angular.append({
                    "key": f"{body.name}.{coord}", "label": label_,
                    "angle_peak": float(mt.peak_abs(angle)) if angle is not None else None,
                    "angle_rms": float(mt.rms(angle)) if angle is not None else None,
                    "rate_peak": float(mt.peak_abs(rate)) if rate is not None else None,
                    "rate_rms": float(mt.rms(rate)) if rate is not None else None,
                    "acc_peak": seg["peak"], "acc_rms": seg["rms"], "acc_we": seg["a_w"],
                })
    for link in model.links:
        if link.kind in ("suspension", "seat"):
            d = get(f"{link.name}.deflection")
            if d is None:
                continue
            out.links.append({"key": link.name, "kind": link.kind, "peak": float(mt.peak_abs(d)),
                              "rms": float(mt.rms(d)), "max_extension": float(max(d.max(), 0.0)),
                              "max_compression": float(max(-d.min(), 0.0))})
        if link.kind == "tyre":
            ratio = get(f"{link.name}.load_ratio")
            if ratio is None:
                continue
            static = model.static_tyre_load_n(link.name)
            total = static * (1.0 + ratio)
            lifted = total <= 0.0
            out.tyres.append({"key": link.name, "static_n": static, "ratio_rms": float(mt.rms(ratio)),
                              "ratio_peak": float(mt.peak_abs(ratio)), "min_total_n": float(total.min()),
                              "liftoff_events": _runs(lifted), "liftoff_s": float(np.count_nonzero(lifted) / fs)})
    active = set(run.document.get("actuators") or ())
    for act in model.actuators:
        f = run.signals.get(f"actuator.{act.name}.force")
        v = run.signals.get(f"actuator.{act.name}.stroke_rate")
        if f is None or (act.name not in active and not np.any(f)):
            continue  # not driven in this run
        if v is None:
            missing.append(f"actuator.{act.name}.stroke_rate")
            continue
        p = f * v
        limit = act.force_limit_n
        out.actuators.append({"key": act.name, "peak": float(mt.peak_abs(f)), "rms": float(mt.rms(f)),
                              "limit_n": float(limit), "at_limit_s": float(np.count_nonzero(np.abs(f) >= limit * (1 - 1e-9)) / fs),
                              "p_mean": float(np.mean(p)), "p_pos_mean": float(np.mean(np.maximum(p, 0.0))),
                              "p_peak": float(mt.peak_abs(p))})
    out.summary = dict(run.summary)
    out.faults = list(out.summary.get("faults") or [])
    if not out.faults:
        out.faults = [f"{d['message']}@{d['values'].get('step', '?')}: {d['values'].get('detail', '')}"
                      for d in run.diagnostics if d.get("name") == "ride_sim/plant"]
    if not out.summary:
        out.problems.append("no run summary on the diagnostics topic (the run did not finish, or the bag is cut)")
    elif active and int(out.summary.get("failsafe_steps") or 0) > 0:
        out.problems.append(f"the controller did not act in {out.summary['failsafe_steps']} of "
                            f"{out.summary.get('steps')} steps (watchdog fail-safe: zero force)")
    if missing:
        out.problems.append(f"signals missing from the bag: {', '.join(missing)}")
    return out


# ----------------------------------------------------------------------------------------------
# tables


def unique_labels(runs: Sequence[RunData]) -> list[str]:
    """The controller name of each run; the bag folder name added where two would read the same."""
    labels = [r.label for r in runs]
    out = []
    for r, lab in zip(runs, labels):
        out.append(f"{lab} ({r.bag.name})" if labels.count(lab) > 1 else lab)
    return out


def _controller_text(a: RunAnalysis) -> str:
    spec = a.controller_spec
    if not spec or spec.get("type") == "passive":
        return "passive"
    return str(spec.get("type"))


def overview_table(analyses: Sequence[RunAnalysis]) -> Table:
    t = Table("runs", "Runs", ["run", "bag", "model", "road", "controller", "samples", "duration s", "rate Hz",
                               "mode", "excitation starts s", "problems"])
    for a in analyses:
        doc = a.document
        run = doc.get("run", {})
        t.add(a.label, str(a.run.bag), str(doc.get("model_name")), str(doc.get("road_description") or run.get("road")),
              f"{doc.get('controller_name')} ({_controller_text(a)})", int(a.t_s.size),
              float(a.t_s.size / a.fs), float(a.fs), str(run.get("mode")), a.excitation_start_s,
              "; ".join(a.problems) if a.problems else "none")
    return t


def run_tables(analyses: Sequence[RunAnalysis]) -> list[Table]:
    """The per-run tables (one row per run and segment / link / tyre / actuator)."""
    seg = Table("segments", "Body segments", ["run", "segment", "unit", "weighting", "peak |a|", "RMS a", "a_w",
                                              "VDV m/s^1.75", "MTVV", "crest factor", "comfort (Annex C)",
                                              "settling time s", "max overshoot"], inf_text="not settled")
    seg.notes = [(f"Weighted metrics per the Definitions; settling band max({100 * SETTLE_REL_BAND:g} % of peak |a|, "
                 f"{SETTLE_FLOOR:g}) from the excitation start; max overshoot = peak |a - 0|.")]
    if any((a.road_spec.get("type") or "") in ("iso8608", "measured", "sine", "sine_sweep") for a in analyses):
        seg.notes.append("Settling time and overshoot are transient measures: on a random road, a sine or a sweep "
                         "the excitation lasts the whole record, so 'not settled' is expected there.")
    advised = []
    for a in analyses:
        for s in a.segments:
            seg.add(a.label, s["label"], s["unit"], s["weighting"], s["peak"], s["rms"], s["a_w"], s["vdv"],
                    s["mtvv"], s["crest"], s["comfort"], s["settling_s"], s["overshoot"])
            if s["advised"]:
                advised.append(f"{a.label} {s['label']}")
    if advised:
        seg.notes.append("ISO 2631-1 advises additional methods (crest factor > 9, MTVV/a_w > 1.5 or "
                         "VDV/(a_w T^1/4) > 1.75) for: " + ", ".join(advised))
    links = Table("travel", "Suspension and seat travel", ["run", "link", "kind", "peak |travel| m", "RMS travel m",
                                                           "max extension m", "max compression m"])
    tyres = Table("tyres", "Tyres", ["run", "tyre", "static load N", "RMS load ratio", "peak |load ratio|",
                                     "min total force N", "lift-off events", "lift-off time s"])
    acts = Table("actuators", "Actuators", ["run", "actuator", "peak |F| N", "RMS F N", "force limit N",
                                            "time at limit s", "mean P (net) W", "mean P+ W", "peak |P| W"])
    ang = Table("angular", "Pitch and roll", ["run", "axis", "peak |angle| rad", "RMS angle rad", "peak |rate| rad/s",
                                              "RMS rate rad/s", "peak |acc| rad/s^2", "RMS acc rad/s^2",
                                              "We a_w rad/s^2"])
    tyres.notes = ["Lift-off: total tyre force = static load * (1 + load ratio) <= 0."]
    if any(not a.document.get("run", {}).get("tyre_lift_off") for a in analyses):
        tyres.notes.append("Runs without the tyre_lift_off option keep the tyre linear (it can pull on the road): "
                           "a lift-off event there marks where a real tyre would have left the road.")
    acts.notes = ["mean P = net mean of F * stroke rate; mean P+ = mean of its positive part (see Definitions)."]
    for a in analyses:
        for x in a.links:
            links.add(a.label, x["key"], x["kind"], x["peak"], x["rms"], x["max_extension"], x["max_compression"])
        for x in a.tyres:
            tyres.add(a.label, x["key"], x["static_n"], x["ratio_rms"], x["ratio_peak"], x["min_total_n"],
                      x["liftoff_events"], x["liftoff_s"])
        for x in a.actuators:
            acts.add(a.label, x["key"], x["peak"], x["rms"], x["limit_n"], x["at_limit_s"], x["p_mean"],
                     x["p_pos_mean"], x["p_peak"])
        for x in a.angular:
            ang.add(a.label, x["label"], x["angle_peak"], x["angle_rms"], x["rate_peak"], x["rate_rms"],
                    x["acc_peak"], x["acc_rms"], x["acc_we"])
    passive = [a.label for a in analyses if not a.actuators]
    if passive:
        acts.notes.append(f"no actuator driven in: {', '.join(passive)}")
    tables = [seg, links, tyres, acts]
    if ang.rows:
        tables.append(ang)
    tables.append(diagnostics_table(analyses))
    return tables


def diagnostics_table(analyses: Sequence[RunAnalysis]) -> Table:
    t = Table("diagnostics", "Run diagnostics (plant summary)", ["run", "item", "value"])
    keys = [("mode", "mode"), ("steps", "steps"), ("n_steps", "steps planned"), ("wall_s", "wall time s"),
            ("steps_per_s", "steps per s"), ("commands_received", "commands received"),
            ("commands_used", "commands used"), ("commands_rejected", "commands rejected"),
            ("commands_late", "commands late"), ("failsafe_steps", "fail-safe (passive) steps"),
            ("road_held_steps", "road samples held"), ("actuator_limited_samples", "actuator limited samples"),
            ("deadline_misses", "deadline misses"), ("deadline_miss_fraction", "deadline miss fraction"),
            ("commands_not_in_time", "commands not in time"), ("latency_ms_p50", "latency p50 ms"),
            ("latency_ms_p99", "latency p99 ms"), ("latency_ms_max", "latency max ms"),
            ("error", "error")]
    for a in analyses:
        s = a.summary
        if not s:
            t.add(a.label, "summary", "none in the bag (run not finished or bag cut)")
        for key, text in keys:
            if key in s and s[key] is not None:
                v = s[key]
                t.add(a.label, text, float(v) if isinstance(v, float) else v)
        trips = sum(1 for f in a.faults if str(f).startswith("watchdog_tripped"))
        t.add(a.label, "watchdog trips", trips)
        t.add(a.label, "faults", "; ".join(a.faults[:5]) + (" ..." if len(a.faults) > 5 else "") if a.faults else "none")
        for p in a.problems:
            t.add(a.label, "problem", p)
    return t


def _comparison(name: str, title: str, analyses: Sequence[RunAnalysis], rows: Sequence[tuple[str, Callable]],
                with_percent: bool = True, first: str = "segment") -> Table:
    base = analyses[0]
    cols = [first, f"{base.label} (without)"]
    for a in analyses[1:]:
        cols.append(f"{a.label} (with)")
        if with_percent:
            cols.append(f"% decrease {a.label}")
    t = Table(name, title, cols, inf_text="not settled")
    for label, fn in rows:
        values = [fn(a) for a in analyses]
        if all(v is None for v in values):
            continue
        cells: list[Any] = [label, values[0]]
        for v in values[1:]:
            cells.append(v)
            if with_percent:
                cells.append(percent_decrease(values[0], v))
        t.add(*cells)
    return t


def comparison_tables(analyses: Sequence[RunAnalysis]) -> list[Table]:
    """Side by side, the seed's Tables 4-6 layout: segment | without | with | % decrease.

    The first run is the reference ("without"); % decrease = 100 (without - with) / without.
    """
    if len(analyses) < 2:
        return []
    keys: list[tuple[str, str]] = []
    for a in analyses:
        for s in a.segments:
            if (s["key"], s["label"]) not in keys:
                keys.append((s["key"], s["label"]))

    def seg_value(key: str, metric: str):
        return lambda a: (a.segment(key) or {}).get(metric)

    note = (f"Reference (without): {analyses[0].label}. % decrease = 100 * (without - with) / without "
            "(negative: the run is worse).")
    tables = []
    for metric, title in (("peak", "peak |a| (m/s^2; rad/s^2 for rotations) - the seed's Tables 4-6 quantity"),
                          ("rms", "RMS a"), ("a_w", "ISO 2631-1 weighted RMS a_w (Wk; We for rotations)"),
                          ("vdv", "VDV (m/s^1.75)"), ("mtvv", "MTVV"), ("settling_s", "settling time (s)")):
        t = _comparison(f"compare_{metric}", f"Comparison: {title}", analyses,
                        [(lab, seg_value(key, metric)) for key, lab in keys])
        t.notes = [note]
        tables.append(t)

    def by_key(attr: str, key: str, metric: str):
        def fn(a):
            for x in getattr(a, attr):
                if x["key"] == key:
                    return x[metric]
            return None
        return fn

    def all_keys(attr: str) -> list[str]:
        out: list[str] = []
        for a in analyses:
            for x in getattr(a, attr):
                if x["key"] not in out:
                    out.append(x["key"])
        return out

    rows = []
    for k in all_keys("links"):
        rows += [(f"{k} peak |travel| m", by_key("links", k, "peak")), (f"{k} RMS travel m", by_key("links", k, "rms"))]
    for k in all_keys("tyres"):
        rows += [(f"{k} RMS load ratio", by_key("tyres", k, "ratio_rms")),
                 (f"{k} lift-off events", by_key("tyres", k, "liftoff_events"))]
    for k in all_keys("angular"):
        lab = next(x["label"] for a in analyses for x in a.angular if x["key"] == k)
        rows += [(f"{lab} peak |angle| rad", by_key("angular", k, "angle_peak")),
                 (f"{lab} peak |rate| rad/s", by_key("angular", k, "rate_peak")),
                 (f"{lab} RMS rate rad/s", by_key("angular", k, "rate_rms")),
                 (f"{lab} We a_w rad/s^2", by_key("angular", k, "acc_we"))]
    t = _comparison("compare_vehicle", "Comparison: travel, tyres, pitch/roll", analyses, rows, first="quantity")
    t.notes = [note]
    tables.append(t)
    rows = []
    for k in all_keys("actuators"):
        rows += [(f"{k} RMS F N", by_key("actuators", k, "rms")), (f"{k} peak |F| N", by_key("actuators", k, "peak")),
                 (f"{k} mean P (net) W", by_key("actuators", k, "p_mean")),
                 (f"{k} mean P+ W", by_key("actuators", k, "p_pos_mean"))]
    if rows:
        t = _comparison("compare_actuators", "Comparison: actuator effort", analyses, rows, with_percent=False,
                        first="quantity")
        t.notes = [DEFINITIONS[4], "n/a: the actuator is not driven in that run."]
        tables.append(t)
    roads = {a.document.get("road_description") for a in analyses}
    models = {a.document.get("model_name") for a in analyses}
    if len(roads) > 1 or len(models) > 1:
        tables[0].notes.append("WARNING: the runs differ in model or road, so the comparison is not like for like: "
                               + "; ".join(f"{a.label}: {a.document.get('model_name')} on {a.document.get('road_description')}"
                                           for a in analyses))
    return tables


def all_tables(analyses: Sequence[RunAnalysis]) -> list[Table]:
    return [overview_table(analyses)] + comparison_tables(analyses) + run_tables(analyses)


def fmt(value: float | None, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}"
