"""Everything ``ride-sim analyse`` says about a recorded run, computed from its bag alone.

:func:`analyse_bag` reads a bag chunk by chunk (:func:`~ride_sim.analysis.rundata.stream_run`)
and :func:`analyse_run` takes a :class:`~ride_sim.analysis.rundata.RunData` already in memory;
both feed the same :class:`RunAnalyser` (streaming metrics, :mod:`ride_sim.analysis.stream`) and
give a :class:`RunAnalysis`, so the memory an analysis needs does not grow with the bag.
:func:`run_tables` and :func:`comparison_tables` lay one or several of them out as
:class:`~ride_sim.analysis.report_tables.Table` s. What each metric is (segments and their ISO
2631-1 weightings, settling time, overshoot, travel, tyre loads, actuator power) is defined in
:data:`DEFINITIONS`, printed with the tables; docs/ANALYSIS.md has the same for users.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.analysis import metrics as mt
from ride_sim.analysis import report_transfer as rt
from ride_sim.analysis.report_tables import Table, percent_decrease
from ride_sim.analysis.rundata import (
    CHUNK_MESSAGES,
    RunChunk,
    RunData,
    RunInfo,
    StampsOutOfOrder,
    load_run,
    stream_run,
)
from ride_sim.analysis.stream import TRACE_BUCKETS, Moments, SegmentStream, Trace, WelchStream

SETTLE_REL_BAND = mt.SETTLING_REL_BAND
SETTLE_FLOOR = mt.SETTLING_FLOOR_M_S2
ROTATIONS = ("pitch", "roll", "yaw")

DEFINITIONS = [
    (
        "Segments: vertical acceleration <body>.z.acc in m/s^2; rotational rows (pitch, roll) in "
        "rad/s^2. "
        "ISO 2631-1 weighting Wk vertical, Wd horizontal, We rotational. a_w, VDV (m/s^1.75), MTVV "
        "(1 s "
        "linear running r.m.s., maximum) and crest factor (peak |a_w| / a_w) are of the weighted "
        "signal; "
        "peak |a| and RMS a of the raw signal. Comfort: ISO 2631-1 Annex C label of a_w "
        "(translational only). "
        "The weightings are defined for the seated person; on the wheel and body they are for "
        "comparison only."
    ),
    (
        "Settling time: from the start of the excitation (first sample with a non-zero road "
        "input) until |a| "
        f"stays inside the band max({100 * SETTLE_REL_BAND:g} % of peak |a|, {SETTLE_FLOOR:g} "
        "m/s^2 or rad/s^2) "
        "for good (last crossing, linear interpolation); 'not settled' if the record ends outside "
        "the band."
    ),
    (
        "Maximum overshoot: max |a(t) - a_final| with a_final = 0 (static equilibrium, where every "
        "run starts "
        "and ends): the seed's 'maximum overshoot', equal to the peak |a|."
    ),
    (
        "Travel: link deflection from static (upper minus lower end, extension positive), m. "
        "Tyres: load ratio = "
        "dynamic force / static load; total force = static load * (1 + ratio); lift-off event = a "
        "run of "
        "consecutive samples with total force <= 0."
    ),
    (
        "Actuators: applied force (after limits), N; P = F * stroke rate, W, positive when the "
        "actuator does "
        "work on the vehicle. 'mean P' is the NET mean (negative = absorbed); 'mean P+' is the "
        "mean of the "
        "positive part max(P, 0), the power a non-regenerative actuator must supply."
    ),
]


def weighting_for(coord: str) -> str:
    """The ISO 2631-1 weighting of an axis: Wk for z, Wd for x and y, We for rotations."""
    if coord == "z":
        return "Wk"
    if coord in ("x", "y"):
        return "Wd"
    return "We"


@dataclass
class RunAnalysis:
    """What ``ride-sim analyse`` computed for one run (the rows of its tables).

    Attributes:
        run: the run read back (a RunData, every signal in memory, when made by analyse_run).
        label: the run's label in the tables.
        model: the run's model.
        excitation_start_s: the first sample with a non-zero road input, s.
        segments: one dict of metrics per body segment
        (:func:`ride_sim.analysis.metrics.segment_report`).
        links: one dict per link (travel).
        tyres: one dict per tyre (load ratio, lift-off).
        actuators: one dict per actuator (force, power).
        angular: one dict per rotation (velocity).
        summary: the plant's summary diagnostic.
        faults: the run's faults, as the run reported them.
        problems: what the bag itself shows went wrong.
        warnings: validity warnings (:mod:`ride_sim.analysis.validity`: a linear tyre in tension).
    """

    run: RunInfo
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
    #: validity warnings (:mod:`ride_sim.analysis.validity`: a linear tyre in tension)
    warnings: list[str] = field(default_factory=list)
    #: for the figures: signal name -> (t, y) decimated (:class:`~ride_sim.analysis.stream.Trace`)
    traces: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: for the figures: segment key -> (f, PSD) of its acceleration
    psds: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def fs(self) -> float:
        """The run's sample rate, Hz."""
        return self.run.rate_hz

    @property
    def samples(self) -> int:
        """The number of steps read."""
        return self.run.samples

    @property
    def t_s(self) -> np.ndarray:
        """Every stamp (only for a run analysed in memory: :func:`analyse_run`)."""
        return self.run.t_s

    @property
    def document(self) -> dict:
        """The run's configuration document (from the bag)."""
        return self.run.document

    @property
    def road_spec(self) -> dict:
        """The road's description ({} when the bag has none)."""
        return self.run.document.get("road_spec") or {}

    @property
    def controller_spec(self) -> dict:
        """The controller's description ({} when the bag has none)."""
        return self.run.document.get("controller_spec") or {}

    def segment(self, key: str) -> dict | None:
        """The metrics of segment ``key`` (e.g. ``body.z``), or None."""
        for s in self.segments:
            if s["key"] == key:
                return s
        return None


