"""The seed paper's Tables 4-6 and how our runs are compared with them (no runs here).

The seed (M.V.V.K. Sandhya Nagamani, S. Srinivasa Rao, S. Adinarayana, "Minimization of Human Body
Responses Due to Automobile Vibrations in Quarter Car and Half Car Models Using PID Controller";
cited in CITATION.cff, its text is not part of the repository) reports three experiments in its
Tables 4-6: the quarter car on a sinusoidal irregularity, the quarter car on a random road, and the
half car on the sinusoidal irregularity, each passive and "with PID". This module holds the seed's
numbers, the assumptions read from the specifications stored in bags, the side-by-side tables and
the disagreements; :mod:`ride_sim.app.experiments` runs the experiments through the co-simulation
and writes the report. Nothing is adjusted to match the seed.
"""

from __future__ import annotations

import math
import string
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
import yaml

from ride_sim.analysis.report_tables import Table, percent_decrease

# how the report names the seed: the paper itself (CITATION.cff), not where a copy of its text is
# kept
SEED_SOURCE = (
    "Sandhya Nagamani, Srinivasa Rao, Adinarayana, \"Minimization of Human Body Responses Due to "
    "Automobile Vibrations in Quarter Car and Half Car Models Using PID Controller\""
)

# The seed's Tables 4-6 (rows: component as printed, our segment key, without PID, with PID, "%
# Decrease" as printed) and its PID gains (P, I, D per model), as data:
# ride_sim/data/seed_tables.yaml.
_DATA = yaml.safe_load((resources.files("ride_sim") / "data" / "seed_tables.yaml").read_text())
# Quarter Car, Sinusoidal input
SEED_TABLE_4 = [tuple(r) for r in _DATA["tables"]["table_4"]["rows"]]
SEED_TABLE_5 = [tuple(r) for r in _DATA["tables"]["table_5"]["rows"]]  # Quarter Car, Random input
SEED_TABLE_6 = [tuple(r) for r in _DATA["tables"]["table_6"]["rows"]]  # Half Car, Sinusoidal input
# section IV.B
SEED_GAINS = {model: tuple(gains) for model, gains in _DATA["pid_gains"]["models"].items()}


@dataclass
class Experiment:
    """One experiment of the seed paper that ``ride-sim report seed`` reproduces.

    Attributes:
        key: its short name.
        table: the seed's table it reproduces.
        title: its heading.
        model: the model's name.
        road: the road's name.
        duration_s: the run's length, s.
        seed_rows: the seed's rows of that table.
    """

    key: str
    table: str
    title: str
    model: str
    road: str
    duration_s: float
    seed_rows: list


# ----------------------------------------------------------------------------------------------
# assumptions read from the bags


def _point_text(p: Any, parameters: dict | None = None) -> str:
    if isinstance(p, str):
        return p
    if isinstance(p, dict):

        def value(v: Any) -> Any:  # "${name}" refers to a model parameter
            if isinstance(v, str) and v.startswith("${") and v.endswith("}"):
                return (parameters or {}).get(v[2:-1], v)
            return v

        off = ", ".join(
            f"{k[0]}={value(v):g} m"
            for k, v in p.items()
            if k in ("x_m", "y_m") and isinstance(value(v), (int, float)) and value(v)
        )
        return f"{p.get('body')}" + (f" at {off}" if off else "")
    return str(p)


def _actuator_location(doc: dict, name: str) -> str:
    spec = doc.get("model_spec", {}) or {}
    act = (spec.get("actuators") or {}).get(name, {})
    if not act:
        return name
    params = spec.get("parameters") or {}
    return (
        f"'{name}' between {_point_text(act.get('lower'), params)} (lower) and "
        f"{_point_text(act.get('upper'), params)} (upper)"
    )


