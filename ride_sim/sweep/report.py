"""``ride-sim sweep report RESULT --out DIR``: what a sweep's result says about the designs.

A *design* is one combination of axis values; its cases are its road realisations. Per design
(cases with status ``ok`` only): comfort = the mean head a_w over the realisations
(``head_a_w_m_s2``, m/s^2), and the worst realisation's suspension travel
(``suspension_travel_peak_m``, m), tyre load ratio (``tyre_load_ratio_peak``), lift-off time and
actuator force and power: a design meets a limit only if every road it ran on does.

- Pareto front: the designs no other design beats on all three of head a_w, tyre load ratio and
  suspension travel (lower is better on each);
- each axis's effect: the mean of the three over the designs at each value of the axis (a
  sampled axis: in 8 bins of equal count), with the other axes averaged out;
- the distance of the Pareto-front designs from the physical limit, the LQ envelope
  (:func:`envelope_distances`, ``--envelope N`` designs, default 5);
- the best designs under limits (the sweep file's ``limits:``, overridden or extended by
  ``--limit KEY=VALUE``): the 10 with the lowest head a_w among those within every limit.

Written to DIR: ``pareto.png``, ``effects.png``, ``designs.csv`` (every design, with its Pareto
flag and whether it meets the limits) and ``report.html`` (one page: the figures and tables).
"""

from __future__ import annotations

import csv
import html
import math
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..config import safe_load_text
from ..errors import ConfigError, one_line
from .results import read_metadata, read_result
from .spec import LIMIT_COLUMNS

OBJECTIVES = ("head_a_w_m_s2", "tyre_load_ratio_peak", "suspension_travel_peak_m")
WORST = ("suspension_travel_peak_m", "tyre_load_ratio_peak", "liftoff_s", "actuator_force_peak_n",
         "actuator_power_peak_w")
LABELS = {"head_a_w_m_s2": "head a_w (m/s^2, mean over roads)",
          "tyre_load_ratio_peak": "peak |tyre load ratio| (worst road)",
          "suspension_travel_peak_m": "peak suspension travel (m, worst road)",
          "liftoff_s": "tyre lift-off time (s, worst road)",
          "actuator_force_peak_n": "peak actuator force (N, worst road)",
          "actuator_power_peak_w": "peak actuator power (W, worst road)"}
FILES = ("report.html", "pareto.png", "effects.png", "designs.csv")
ENVELOPE_DESIGNS = 5  # Pareto-front designs (lowest head a_w first) compared with the envelope by default
BEST_COUNT = 10
BINS = 8


@dataclass
class Designs:
    """One row per design: its axis values and aggregated metrics."""

    axes: list[str]
    values: dict[str, list]            # axis -> value per design
    metrics: dict[str, np.ndarray]     # column -> value per design
    cases: np.ndarray                  # ok cases per design
    skipped: dict[str, int]            # status -> number of cases not ok
    case_ids: list[list[int]] = dataclasses.field(default_factory=list)  # ok cases per design, in order

    @property
    def n(self) -> int:
        return int(self.cases.size)


def designs_of(table, axes: Sequence[str]) -> Designs:
    """Aggregate a result table's ``ok`` cases by design (see the module docstring)."""
    cols = table.to_pydict()
    status = cols["status"]
    skipped: dict[str, int] = {}
    for s in status:
        if s != "ok":
            skipped[s] = skipped.get(s, 0) + 1
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(status):
        if s == "ok":
            groups.setdefault(tuple(cols[a][i] for a in axes), []).append(i)
    keys = list(groups)
    metrics: dict[str, np.ndarray] = {}
    for c in ("head_a_w_m_s2",) + WORST:
        col = np.array([np.nan if v is None else v for v in cols[c]], dtype=float)
        reduce = np.nanmean if c == "head_a_w_m_s2" else np.nanmax
        with np.errstate(all="ignore"):
            metrics[c] = np.array([reduce(col[groups[k]]) if np.isfinite(col[groups[k]]).any() else np.nan
                                   for k in keys])
    ids = cols.get("case_id") or list(range(len(status)))
    return Designs(list(axes), {a: [k[j] for k in keys] for j, a in enumerate(axes)}, metrics,
                   np.array([len(groups[k]) for k in keys], dtype=int), skipped,
                   [sorted(int(ids[i]) for i in groups[k]) for k in keys])


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """Rows of ``points`` (n, d) that no other row dominates (<= on all, < on one); NaN rows never."""
    n = points.shape[0]
    ok = np.all(np.isfinite(points), axis=1)
    mask = ok.copy()
    for i in np.flatnonzero(ok):
        others = points[ok]
        dominated = np.all(others <= points[i], axis=1) & np.any(others < points[i], axis=1)
        mask[i] = not dominated.any()
    return mask if n else np.zeros(0, dtype=bool)