def excitation_start(run: RunData) -> float:
    """Time of the first sample with a non-zero road input (z or dz/dt at any contact)."""
    t = run.t_s
    first = t.size
    for name, values in run.signals.items():
        if _is_road_input(name):
            nz = np.flatnonzero(values != 0.0)
            if nz.size:
                first = min(first, int(nz[0]))
    return float(t[first]) if first < t.size else float(t[0])


def _is_road_input(name: str) -> bool:
    return name.startswith("road.") and name.endswith((".z", ".vz"))


class _Tyre:
    def __init__(self, static_n: float):
        self.static = static_n
        self.ratio = Moments()
        self.min_total = math.inf
        self.lifted = 0
        self.events = 0
        self.was_lifted = False

    def add(self, ratio: np.ndarray) -> None:
        self.ratio.add(ratio)
        total = self.static * (1.0 + ratio)
        self.min_total = min(self.min_total, float(total.min()))
        lifted = total <= 0.0
        self.lifted += int(np.count_nonzero(lifted))
        m = lifted.astype(np.int8)
        self.events += int(m[0] and not self.was_lifted) + int(np.count_nonzero(np.diff(m) == 1))
        self.was_lifted = bool(lifted[-1])


class _Actuator:
    def __init__(self, limit_n: float):
        self.limit = limit_n
        self.force = Moments()
        self.at_limit = 0
        self.p_sum = 0.0
        self.p_pos_sum = 0.0
        self.p_peak = 0.0

    def add(self, f: np.ndarray, v: np.ndarray | None) -> None:
        self.force.add(f)
        self.at_limit += int(np.count_nonzero(np.abs(f) >= self.limit * (1 - 1e-9)))
        if v is not None:
            p = f * v
            self.p_sum += float(np.sum(p))
            self.p_pos_sum += float(np.sum(np.maximum(p, 0.0)))
            self.p_peak = max(self.p_peak, float(np.max(np.abs(p))))