def controller_assumptions(doc: dict) -> list[str]:
    """What the report states about a run's controller, from its bag's document."""
    spec = doc.get("controller_spec") or {}
    name = doc.get("controller_name")
    kind = spec.get("type", "passive")
    if kind == "passive":
        return [f"{name}: no actuator force (passive springs and dampers only)."]
    lines = []
    if kind == "pid":
        for loop, s in (spec.get("loops") or {}).items():
            g = s.get("gains", {})
            acts = s.get("actuators", {})
            where = "; ".join(
                _actuator_location(doc, a) + (f" x {w:g}" if w != 1.0 else "")
                for a, w in acts.items()
            )
            lines.append(
                f"{name} loop '{loop}': measured output {s.get('measure')} (reference "
                f"{s.get('reference', 0):g}), "
                f"gains P = {g.get('p'):g}, I = {g.get('i'):g}, D = {g.get('d'):g} (N per SI unit "
                "of the "
                f"measurement, e = R - Y), derivative filter {s.get('derivative_filter_s')} s, "
                f"{s.get('integral')} integral, derivative on {s.get('derivative_on')}; force on "
                f"actuator {where}."
            )
    elif kind in ("skyhook", "groundhook"):
        for act, s in (spec.get("actuators") or {}).items():
            lines.append(
                f"{name}: F = -{s.get('damping_n_s_m'):g} N s/m x ({s.get('measure')}) on actuator "
                f"{_actuator_location(doc, act)}."
            )
    elif kind == "lqr":
        acts = "; ".join(_actuator_location(doc, a) for a in spec.get("actuators", []))
        lines.append(
            f"{name}: discrete LQR designed with {spec.get('design_delay_steps')} sample(s) of "
            "actuator "
            f"delay, weights {spec.get('weights')}, force weight {spec.get('force_weight'):g} "
            "N^-2; "
            f"full state measured; actuators {acts}."
        )
    else:
        lines.append(f"{name}: {spec}")
    return lines


def road_assumptions(doc: dict) -> list[str]:
    """What the report states about a run's road (and what is assumed), from its bag."""
    spec = doc.get("road_spec") or {}
    lines = [f"Road as stored in the bag: {doc.get('road_description')}."]
    if spec.get("type") == "half_sine_bump":
        V, l, A = float(spec["speed_m_s"]), float(spec["length_m"]), float(spec["amplitude_m"])
        omega = math.pi * V / l
        lines.append(
            f"Seed's sinusoidal irregularity s = A sin(pi V t / l), 0 <= t <= l/V: amplitude A = "
            f"{1000 * A:g} mm [assumption, the seed's value is unreadable], length l = {l:g} m, "
            "speed V = "
            f"{V:g} m/s [assumption] so omega = pi V / l = {omega:.2f} rad/s "
            f"({omega / (2 * math.pi):.2f} Hz), "
            f"the seed's 62.83 rad/s; the bump starts {float(spec.get('start_m', 0)):g} m ahead of "
            "the lead "
            f"wheel ({float(spec.get('start_m', 0)) / V:g} s); side: {spec.get('side')}."
        )
    elif spec.get("type") == "iso8608":
        lines.append(
            f"Random road: ISO 8608 class {spec.get('class')} (Gd(n0) = {spec.get('gd_n0_m3'):g} "
            "m^3 at "
            f"n0 = 0.1 cycles/m, w = {spec.get('waviness'):g}, one-sided n form), band "
            f"{spec.get('band_cycles_m')} cycles/m, generator {spec.get('generator')} (the seed's "
            "sum of "
            f"sines), {spec.get('harmonics')} harmonics, seed {spec.get('seed')}, speed "
            f"{spec.get('speed_m_s'):g} m/s [assumption: the seed states neither class nor speed]."
        )
    return lines


def model_assumptions(doc: dict) -> list[str]:
    """What the report states about a run's model (and what is assumed), from its bag."""
    ms = doc.get("model_spec") or {}
    lines = [f"Model {doc.get('model_name')}: {ms.get('description', '')}."]
    params = ms.get("parameters") or {}
    if "seat_x_m" in params:
        lines.append(
            f"Seat at x = {params['seat_x_m']:g} m from the body CG (negative = behind) "
            "[assumption, not in "
            "the seed]."
        )
    return lines