def within_limits(d: Designs, limits: dict[str, float]) -> np.ndarray:
    ok = np.ones(d.n, dtype=bool)
    for key, bound in limits.items():
        ok &= np.nan_to_num(d.metrics[key], nan=np.inf) <= bound
    return ok


def best_designs(d: Designs, fit: np.ndarray) -> list[int]:
    """The report's ranking: the designs within every limit, lowest mean head a_w first (ties: design
    order). ``sweep report``'s best designs are its first :data:`BEST_COUNT`, ``--verify K`` runs the
    first K, ``sweep best`` prints them."""
    head = d.metrics["head_a_w_m_s2"]
    ok = fit & np.isfinite(head)
    return [int(i) for i in np.flatnonzero(ok)[np.argsort(head[ok], kind="stable")]]


def axis_effects(d: Designs) -> dict[str, list[tuple[str, int, dict[str, float]]]]:
    """Per axis: (value or bin label, designs, mean of each objective) in axis order."""
    out: dict[str, list[tuple[str, int, dict[str, float]]]] = {}
    for a in d.axes:
        vals = d.values[a]
        numeric = all(isinstance(v, (int, float)) and v is not None for v in vals)
        distinct = sorted(set(vals), key=lambda v: (str(type(v)), v))
        if numeric and len(distinct) > BINS:
            edges = np.quantile(np.asarray(vals, dtype=float), np.linspace(0, 1, BINS + 1))
            index = np.clip(np.searchsorted(edges, vals, side="right") - 1, 0, BINS - 1)
            groups = [(f"{edges[b]:.4g}-{edges[b + 1]:.4g}", index == b) for b in range(BINS)]
        else:
            arr = np.array(vals, dtype=object)
            groups = [(f"{v:g}" if isinstance(v, float) else str(v), arr == v) for v in distinct]
        rows = []
        for label, sel in groups:
            if not np.any(sel):
                continue
            with np.errstate(all="ignore"):
                rows.append((label, int(np.count_nonzero(sel)),
                             {m: float(np.nanmean(d.metrics[m][sel])) for m in OBJECTIVES}))
        out[a] = rows
    return out


def _parse_limits(pairs: Sequence[str], base: dict[str, float]) -> dict[str, float]:
    limits = dict(base)
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or key not in LIMIT_COLUMNS:
            raise ConfigError(f"expected KEY=VALUE with KEY one of {', '.join(LIMIT_COLUMNS)}, got '{pair}'",
                              key="--limit")
        try:
            limits[key] = float(value)
        except ValueError:
            raise ConfigError(f"not a number in '{pair}'", key="--limit") from None
        if not math.isfinite(limits[key]) or limits[key] < 0:
            raise ConfigError(f"must be a finite number >= 0 in '{pair}'", key="--limit")
    return limits