class RunAnalyser:
    """Every metric of :data:`DEFINITIONS`, fed chunk by chunk (``add``), then :meth:`result`.

    What it holds does not grow with the record (see :mod:`ride_sim.analysis.stream`), except
    for a sine-sweep run, whose measured transmissibility needs the whole-record spectra of the
    lead road elevation and the response segments (kept, 8 bytes per sample each), and for
    weightings that use the FFT method (below 500 Hz).
    """

    def __init__(self, info: RunInfo, model, *, trace_buckets: int = TRACE_BUCKETS):
        self.info = info
        self.model = model
        self.fs = info.rate_hz
        self.bucket = max(1, math.ceil(max(info.samples, 1) / trace_buckets))
        self.names: set[str] | None = None
        self.n = 0
        self.first_t: float | None = None
        self.excitation_t: float | None = None
        self.segments: dict[str, SegmentStream] = {}
        self.moments: dict[str, Moments] = {}
        self.tyres: dict[str, _Tyre] = {}
        self.tensions: dict[str, mt.TyreTension] = {}
        self.actuators: dict[str, _Actuator] = {}
        self.traces: dict[str, Trace] = {}
        self.welch: dict[str, WelchStream] = {}
        self.kept: dict[str, list[np.ndarray]] = {}

    def _setup(self, names: set[str]) -> None:
        model = self.model
        self.names = names
        for body in model.bodies:
            for coord in body.coordinates:
                key = f"{body.name}.{coord}"
                if f"{key}.acc" in names:
                    self.segments[key] = SegmentStream(
                        self.fs,
                        weighting_for(coord),
                        rel_band=SETTLE_REL_BAND,
                        abs_floor=SETTLE_FLOOR,
                    )
                    self.traces[f"{key}.acc"] = Trace(self.bucket)
                    self.welch[key] = WelchStream(self.fs)
                if coord in ROTATIONS:
                    for q in ("pos", "vel"):
                        if f"{key}.{q}" in names:
                            self.moments[f"{key}.{q}"] = Moments()
                    if f"{key}.vel" in names:
                        self.traces[f"{key}.vel"] = Trace(self.bucket)
        for link in model.links:
            if link.kind in ("suspension", "seat") and f"{link.name}.deflection" in names:
                self.moments[f"{link.name}.deflection"] = Moments()
            if link.kind == "tyre" and f"{link.name}.load_ratio" in names:
                self.tyres[link.name] = _Tyre(model.static_tyre_load_n(link.name))
                self.tensions[link.name] = mt.TyreTension(
                    link.name, model.static_tyre_load_n(link.name), self.fs
                )
        for act in model.actuators:
            if f"actuator.{act.name}.force" in names:
                self.actuators[act.name] = _Actuator(float(act.force_limit_n))
        for c in model.contacts:
            if f"road.{c.name}.z" in names:
                self.traces[f"road.{c.name}.z"] = Trace(self.bucket)
        if rt.is_sweep(self.info):
            lead = max(model.contacts, key=lambda c: c.x_m).name
            for name in [f"road.{lead}.z"] + [f"{b}.z.acc" for b in rt.response_segments(model)]:
                if name in names:
                    self.kept[name] = []

    def add(self, chunk: RunChunk) -> None:
        """Take the next :class:`~ride_sim.analysis.rundata.RunChunk` (step order)."""
        t, sig = chunk.t_s, chunk.signals
        if not t.size:
            return
        if self.names is None:
            self._setup(set(sig))
            self.first_t = float(t[0])
        if self.excitation_t is None:
            first = t.size
            for name, values in sig.items():
                if _is_road_input(name):
                    nz = np.flatnonzero(values != 0.0)
                    if nz.size:
                        first = min(first, int(nz[0]))
            if first < t.size:
                self.excitation_t = float(t[first])
        self.n += t.size
        for key, seg in self.segments.items():
            x = sig[f"{key}.acc"]
            seg.add(t, x)
            self.welch[key].add(x)
        for name, mom in self.moments.items():
            mom.add(sig[name])
        for name, tyre in self.tyres.items():
            tyre.add(sig[f"{name}.load_ratio"])
            self.tensions[name].add(sig[f"{name}.load_ratio"])
        for name, act in self.actuators.items():
            act.add(sig[f"actuator.{name}.force"], sig.get(f"actuator.{name}.stroke_rate"))
        for name, trace in self.traces.items():
            trace.add(t, sig[name])
        for name, parts in self.kept.items():
            parts.append(np.array(sig[name]))

    def result(self, run: RunInfo, label: str | None = None) -> RunAnalysis:
        """The analysis; ``run``: the final :class:`RunInfo` (or the RunData analysed)."""
        if self.n < 2:
            raise ConfigError(
                f"only {self.n} sample(s) could be read: nothing to analyse"
                + (f" ({'; '.join(run.problems)})" if run.problems else ""),
                source=str(run.bag),
            )
        if self.kept and not isinstance(run, RunData):
            run.signals.update({name: np.concatenate(parts) for name, parts in self.kept.items()})
        model = self.model
        fs = self.fs
        start = self.excitation_t if self.excitation_t is not None else self.first_t
        out = RunAnalysis(run, label or run.label, model, start, problems=list(run.problems))
        missing: list[str] = []
        names = self.names or set()

        def have(name: str) -> bool:
            if name not in names:
                missing.append(name)
                return False
            return True

        for body in model.bodies:
            for coord in body.coordinates:
                key = f"{body.name}.{coord}"
                if not have(f"{key}.acc"):
                    continue
                label_ = body.label if coord == "z" else f"{body.label} {coord}"
                seg = self.segments[key]
                seg.finish()
                out.segments.append(_segment_metrics(key, label_, coord, seg, fs, start))
                if coord in ROTATIONS:
                    angle = self.moments.get(f"{key}.pos") if have(f"{key}.pos") else None
                    rate = self.moments.get(f"{key}.vel") if have(f"{key}.vel") else None
                    s = out.segments[-1]
                    out.angular.append(
                        {
                            "key": key,
                            "label": label_,
                            "angle_peak": angle.peak if angle else None,
                            "angle_rms": angle.rms if angle else None,
                            "rate_peak": rate.peak if rate else None,
                            "rate_rms": rate.rms if rate else None,
                            "acc_peak": s["peak"],
                            "acc_rms": s["rms"],
                            "acc_we": s["a_w"],
                        }
                    )
        for link in model.links:
            if link.kind in ("suspension", "seat"):
                if not have(f"{link.name}.deflection"):
                    continue
                d = self.moments[f"{link.name}.deflection"]
                out.links.append(
                    {
                        "key": link.name,
                        "kind": link.kind,
                        "peak": d.peak,
                        "rms": d.rms,
                        "max_extension": max(d.max, 0.0),
                        "max_compression": max(-d.min, 0.0),
                    }
                )
            if link.kind == "tyre":
                if not have(f"{link.name}.load_ratio"):
                    continue
                ty = self.tyres[link.name]
                tension = self.tensions[link.name]
                out.tyres.append(
                    {
                        "key": link.name,
                        "static_n": ty.static,
                        "ratio_rms": ty.ratio.rms,
                        "ratio_peak": ty.ratio.peak,
                        "min_total_n": ty.min_total,
                        "liftoff_events": ty.events,
                        "liftoff_s": float(ty.lifted / fs),
                        "tension_s": tension.seconds,
                        "tension_percent": tension.percent,
                    }
                )
                if not (run.document.get("run") or {}).get("tyre_lift_off") and tension.warning():
                    out.warnings.append(tension.warning())
        active = set(run.document.get("actuators") or ())
        for act in model.actuators:
            acc = self.actuators.get(act.name)
            if acc is None or (act.name not in active and not acc.force.any_nonzero):
                continue  # not driven in this run
            if f"actuator.{act.name}.stroke_rate" not in names:
                missing.append(f"actuator.{act.name}.stroke_rate")
                continue
            n = acc.force.n
            out.actuators.append(
                {
                    "key": act.name,
                    "peak": acc.force.peak,
                    "rms": acc.force.rms,
                    "limit_n": acc.limit,
                    "at_limit_s": float(acc.at_limit / fs),
                    "p_mean": acc.p_sum / n,
                    "p_pos_mean": acc.p_pos_sum / n,
                    "p_peak": acc.p_peak,
                }
            )
        out.summary = dict(run.summary)
        out.faults = list(out.summary.get("faults") or [])
        if not out.faults:
            out.faults = [
                f"{d['message']}@{d['values'].get('step', '?')}: {d['values'].get('detail', '')}"
                for d in run.diagnostics
                if d.get("name") == "ride_sim/plant"
            ]
        if not out.summary:
            out.problems.append(
                "no run summary on the diagnostics topic (the run did not finish, or the bag is "
                "cut)"
            )
        elif active and int(out.summary.get("failsafe_steps") or 0) > 0:
            out.problems.append(
                f"the controller did not act in {out.summary['failsafe_steps']} of "
                f"{out.summary.get('steps')} steps (watchdog fail-safe: zero force)"
            )
        if missing:
            out.problems.append(f"signals missing from the bag: {', '.join(missing)}")
        out.traces = {name: trace.points() for name, trace in self.traces.items()}
        out.psds = {key: psd for key, w in self.welch.items() if (psd := w.psd()) is not None}
        return out