# ----------------------------------------------------------------------------------------------
# the model's predictions used to explain the random-road disagreement


def iso_class_prediction(
    model, speed_m_s: float, segments: Sequence[str], road_spec: dict | None = None
) -> Table:
    """RMS and Wk a_w of segments on each ISO 8608 class (class mean), passive transfer function."""
    from ride_road.iso8608 import CLASS_NAMES, DEFAULT_BAND_CYCLES_M, class_gd_n0

    from ride_sim.core.iso2631 import analog_response
    from ride_sim.analysis.report_transfer import model_transmissibility

    n_lo, n_hi = DEFAULT_BAND_CYCLES_M
    f = np.geomspace(n_lo * speed_m_s, n_hi * speed_m_s, 4000)
    tr = model_transmissibility(
        model, f, road_spec=road_spec or {"side": "both"}, speed_m_s=speed_m_s
    )
    w2 = (2 * np.pi * f) ** 2
    wk2 = np.abs(analog_response("Wk", f)) ** 2
    n0 = 0.1
    cols = ["ISO 8608 class", "Gd(n0) m^3"]
    for s in segments:
        cols += [f"{s} RMS a m/s^2", f"{s} a_w m/s^2"]
    t = Table(
        "iso_class_prediction",
        f"Passive transfer-function prediction on every ISO 8608 class at "
        f"{speed_m_s:g} m/s (class geometric mean, w = 2, {n_lo}-{n_hi} cycles/m)",
        cols,
    )
    for name in CLASS_NAMES:
        gd0 = class_gd_n0(name)
        gz = gd0 * (f / (n0 * speed_m_s)) ** -2.0 / speed_m_s  # displacement PSD in time, m^2/Hz
        row: list[Any] = [name, gd0]
        for s in segments:
            # |a/a_road|^2 |w^2|^2 Gz = acceleration PSD
            acc2 = np.abs(tr.road[s]) ** 2 * w2 * w2 * gz
            row += [
                float(np.sqrt(np.trapezoid(acc2, f))),
                float(np.sqrt(np.trapezoid(acc2 * wk2, f))),
            ]
        t.add(*row)
    t.notes.append(
        "sigma_a^2 = integral |H_a(f)|^2 Gd(n0) (f / (n0 V))^-2 / V df over f = n V in the ISO "
        "band, with "
        "H_a the road-displacement-to-acceleration transfer function of the passive model; a_w "
        "adds "
        "|Wk(f)|^2. Peaks of a Gaussian record are typically 3-4 x RMS."
    )
    return t


# ----------------------------------------------------------------------------------------------
# the report


def _fmt(v: float | None, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}g}"