def _figures(d: Designs, front: np.ndarray, fit: np.ndarray, effects: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    head = d.metrics["head_a_w_m_s2"]
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, other in zip(axs, OBJECTIVES[1:]):
        x = d.metrics[other]
        ax.scatter(x[~fit], head[~fit], s=12, c="0.7", label="outside the limits")
        ax.scatter(x[fit], head[fit], s=12, c="tab:blue", label="within the limits")
        ax.scatter(x[front], head[front], s=30, facecolors="none", edgecolors="tab:red", label="Pareto front")
        ax.set_xlabel(LABELS[other])
        ax.set_ylabel(LABELS["head_a_w_m_s2"])
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.suptitle(f"{d.n} designs: comfort against road holding and travel")
    fig.tight_layout()
    fig.savefig(out / "pareto.png", dpi=110)
    plt.close(fig)
    n = max(1, len(effects))
    fig, axs = plt.subplots(len(OBJECTIVES), n, figsize=(3.6 * n, 7.5), squeeze=False)
    for j, (axis, rows) in enumerate(effects.items()):
        labels = [r[0] for r in rows]
        for i, m in enumerate(OBJECTIVES):
            ax = axs[i, j]
            ax.plot(range(len(rows)), [r[2][m] for r in rows], "o-")
            ax.set_xticks(range(len(rows)))
            ax.set_xticklabels(labels, rotation=45, ha="right", fontsize=7)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(LABELS[m].split(" (")[0], fontsize=8)
            if i == 0:
                ax.set_title(axis, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "effects.png", dpi=110)
    plt.close(fig)


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return html.escape(str(v))

    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _envelope_row(spec: Any, values: dict[str, Any], envelopes: dict[Any, Any]) -> list:
    """[how, head a_w r.m.s., tyre load ratio r.m.s., travel r.m.s., envelope's best head a_w, distance] of
    one design; ConfigError (its message is the row's note) where the comparison cannot be made."""
    from .envelope import Envelope, closed_loop_rms, road_intensity
    from .evaluate import build_road, build_system

    scn = spec.scenario_for(values, 0)
    system = build_system(scn)
    if scn.nonlinear or not system.linear_controller:
        raise ConfigError("the loop is not linear")
    gd = road_intensity(scn.road)
    profile = build_road(scn).speed  # the road's SpeedProfile (the sweep's speed_m_s applied)
    if not profile.is_constant:
        raise ConfigError("the road's speed is not constant")
    speed = float(profile.nominal_m_s)
    key = (scn.model, scn.model_set, scn.rate_hz, gd, speed, scn.actuator_delay_steps)
    if key not in envelopes:
        try:
            envelopes[key] = Envelope(system.model, scn.rate_hz, gd, speed, actuator_delay_steps=scn.actuator_delay_steps)
        except ConfigError as exc:
            envelopes[key] = exc  # the same reason for every design of this model, rate and road
    env = envelopes[key]
    if isinstance(env, ConfigError):
        raise env
    ctl = system.controller if system.actuators and getattr(system.controller, "actuator_names", ()) else None
    rms = closed_loop_rms(system.model, ctl, scn.rate_hz, gd, speed, scn.actuator_delay_steps)
    gap = env.gap(rms)
    return ["Lyapunov", rms.head_a_w_m_s2, rms.tyre_load_ratio_rms, rms.suspension_travel_rms_m,
            gap["dual_bound_a_w_m_s2"], gap["gap"]]


def envelope_distances(spec_text: str, source: str, d: Designs, front: np.ndarray, count: int,
                       indices: list[int] | None = None) -> tuple[list, str]:
    """Up to ``count`` Pareto-front designs (lowest head a_w first) against the LQ envelope of their own
    model, rate and road (:mod:`ride_sim.sweep.envelope`): their exact r.m.s. values on the envelope's
    road (a linear loop) and the envelope's best head a_w at no more tyre load, travel and force r.m.s.
    Returns (rows, note). A design that cannot be compared (a loop that is not linear, a model with
    several contacts, an envelope whose Riccati or Lyapunov equation has no usable solution, ...) is
    a row ``not compared: <reason>``: one design never stops the report. ``indices`` (if given)
    receives the design index of each row."""
    from .spec import parse_sweep

    if count <= 0:
        return [], "not computed (--envelope 0)"
    try:
        spec = parse_sweep(safe_load_text(spec_text, source) or {}, source=source, text=spec_text)
    except ConfigError as exc:  # e.g. a result of another version whose sweep file this one no longer reads
        return [], f"not computed: the result's sweep file cannot be read ({one_line(exc)})"
    order = [int(i) for i in np.flatnonzero(front)[np.argsort(d.metrics["head_a_w_m_s2"][front], kind="stable")]][:count]
    rows = []
    envelopes: dict[Any, Any] = {}
    for i in order:
        values = {a: d.values[a][i] for a in d.axes}
        label = ", ".join(f"{a}={v:g}" if isinstance(v, float) else f"{a}={v}" for a, v in values.items())
        try:
            rows.append([label] + _envelope_row(spec, values, envelopes))
        except ConfigError as exc:
            rows.append([label, f"not compared: {one_line(exc)}"] + [None] * 5)
        except Exception as exc:  # noqa: BLE001 - a numerical failure of one design is that design's note
            rows.append([label, f"not compared: {type(exc).__name__}: {one_line(exc)}"] + [None] * 5)
        if indices is not None:
            indices.append(i)
    note = (f"{len(rows)} Pareto-front design(s), lowest head a_w first, against the envelope of LQ-optimal full-state "
            "feedback with the same one-sample delay (Hrovat's performance envelope): r.m.s. values on a road of "
            "white road velocity with the class's intensity (not the harmonic road the sweep ran on: see "
            "ride_sim/sweep/envelope.py), exact by Lyapunov equations; best head a_w = the lowest any controller "
            "reaches with no more tyre load ratio, travel and force r.m.s. (force: at least a third of the limit); "
            "distance = 1 - best / the design's.")
    return rows, note


def load_designs(result: Path, limit_pairs: Sequence[str] = ()) -> tuple[dict, dict, list[str], dict[str, float], Designs]:
    """(metadata, sweep file as data, axis keys, limits, designs) of a sweep result; ConfigError if it is
    not one (no sweep metadata, a column of its sweep file missing)."""
    meta = read_metadata(result)
    if "ride_sim.sweep" not in meta:
        raise ConfigError(f"'{result}' is not a ride-sim sweep result (no ride_sim.sweep metadata)", key="RESULT")
    sweep = safe_load_text(meta["ride_sim.sweep"], str(result)) or {}
    if not isinstance(sweep, dict) or not isinstance(sweep.get("axes") or {}, dict) \
            or not isinstance(sweep.get("limits") or {}, dict):
        raise ConfigError(f"'{result}': its ride_sim.sweep metadata is not a sweep file", key="RESULT")
    axes = [str(k) for k in (sweep.get("axes") or {})]
    limits = _parse_limits(limit_pairs, {str(k): float(v) for k, v in (sweep.get("limits") or {}).items()})
    table = read_result(result)
    missing = [c for c in ("case_id", "status", *axes, "head_a_w_m_s2", *WORST) if c not in table.column_names]
    if missing:
        raise ConfigError(f"'{result}' has no column '{missing[0]}': not a result of its own sweep file", key="RESULT")
    return meta, sweep, axes, limits, designs_of(table, axes)


def _publish(tmp: Path, out: Path) -> None:
    """Move the finished report in ``tmp`` into ``out``: ``out`` missing or empty, by one rename of the
    folder; else entry by entry (each ``os.replace``; a folder entry such as ``verify/`` by renaming the
    old one aside first), so that a reader never sees a report half written."""
    import os
    import shutil
    import uuid

    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        os.replace(tmp, out)
        return
    for entry in sorted(tmp.iterdir()):
        target = out / entry.name
        if entry.is_dir() and target.exists():
            aside = out / f".{entry.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(target, aside)
            os.replace(entry, target)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.replace(entry, target)
    tmp.rmdir()


def _make_parents(folder: Path) -> list[Path]:
    """Create the missing parents of ``folder``; returns those created (deepest last)."""
    made = []
    for p in reversed(folder.parents):
        if not p.exists():
            p.mkdir()
            made.append(p)
    return made


def write_report(result: Path, out: Path, *, limit_pairs: Sequence[str] = (), overwrite: bool = False,
                 envelope: int = ENVELOPE_DESIGNS, extra: Callable[[Path, dict], Any] | None = None,
                 extra_names: Sequence[str] = ()) -> dict:
    """Write the report (see the module docstring); returns a summary dict.

    Everything is written into a temporary sibling folder of ``out`` and moved into ``out`` only
    once complete (:func:`_publish`): a report that fails leaves nothing (not even the folder).
    ``extra(folder, summary)`` (``--verify``) writes more into that folder before it is published, and
    ``extra_names`` are the names it writes (refused like the report's files when they exist);
    its return value is the summary's ``extra``.
    """
    import os
    import shutil
    import uuid

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"'{out}' is a file, not a folder", key="--out")
    existing = [f for f in (*FILES, *extra_names) if os.path.lexists(out / f)]
    if existing and not overwrite:
        raise ConfigError(f"'{out / existing[0]}' exists (use --overwrite to replace the report)", key="--out")
    meta, sweep, axes, limits, d = load_designs(result, limit_pairs)
    made = _make_parents(out)
    tmp = out.with_name(f".{out.name}.tmp-{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        summary = _write_report_files(result, meta, sweep, axes, limits, d, tmp, envelope)
        summary["extra"] = extra(tmp, summary) if extra is not None else None
        _publish(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in reversed(made):
            try:
                p.rmdir()
            except OSError:
                break
        raise
    return summary


def _write_report_files(result: Path, meta: dict, sweep: dict, axes: list[str], limits: dict[str, float],
                        d: Designs, out: Path, envelope: int) -> dict:
    points = np.column_stack([d.metrics[m] for m in OBJECTIVES]) if d.n else np.zeros((0, len(OBJECTIVES)))
    front = pareto_mask(points)
    fit = within_limits(d, limits)
    effects = axis_effects(d)
    _figures(d, front, fit, effects, out)
    best = best_designs(d, fit)[:BEST_COUNT]
    metric_cols = ("head_a_w_m_s2",) + WORST
    env_index: list[int] = []
    env_rows, env_note = envelope_distances(meta["ride_sim.sweep"], str(result), d, front, envelope, env_index)
    env_of = dict(zip(env_index, env_rows))
    with (out / "designs.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(axes + list(metric_cols) + ["cases", "pareto", "within_limits", "envelope_distance", "envelope_note"])
        for i in range(d.n):
            row = env_of.get(i)
            gap = "" if row is None or row[6] is None else repr(float(row[6]))
            env_note_i = "" if row is None else ("" if row[6] is not None else row[1])
            w.writerow([d.values[a][i] for a in axes] + [repr(float(d.metrics[c][i])) for c in metric_cols]
                       + [int(d.cases[i]), bool(front[i]), bool(fit[i]), gap, env_note_i])
    best_rows = [[d.values[a][i] for a in axes] + [float(d.metrics[c][i]) for c in metric_cols] for i in best]
    front_rows = [[d.values[a][i] for a in axes] + [float(d.metrics[c][i]) for c in OBJECTIVES]
                  for i in np.flatnonzero(front)[np.argsort(d.metrics["head_a_w_m_s2"][front], kind="stable")]]
    limit_text = ", ".join(f"{k} <= {v:g}" for k, v in limits.items()) or "none"
    skipped = ", ".join(f"{n} {s}" for s, n in sorted(d.skipped.items())) or "none"
    parts = [f"<h1>Sweep '{html.escape(str(sweep.get('name', result.stem)))}'</h1>",
             f"<p>{html.escape(str(sweep.get('description', '')))}</p>",
             f"<p>{d.n} designs from {int(d.cases.sum())} cases with status ok (not used: {html.escape(skipped)}); "
             f"result <code>{html.escape(str(result))}</code>, ride_sim {html.escape(meta.get('ride_sim.version', '?'))}."
             "</p><p>Per design: head a_w is the mean over its road realisations; travel, tyre load, lift-off, "
             "actuator force and power are of its worst realisation.</p>"
             + ("" if d.n else "<p><b>No case has status ok: there is no design to compare.</b></p>"),
             "<h2>Comfort against road holding and travel</h2><img src='pareto.png'>",
             f"<h2>Pareto front ({int(front.sum())} designs)</h2>",
             _table(axes + [LABELS[m] for m in OBJECTIVES], front_rows),
             f"<h2>Best designs under the limits ({html.escape(limit_text)})</h2>",
             _table(axes + [LABELS.get(c, c) for c in metric_cols], best_rows) if best_rows
             else "<p>No design meets every limit.</p>",
             "<h2>Each axis's effect (mean over the designs at each value)</h2><img src='effects.png'>"]
    for axis, rows in effects.items():
        parts.append(f"<h3>{html.escape(axis)}</h3>")
        parts.append(_table(["value", "designs"] + [LABELS[m] for m in OBJECTIVES],
                            [[r[0], r[1]] + [r[2][m] for m in OBJECTIVES] for r in rows]))
    parts.append("<h2>Distance from the physical limit (LQ envelope)</h2>")
    parts.append(f"<p>{html.escape(env_note)}</p>")
    if env_rows:
        parts.append(_table(["design", "r.m.s. from", "head a_w r.m.s. (m/s^2)", "tyre load ratio r.m.s.",
                             "travel r.m.s. (m)", "envelope's best head a_w (m/s^2)", "distance"],
                            [[("" if v is None else v) for v in r] for r in env_rows]))
    style = ("<style>body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse;"
             "margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}img{max-width:100%}</style>")
    (out / "report.html").write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>sweep report</title>"
                                     f"{style}</head><body>{''.join(parts)}</body></html>")
    return {"designs": d.n, "pareto": int(front.sum()), "within_limits": int(fit.sum()), "best": best,
            "ranking": best_designs(d, fit),
            "envelope": env_rows, "limits": limits, "designs_obj": d, "front": front}