def _segment_metrics(
    key: str, label: str, coord: str, seg: SegmentStream, fs: float, start_s: float
) -> dict:
    a_w, peak_w, dose, max_tv = seg.a_w, seg.w_peak, seg.vdv, seg.mtvv
    duration = seg.raw.n / fs
    with np.errstate(invalid="ignore", divide="ignore"):
        crest = float(np.divide(peak_w, a_w))
        r_mtvv = float(np.divide(max_tv, a_w))
        r_vdv = float(np.divide(dose, a_w * duration**0.25))
    rotational = coord in ROTATIONS
    return {
        "key": key,
        "label": label,
        "coord": coord,
        "unit": "rad/s^2" if rotational else "m/s^2",
        "weighting": seg.weighting,
        "peak": seg.raw.peak,
        "rms": seg.raw.rms,
        "a_w": a_w,
        "vdv": dose,
        "mtvv": max_tv,
        "crest": crest,
        "mtvv_ratio": r_mtvv,
        "vdv_ratio": r_vdv,
        "advised": bool(mt.additional_methods_advised(r_mtvv, r_vdv))
        or crest > mt.CREST_FACTOR_LIMIT,
        "comfort": None if rotational else mt.comfort_reaction(a_w),
        "settling_s": seg.settling.value(start_s),
        "overshoot": seg.raw.peak,  # max |a - 0| (DEFINITIONS)
    }