def seed_comparison_table(
    exp: Experiment, analyses: dict, quantity: str = "peak", *, seed_values: bool = True
) -> Table:
    """The seed's table next to ours.

    ``seed_values``: component | seed without | seed with | seed % (printed, recomputed) | ours
    passive | ours pid_seed | ours % | ours % of the other controllers. Without: component | seed %
    (printed) | ours passive | then value and % for every controller (for a quantity the seed does
    not give).
    """
    ctrl = [c for c in analyses if c != "passive"]
    what = {"peak": "peak |a|", "rms": "RMS a", "a_w": "Wk a_w (We for pitch)"}[quantity]
    if seed_values:
        cols = [
            "component",
            "seed: without PID",
            "seed: with PID",
            "seed: % decrease (printed)",
            "seed: % decrease (recomputed)",
            "ours: passive",
            "ours: pid_seed",
            "ours: % decrease pid_seed",
        ]
        cols += [f"ours: % decrease {c}" for c in ctrl if c != "pid_seed"]
        title = f"{exp.table}: {exp.title} - {what}, seed vs ours"
    else:
        cols = ["component", "seed: % decrease (printed)", "ours: passive"]
        for c in ctrl:
            cols += [f"ours: {c}", f"ours: % decrease {c}"]
        title = f"{exp.table}: {exp.title} - ours, {what} (the seed gives no such values)"
    t = Table(f"seed_{exp.key}_{quantity}", title, cols)

    def value(c: str, key: str):
        a = analyses.get(c)
        s = a.segment(key) if a is not None else None
        return s[quantity] if s else None

    for comp, key, without, with_, printed in exp.seed_rows:
        p0 = value("passive", key)
        if seed_values:
            p1 = value("pid_seed", key)
            row = [
                comp,
                without,
                with_,
                printed,
                percent_decrease(without, with_),
                p0,
                p1,
                percent_decrease(p0, p1),
            ]
            row += [percent_decrease(p0, value(c, key)) for c in ctrl if c != "pid_seed"]
        else:
            row = [comp, printed, p0]
            for c in ctrl:
                row += [value(c, key), percent_decrease(p0, value(c, key))]
        t.add(*row)
    if seed_values:
        t.notes.append(
            f"Seed values: {exp.table} of the seed, copied as printed ({SEED_SOURCE}); m/s^2 "
            "(Pitch: unit "
            "not stated; ours is the body pitch acceleration in rad/s^2)."
        )
    t.notes.append(
        f"Ours: {what} of the recorded acceleration over the whole run (m/s^2; pitch rad/s^2). "
        "% decrease = 100 (passive - controller) / passive, from the bags."
    )
    if quantity == "peak":
        t.notes.append(
            "The seed's quantity is the 'maximum overshoot' / peak of each acceleration response."
        )
    bad = [
        f"{c} (printed {p:g} %, its own numbers give {percent_decrease(a, b):.2f} %)"
        for c, _, a, b, p in exp.seed_rows
        if abs(percent_decrease(a, b) - p) > 0.5
    ]
    if bad and seed_values:
        t.notes.append(
            "The seed's printed % decrease does not follow from its own values for: "
            + "; ".join(bad)
        )
    if "passive" not in analyses:
        t.notes.append("No passive run: no % decrease.")
    missing = [c for c in ("pid_seed",) if c not in analyses]
    if missing:
        t.notes.append(f"Not run: {', '.join(missing)}.")
    return t


def _spread(values: Sequence[float]) -> float:
    v = [x for x in values if x is not None and x > 0]
    return max(v) / min(v) if v else math.nan


def _actuator_peak(results: dict, exp: str, ctrl: str) -> list[float]:
    a = results.get(exp, {}).get(ctrl)
    return [x["peak"] for x in a.actuators] if a is not None else []


def _tyre_peak(results: dict, exp: str, ctrl: str) -> list[float]:
    """Peak |dynamic tyre force| per tyre, N (static load x peak |load ratio|)."""
    a = results.get(exp, {}).get(ctrl)
    return [x["static_n"] * x["ratio_peak"] for x in a.tyres] if a is not None else []


# The text of each disagreement, a template per disagreement: ride_sim/data/seed_disagreements.yaml.
DISAGREEMENT_TEMPLATES: dict[str, dict] = yaml.safe_load(
    (resources.files("ride_sim") / "data" / "seed_disagreements.yaml").read_text()
)
ACTUATOR_LIMIT_N = 3000.0  # the "3 kN actuator limit" the PID-effect disagreement compares with