def analyse_run(run: RunData, label: str | None = None) -> RunAnalysis:
    """Every metric of :data:`DEFINITIONS` for one run held in memory."""
    if run.t_s.size < 2:
        raise ConfigError(
            f"only {run.t_s.size} sample(s) could be read: nothing to analyse"
            + (f" ({'; '.join(run.problems)})" if run.problems else ""),
            source=str(run.bag),
        )
    analyser = RunAnalyser(run, run.model())
    for k in range(0, run.t_s.size, CHUNK_MESSAGES):
        window = slice(k, k + CHUNK_MESSAGES)
        analyser.add(
            RunChunk(run.t_s[window], {name: v[window] for name, v in run.signals.items()})
        )
    return analyser.result(run, label)


def analyse_bag(
    bag,
    label: str | None = None,
    *,
    chunk_steps: int = CHUNK_MESSAGES,
    trace_buckets: int = TRACE_BUCKETS,
    salvage: bool = True,
) -> RunAnalysis:
    """Every metric of :data:`DEFINITIONS` for one bag, read ``chunk_steps`` steps at a time.

    A bag whose state or outputs stamps go back in bag order (which no ride_sim recorder writes)
    is read whole instead (:func:`analyse_run` of :func:`load_run`).

    Args:
        bag: the bag folder.
        label: the run's label (default: its controller's name).
        chunk_steps: steps per chunk, about.
        trace_buckets: the plotted time histories have at most ``2 * trace_buckets`` points.
        salvage: read a damaged bag as far as it is sound.

    Returns:
        The run's analysis.
    """
    try:
        info, analyser = stream_run(
            bag,
            lambda info: RunAnalyser(info, info.model(), trace_buckets=trace_buckets),
            chunk_steps=chunk_steps,
            salvage=salvage,
        )
    except StampsOutOfOrder:
        return analyse_run(load_run(bag, salvage=salvage), label)
    return analyser.result(info, label)


# ----------------------------------------------------------------------------------------------
# tables


def unique_labels(runs: Sequence[RunInfo]) -> list[str]:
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
    """The runs table: one row per run (model, road, controller, length, rate, mode)."""
    t = Table(
        "runs",
        "Runs",
        [
            "run",
            "bag",
            "model",
            "road",
            "controller",
            "samples",
            "duration s",
            "rate Hz",
            "mode",
            "excitation starts s",
            "problems",
        ],
    )
    for a in analyses:
        doc = a.document
        run = doc.get("run", {})
        t.add(
            a.label,
            str(a.run.bag),
            str(doc.get("model_name")),
            str(doc.get("road_description") or run.get("road")),
            f"{doc.get('controller_name')} ({_controller_text(a)})",
            int(a.samples),
            float(a.samples / a.fs),
            float(a.fs),
            str(run.get("mode")),
            a.excitation_start_s,
            "; ".join(a.problems) if a.problems else "none",
        )
    return t


def run_tables(analyses: Sequence[RunAnalysis]) -> list[Table]:
    """The per-run tables (one row per run and segment / link / tyre / actuator)."""
    seg = Table(
        "segments",
        "Body segments",
        [
            "run",
            "segment",
            "unit",
            "weighting",
            "peak |a|",
            "RMS a",
            "a_w",
            "VDV m/s^1.75",
            "MTVV",
            "crest factor",
            "comfort (Annex C)",
            "settling time s",
            "max overshoot",
        ],
        inf_text="not settled",
    )
    seg.notes = [
        (
            f"Weighted metrics per the Definitions; settling band max({100 * SETTLE_REL_BAND:g} % "
            "of peak |a|, "
            f"{SETTLE_FLOOR:g}) from the excitation start; max overshoot = peak |a - 0|."
        )
    ]
    if any(
        (a.road_spec.get("type") or "") in ("iso8608", "measured", "sine", "sine_sweep")
        for a in analyses
    ):
        seg.notes.append(
            "Settling time and overshoot are transient measures: on a random road, a sine or a "
            "sweep "
            "the excitation lasts the whole record, so 'not settled' is expected there."
        )
    advised = []
    for a in analyses:
        for s in a.segments:
            seg.add(
                a.label,
                s["label"],
                s["unit"],
                s["weighting"],
                s["peak"],
                s["rms"],
                s["a_w"],
                s["vdv"],
                s["mtvv"],
                s["crest"],
                s["comfort"],
                s["settling_s"],
                s["overshoot"],
            )
            if s["advised"]:
                advised.append(f"{a.label} {s['label']}")
    if advised:
        seg.notes.append(
            "ISO 2631-1 advises additional methods (crest factor > 9, MTVV/a_w > 1.5 or "
            "VDV/(a_w T^1/4) > 1.75) for: " + ", ".join(advised)
        )
    links = Table(
        "travel",
        "Suspension and seat travel",
        [
            "run",
            "link",
            "kind",
            "peak |travel| m",
            "RMS travel m",
            "max extension m",
            "max compression m",
        ],
    )
    tyres = Table(
        "tyres",
        "Tyres",
        [
            "run",
            "tyre",
            "static load N",
            "RMS load ratio",
            "peak |load ratio|",
            "min total force N",
            "lift-off events",
            "lift-off time s",
        ],
    )
    acts = Table(
        "actuators",
        "Actuators",
        [
            "run",
            "actuator",
            "peak |F| N",
            "RMS F N",
            "force limit N",
            "time at limit s",
            "mean P (net) W",
            "mean P+ W",
            "peak |P| W",
        ],
    )
    ang = Table(
        "angular",
        "Pitch and roll",
        [
            "run",
            "axis",
            "peak |angle| rad",
            "RMS angle rad",
            "peak |rate| rad/s",
            "RMS rate rad/s",
            "peak |acc| rad/s^2",
            "RMS acc rad/s^2",
            "We a_w rad/s^2",
        ],
    )
    tyres.notes = ["Lift-off: total tyre force = static load * (1 + load ratio) <= 0."]
    if any(not a.document.get("run", {}).get("tyre_lift_off") for a in analyses):
        tyres.notes.append(
            "Runs without the tyre_lift_off option keep the tyre linear (it can pull on the road): "
            "a lift-off event there marks where a real tyre would have left the road."
        )
    acts.notes = [
        "mean P = net mean of F * stroke rate; mean P+ = mean of its positive part (see "
        "Definitions)."
    ]
    for a in analyses:
        for x in a.links:
            links.add(
                a.label,
                x["key"],
                x["kind"],
                x["peak"],
                x["rms"],
                x["max_extension"],
                x["max_compression"],
            )
        for x in a.tyres:
            tyres.add(
                a.label,
                x["key"],
                x["static_n"],
                x["ratio_rms"],
                x["ratio_peak"],
                x["min_total_n"],
                x["liftoff_events"],
                x["liftoff_s"],
            )
        for x in a.actuators:
            acts.add(
                a.label,
                x["key"],
                x["peak"],
                x["rms"],
                x["limit_n"],
                x["at_limit_s"],
                x["p_mean"],
                x["p_pos_mean"],
                x["p_peak"],
            )
        for x in a.angular:
            ang.add(
                a.label,
                x["label"],
                x["angle_peak"],
                x["angle_rms"],
                x["rate_peak"],
                x["rate_rms"],
                x["acc_peak"],
                x["acc_rms"],
                x["acc_we"],
            )
    passive = [a.label for a in analyses if not a.actuators]
    if passive:
        acts.notes.append(f"no actuator driven in: {', '.join(passive)}")
    tables = [seg, links, tyres, acts]
    if ang.rows:
        tables.append(ang)
    tables.append(diagnostics_table(analyses))
    return tables