def disagreement_numbers(
    results: dict, iso_table: Table | None, random_road: str
) -> list[tuple[str, dict]]:
    """The numbers behind each disagreement with the seed that applies, in report order.

    Each entry is (template name in seed_disagreements.yaml, numbers). A disagreement whose data are
    missing is left out; a number is left out of its dict when the data it needs are missing
    (the template part naming it is then not written). List fields hold one dict per row.
    """
    out: list[tuple[str, dict]] = []

    def seg(exp: str, ctrl: str, key: str, q: str = "peak"):
        a = results.get(exp, {}).get(ctrl)
        s = a.segment(key) if a is not None else None
        return s[q] if s else None

    if "quarter_sine" in results:
        rows = SEED_TABLE_4
        seed_with = [r[3] for r in rows]
        seed_without = [r[2] for r in rows]
        ours = [seg("quarter_sine", "pid_seed", r[1]) for r in rows]
        ours_p = [seg("quarter_sine", "passive", r[1]) for r in rows]
        n: dict[str, Any] = dict(
            seed_with_min=min(seed_with),
            seed_with_max=max(seed_with),
            seed_with_spread=_spread(seed_with),
            seed_without_min=min(seed_without),
            seed_without_max=max(seed_without),
            seed_without_spread=_spread(seed_without),
        )
        if all(v is not None for v in ours):
            n.update(
                ours_min=min(ours),
                ours_max=max(ours),
                ours_spread=_spread(ours),
                passive_min=min(ours_p),
                passive_max=max(ours_p),
            )
        out.append(("table_4_with_pid", n))
        changes = [
            percent_decrease(p, q) for p, q in zip(ours_p, ours) if p is not None and q is not None
        ]
        if changes:
            P, I, D = SEED_GAINS["quarter_car"]
            n = dict(
                claimed_min_pct=min(r[4] for r in rows),
                claimed_max_pct=max(r[4] for r in rows),
                P=P,
                I=I,
                D=D,
                ours_min_pct=min(changes),
                ours_max_pct=max(changes),
                ours_wheel_pct=changes[0],
            )
            force = _actuator_peak(results, "quarter_sine", "pid_seed")
            tyre = _tyre_peak(results, "quarter_sine", "passive")
            if force and tyre:
                n.update(
                    tyre_force_n=tyre[0],
                    actuator_force_n=force[0],
                    actuator_share_pct=100 * force[0] / tyre[0],
                    limit_share_pct=100 * ACTUATOR_LIMIT_N / tyre[0],
                )
            out.append(("pid_effect_size", n))
        pel, tor = (
            seg("quarter_sine", "passive", "pelvis.z"),
            seg("quarter_sine", "passive", "torso.z"),
        )
        body, seat = (
            seg("quarter_sine", "passive", "body.z"),
            seg("quarter_sine", "passive", "seat.z"),
        )
        if pel and tor and body and seat:
            # the seed's Table 1: torso on pelvis by 6.8e6 N/m, torso mass 21.8 kg
            out.append(
                (
                    "table_4_passive_column",
                    dict(
                        torso_on_pelvis_hz=math.sqrt(6.8e6 / 21.8) / (2 * math.pi),
                        torso_pelvis=tor / pel,
                        seat_body=seat / body,
                    ),
                )
            )
        wheel = seg("quarter_sine", "passive", "wheel.z")
        if wheel and body:
            out.append(
                (
                    "sine_amplitude",
                    dict(
                        wheel=wheel,
                        body=body,
                        seat=seat,
                        head=seg("quarter_sine", "passive", "head.z"),
                    ),
                )
            )
    if "quarter_random" in results:
        n = {}
        body_p = seg("quarter_random", "passive", "body.z")
        if body_p is not None:
            n.update(
                random_road=random_road,
                body_peak=body_p,
                body_rms=seg("quarter_random", "passive", "body.z", "rms"),
                head_rms=seg("quarter_random", "passive", "head.z", "rms"),
            )
        if iso_table is not None and iso_table.rows:
            class_a_body = iso_table.rows[0][iso_table.columns.index("body RMS a m/s^2")]
            n.update(class_a_body_rms=class_a_body, class_a_over_seed=class_a_body / 6.85e-3)
        wheel_row, body_row = SEED_TABLE_5[0], SEED_TABLE_5[1]
        n.update(
            wheel_printed_pct=wheel_row[4],
            wheel_values_pct=percent_decrease(wheel_row[2], wheel_row[3]),
            body_printed_pct=body_row[4],
            body_values_pct=percent_decrease(body_row[2], body_row[3]),
        )
        out.append(("table_5_magnitudes", n))
        decreases = [
            dict(
                component=r[0],
                decrease_pct=percent_decrease(
                    seg("quarter_random", "passive", r[1]), seg("quarter_random", "pid_seed", r[1])
                ),
            )
            for r in SEED_TABLE_5
        ]
        if all(d["decrease_pct"] is not None for d in decreases):
            out.append(("table_5_decrease", dict(decreases=decreases)))
    if "half_sine" in results:
        fw_p, fw_c = (
            seg("half_sine", "passive", "front_axle.z"),
            seg("half_sine", "pid_seed", "front_axle.z"),
        )
        rw_p, rw_c = (
            seg("half_sine", "passive", "rear_axle.z"),
            seg("half_sine", "pid_seed", "rear_axle.z"),
        )
        if None not in (fw_p, fw_c, rw_p, rw_c):
            n = dict(
                front_passive=fw_p,
                front_pid=fw_c,
                front_decrease_pct=percent_decrease(fw_p, fw_c),
                rear_passive=rw_p,
                rear_pid=rw_c,
                rear_decrease_pct=percent_decrease(rw_p, rw_c),
            )
            force = _actuator_peak(results, "half_sine", "pid_seed")
            tyre = _tyre_peak(results, "half_sine", "passive")
            if force and tyre:
                n.update(
                    front_tyre_force_n=tyre[0],
                    rear_tyre_force_n=tyre[1],
                    front_actuator_force_n=force[0],
                    rear_actuator_force_n=force[1],
                )
            out.append(("table_6_wheels", n))
        rows6 = [
            (r[0], seg("half_sine", "passive", r[1]), seg("half_sine", "pid_seed", r[1]))
            for r in SEED_TABLE_6
        ]
        if all(p is not None and c is not None for _, p, c in rows6):
            out.append(
                (
                    "table_6_decrease",
                    dict(
                        decreases=[
                            dict(component=c, decrease_pct=percent_decrease(p, q))
                            for c, p, q in rows6
                        ]
                    ),
                )
            )
    if "quarter_sine" in results:
        settling = [
            dict(
                component=r[0],
                passive_s=seg("quarter_sine", "passive", r[1], "settling_s"),
                pid_seed_s=seg("quarter_sine", "pid_seed", r[1], "settling_s"),
            )
            for r in SEED_TABLE_4
        ]
        if all(d["passive_s"] is not None for d in settling):
            out.append(("settling", dict(settling=settling)))
    out.append(("bump_reading", {}))
    return out