def diagnostics_table(analyses: Sequence[RunAnalysis]) -> Table:
    """The plant's summary diagnostics, one row per run and item."""
    t = Table("diagnostics", "Run diagnostics (plant summary)", ["run", "item", "value"])
    keys = [
        ("mode", "mode"),
        ("steps", "steps"),
        ("n_steps", "steps planned"),
        ("wall_s", "wall time s"),
        ("first_answer_wait_s", "wait for the first answer s"),
        ("stepping_s", "stepping time s"),
        ("steps_per_s", "steps per s (stepping)"),
        ("commands_received", "commands received"),
        ("commands_used", "commands used"),
        ("commands_rejected", "commands rejected"),
        ("commands_late", "commands late"),
        ("failsafe_steps", "fail-safe (passive) steps"),
        ("road_held_steps", "road samples held"),
        ("actuator_limited_samples", "actuator limited samples"),
        ("deadline_misses", "deadline misses"),
        ("deadline_miss_fraction", "deadline miss fraction"),
        ("commands_not_in_time", "commands not in time"),
        ("latency_ms_p50", "latency p50 ms"),
        ("latency_ms_p99", "latency p99 ms"),
        ("latency_ms_max", "latency max ms"),
        ("error", "error"),
    ]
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
        t.add(
            a.label,
            "faults",
            "; ".join(a.faults[:5]) + (" ..." if len(a.faults) > 5 else "") if a.faults else "none",
        )
        for p in a.problems:
            t.add(a.label, "problem", p)
    return t


def _comparison(
    name: str,
    title: str,
    analyses: Sequence[RunAnalysis],
    rows: Sequence[tuple[str, Callable]],
    with_percent: bool = True,
    first: str = "segment",
) -> Table:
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

    note = (
        f"Reference (without): {analyses[0].label}. % decrease = 100 * (without - with) / without "
        "(negative: the run is worse)."
    )
    tables = []
    for metric, title in (
        ("peak", "peak |a| (m/s^2; rad/s^2 for rotations) - the seed's Tables 4-6 quantity"),
        ("rms", "RMS a"),
        ("a_w", "ISO 2631-1 weighted RMS a_w (Wk; We for rotations)"),
        ("vdv", "VDV (m/s^1.75)"),
        ("mtvv", "MTVV"),
        ("settling_s", "settling time (s)"),
    ):
        t = _comparison(
            f"compare_{metric}",
            f"Comparison: {title}",
            analyses,
            [(lab, seg_value(key, metric)) for key, lab in keys],
        )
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
        rows += [
            (f"{k} peak |travel| m", by_key("links", k, "peak")),
            (f"{k} RMS travel m", by_key("links", k, "rms")),
        ]
    for k in all_keys("tyres"):
        rows += [
            (f"{k} RMS load ratio", by_key("tyres", k, "ratio_rms")),
            (f"{k} lift-off events", by_key("tyres", k, "liftoff_events")),
        ]
    for k in all_keys("angular"):
        lab = next(x["label"] for a in analyses for x in a.angular if x["key"] == k)
        rows += [
            (f"{lab} peak |angle| rad", by_key("angular", k, "angle_peak")),
            (f"{lab} peak |rate| rad/s", by_key("angular", k, "rate_peak")),
            (f"{lab} RMS rate rad/s", by_key("angular", k, "rate_rms")),
            (f"{lab} We a_w rad/s^2", by_key("angular", k, "acc_we")),
        ]
    t = _comparison(
        "compare_vehicle", "Comparison: travel, tyres, pitch/roll", analyses, rows, first="quantity"
    )
    t.notes = [note]
    tables.append(t)
    rows = []
    for k in all_keys("actuators"):
        rows += [
            (f"{k} RMS F N", by_key("actuators", k, "rms")),
            (f"{k} peak |F| N", by_key("actuators", k, "peak")),
            (f"{k} mean P (net) W", by_key("actuators", k, "p_mean")),
            (f"{k} mean P+ W", by_key("actuators", k, "p_pos_mean")),
        ]
    if rows:
        t = _comparison(
            "compare_actuators",
            "Comparison: actuator effort",
            analyses,
            rows,
            with_percent=False,
            first="quantity",
        )
        t.notes = [DEFINITIONS[4], "n/a: the actuator is not driven in that run."]
        tables.append(t)
    roads = {a.document.get("road_description") for a in analyses}
    models = {a.document.get("model_name") for a in analyses}
    if len(roads) > 1 or len(models) > 1:
        tables[0].notes.append(
            "WARNING: the runs differ in model or road, so the comparison is not like for like: "
            + "; ".join(
                f"{a.label}: {a.document.get('model_name')} on {a.document.get('road_description')}"
                for a in analyses
            )
        )
    return tables


def all_tables(analyses: Sequence[RunAnalysis]) -> list[Table]:
    """The overview, the comparison tables and the per-run tables, in report order."""
    return [overview_table(analyses)] + comparison_tables(analyses) + run_tables(analyses)


def fmt(value: float | None, digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits; "n/a" for None and NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}"