class _ItemFormatter(string.Formatter):
    """str.format, with a missing or non-finite number written 'n/a' (list items)."""

    def format_field(self, value: Any, format_spec: str) -> str:
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return "n/a"
        return super().format_field(value, format_spec)


def template_fields(template: str) -> set[str]:
    """The field names a str.format template refers to."""
    return {name for _, name, _, _ in string.Formatter().parse(template) if name}


def render_disagreement(name: str, numbers: dict) -> str:
    """One disagreement's text: its template parts that have their numbers, joined by a space."""
    template = DISAGREEMENT_TEMPLATES[name]
    values = dict(numbers)
    for field_name, item in template.get("lists", {}).items():
        if field_name in values:
            values[field_name] = ", ".join(
                _ItemFormatter().format(item, **row) for row in values[field_name]
            )
    parts = [
        part
        for i, part in enumerate(template["parts"])
        if i == 0 or template_fields(part) <= values.keys()
    ]
    return " ".join(part.format(**values) for part in parts)


def disagreements(results: dict, iso_table: Table | None, random_road: str) -> list[str]:
    """Each disagreement with the seed, explained with our numbers (the text of the report)."""
    return [
        render_disagreement(name, numbers)
        for name, numbers in disagreement_numbers(results, iso_table, random_road)
    ]
