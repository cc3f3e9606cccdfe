"""``ride-sim sweep report RESULT --out DIR``: what a sweep's result says about the designs.

A *design* is one combination of the design axes' values; it ran on every operating condition of
the sweep (road and speed, each with a weight) and on every condition on the same road
realisations (seeds). Per design and condition (cases with status ``ok`` only): the mean of each
metric over the realisations, and the 95 % confidence interval of that mean (Student's t with
n - 1 degrees of freedom: mean +- t(0.975, n - 1) s / sqrt(n); none with one realisation). Per
design: the sweep file's ``aggregate`` of those means over the conditions (:func:`aggregate`:
``mean`` the weighted mean, ``worst`` the largest, ``pNN`` the weighted NN-th percentile), for
every metric of :data:`METRICS`. A design without an ok case in some condition has no aggregate
(it is listed, but neither ranked nor on the front). Everything below is of the aggregates:

- Pareto front: the designs no other design beats on all three of head a_w, r.m.s. tyre load
  ratio and peak suspension travel (lower is better on each);
- each axis's effect: the mean of the three over the designs at each value of the axis (a
  sampled axis: in 8 bins of equal count), with the other axes averaged out;
- the distance of the Pareto-front designs from the physical limit, the LQ envelope
  (:func:`envelope_distances`, ``--envelope N`` designs, default 5);
- the best designs under limits (the sweep file's ``limits:``, overridden or extended by
  ``--limit KEY=VALUE``, applied to the aggregates): the 10 with the lowest head a_w among those
  within every limit, with their spread over the realisations per condition.

Written to DIR: ``pareto.png``, ``effects.png``, ``designs.csv`` (every design's aggregates, with its
Pareto flag and whether it meets the limits), ``conditions.csv`` (every design and condition: mean,
confidence interval and realisations of each metric) and ``report.html`` (one page).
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

from ride_sim.core.config import safe_load_text
from ride_sim.core.errors import ConfigError, one_line
from ride_sim.sweep.results import read_metadata, read_result
from ride_sim.sweep.spec import LIMIT_COLUMNS, SweepSpec, is_limit_key, parse_sweep

OBJECTIVES = ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_peak_m")
#: every metric aggregated per design (the ranking, the limits, the tables)
METRICS = ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_rms_m", "tyre_load_ratio_peak",
           "suspension_travel_peak_m", "liftoff_s", "actuator_force_peak_n", "actuator_power_peak_w")
#: the metrics of the spread tables (mean +- 95 % CI per condition)
SPREAD = ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_peak_m")
WORST = METRICS[1:]  # (the name of the older tables' columns after head a_w)
LABELS = {"head_a_w_m_s2": "head a_w (m/s^2)",
          "tyre_load_ratio_rms": "r.m.s. tyre load ratio",
          "suspension_travel_rms_m": "r.m.s. suspension travel (m)",
          "tyre_load_ratio_peak": "peak |tyre load ratio|",
          "suspension_travel_peak_m": "peak suspension travel (m)",
          "liftoff_s": "tyre lift-off time (s)",
          "actuator_force_peak_n": "peak actuator force (N)",
          "actuator_power_peak_w": "peak actuator power (W)"}
FILES = ("report.html", "pareto.png", "effects.png", "designs.csv", "conditions.csv")
ENVELOPE_DESIGNS = 5  # Pareto-front designs (lowest head a_w first) compared with the envelope by default
BEST_COUNT = 10
BINS = 8
CONFIDENCE = 0.95


@dataclass
class Designs:
    """One row per design: its axis values, its metrics per condition and their aggregates."""

    axes: list[str]
    values: dict[str, list]            # axis -> value per design
    metrics: dict[str, np.ndarray]     # column -> aggregate per design
    cases: np.ndarray                  # ok cases per design
    skipped: dict[str, int]            # status -> number of cases not ok
    case_ids: list[list[int]] = dataclasses.field(default_factory=list)  # ok cases per design, in order
    conditions: list[str] = dataclasses.field(default_factory=list)      # a label per condition
    weights: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(1))  # per condition, sum 1
    aggregate: str = "mean"
    means: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # column -> (designs, conditions)
    ci95: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)   # half-width of the 95 % CI
    counts: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 1), dtype=int))  # ok realisations

    @property
    def n(self) -> int:
        return int(self.cases.size)


def aggregate(values: np.ndarray, weights: np.ndarray, how: str) -> np.ndarray:
    """The aggregate over conditions (last axis of ``values``; NaN where any condition is NaN):
    ``mean`` sum(w v), ``worst`` max v, ``pNN`` the weighted NN-th percentile (the smallest v whose
    conditions at or below it weigh NN % or more: the inverted CDF, numpy's ``inverted_cdf``)."""
    v = np.asarray(values, dtype=float)
    w = np.asarray(weights, dtype=float) / np.sum(weights)
    bad = np.any(~np.isfinite(v), axis=-1)
    filled = np.where(np.isfinite(v), v, 0.0)
    if how == "mean":
        out = filled @ w
    elif how == "worst":
        out = filled.max(axis=-1) if v.shape[-1] else np.full(v.shape[:-1], np.nan)
    elif how.startswith("p"):
        q = float(how[1:]) / 100.0
        order = np.argsort(filled, axis=-1, kind="stable")
        cw = np.cumsum(w[order], axis=-1)
        first = np.argmax(cw >= q - 1e-12, axis=-1)
        out = np.take_along_axis(filled, np.take_along_axis(order, first[..., None], axis=-1), axis=-1)[..., 0]
    else:
        raise ValueError(f"unknown aggregate {how!r}")
    return np.where(bad, np.nan, out)


def mean_ci(samples: np.ndarray) -> tuple[float, float, int]:
    """(mean, half-width of its 95 % confidence interval, n) of the finite samples; the half-width is
    t(0.975, n - 1) s / sqrt(n) with s the sample standard deviation, NaN below two samples."""
    from scipy import stats

    x = np.asarray(samples, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, 0
    if x.size == 1:
        return float(x[0]), math.nan, 1
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return float(x.mean()), half, int(x.size)


def designs_of(table, spec: SweepSpec, how: str | None = None, extra: Sequence[str] = ()) -> Designs:
    """A result table's ``ok`` cases by design and condition, aggregated (see the module docstring)."""
    axes = spec.axis_keys
    how = how or spec.aggregate
    cols = table.to_pydict()
    status = cols["status"]
    n_cond = len(spec.conditions)
    skipped: dict[str, int] = {}
    for s in status:
        if s != "ok":
            skipped[s] = skipped.get(s, 0) + 1
    groups: dict[tuple, list[list[int]]] = {}
    cond = cols["condition"]
    for i, s in enumerate(status):
        if s == "ok":
            groups.setdefault(tuple(cols[a][i] for a in axes), [[] for _ in range(n_cond)])[int(cond[i])].append(i)
    keys = list(groups)
    n = len(keys)
    weights = np.array([c.weight for c in spec.conditions], dtype=float)
    metrics, means, ci95 = {}, {}, {}
    counts = np.zeros((n, n_cond), dtype=int)
    for c in list(METRICS) + [x for x in extra if x not in METRICS]:  # (extra: per-element columns of limits)
        col = np.array([np.nan if v is None else v for v in cols[c]], dtype=float)
        m = np.full((n, n_cond), np.nan)
        h = np.full((n, n_cond), np.nan)
        for d, k in enumerate(keys):
            for j, rows in enumerate(groups[k]):
                m[d, j], h[d, j], cnt = mean_ci(col[rows])
                counts[d, j] = max(counts[d, j], cnt)
        means[c], ci95[c] = m, h
        metrics[c] = aggregate(m, weights, how) if n else np.zeros(0)
    ids = cols.get("case_id") or list(range(len(status)))
    labels = [c.label(spec.condition_keys) for c in spec.conditions]
    return Designs(list(axes), {a: [k[j] for k in keys] for j, a in enumerate(axes)}, metrics,
                   np.array([sum(len(r) for r in groups[k]) for k in keys], dtype=int), skipped,
                   [sorted(int(ids[i]) for r in groups[k] for i in r) for k in keys], labels, weights, how,
                   means, ci95, counts)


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
        if not sep or not is_limit_key(key):
            raise ConfigError(f"expected KEY=VALUE with KEY one of {', '.join(LIMIT_COLUMNS)} or a per-element metric "
                              f"column (e.g. link.seat.travel_peak_m), got '{pair}'", key="--limit")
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
    fig.suptitle(f"{d.n} designs, {d.aggregate} over {len(d.conditions)} condition(s): comfort against road holding "
                 "and travel")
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
    from ride_sim.sweep.envelope import Envelope, closed_loop_rms, road_intensity
    from ride_sim.sweep.evaluate import build_road, build_system

    heaviest = int(np.argmax([c.weight for c in spec.conditions]))  # the first of the heaviest conditions
    scn = spec.scenario_for({**values, **spec.condition_values(heaviest)}, 0)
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


def envelope_distances(spec: SweepSpec, d: Designs, front: np.ndarray, count: int,
                       indices: list[int] | None = None) -> tuple[list, str]:
    """Up to ``count`` Pareto-front designs (lowest head a_w first) against the LQ envelope of their own
    model, rate and road (:mod:`ride_sim.sweep.envelope`): their exact r.m.s. values on the envelope's
    road (a linear loop) and the envelope's best head a_w at no more tyre load, travel and force r.m.s.
    Returns (rows, note). A design that cannot be compared (a loop that is not linear, a model with
    several contacts, an envelope whose Riccati or Lyapunov equation has no usable solution, ...) is
    a row ``not compared: <reason>``: one design never stops the report. ``indices`` (if given)
    receives the design index of each row."""
    if count <= 0:
        return [], "not computed (--envelope 0)"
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
    heaviest = spec.conditions[int(np.argmax([c.weight for c in spec.conditions]))]
    on = f" in the condition of most weight ({heaviest.label(spec.condition_keys)})" if len(spec.conditions) > 1 else ""
    note = (f"{len(rows)} Pareto-front design(s), lowest head a_w first, against the envelope of LQ-optimal full-state "
            f"feedback with the same one-sample delay (Hrovat's performance envelope){on}: r.m.s. values on a road of "
            "white road velocity with the class's intensity (not the harmonic road the sweep ran on: see "
            "ride_sim/sweep/envelope.py), exact by Lyapunov equations; best head a_w = the lowest any controller "
            "reaches with no more tyre load ratio, travel and force r.m.s. (force: at least a third of the limit); "
            "distance = 1 - best / the design's.")
    return rows, note


def load_designs(result: Path, limit_pairs: Sequence[str] = (), how: str | None = None
                 ) -> tuple[dict, SweepSpec, list[str], dict[str, float], Designs]:
    """(metadata, sweep file, design axis keys, limits, designs) of a sweep result, aggregated by ``how``
    (None: the sweep file's ``aggregate``); ConfigError if it is not one (no sweep metadata, a sweep file
    this version cannot read, a column missing)."""
    meta = read_metadata(result)
    if "ride_sim.sweep" not in meta:
        raise ConfigError(f"'{result}' is not a ride-sim sweep result (no ride_sim.sweep metadata)", key="RESULT")
    text = meta["ride_sim.sweep"]
    try:
        spec = parse_sweep(safe_load_text(text, str(result)) or {}, source=str(result), text=text)
    except ConfigError as exc:
        raise ConfigError(f"'{result}': its sweep file cannot be read by this version ({one_line(exc)})",
                          key="RESULT") from None
    limits = _parse_limits(limit_pairs, spec.limits)
    table = read_result(result)
    need = ("case_id", "status", *spec.axis_keys, "condition", *METRICS)
    missing = [c for c in need if c not in table.column_names]
    if missing:
        raise ConfigError(f"'{result}' has no column '{missing[0]}': written by another version of ride_sim or not a "
                          "result of its own sweep file (run the sweep again)", key="RESULT")
    for key in limits:
        if key not in table.column_names:
            raise ConfigError(f"no column '{key}' in '{result}' (its models have no such element)",
                              key="--limit" if key not in spec.limits else "RESULT")
    return meta, spec, spec.axis_keys, limits, designs_of(table, spec, how, extra=list(limits))


def parse_aggregate(value: str | None) -> str | None:
    """``--aggregate``: mean, worst or pNN (None: the sweep file's)."""
    from ride_sim.sweep.spec import aggregate_name

    if value is None:
        return None
    name = aggregate_name(value)
    if name is None:
        raise ConfigError(f"expected mean, worst or a percentile such as p90 (0 < q <= 100), got '{value}'",
                          key="--aggregate")
    return name


def conditions_note(spec: SweepSpec, how: str) -> str:
    """The page's and ``sweep best``'s sentence on the conditions and the aggregate."""
    n = len(spec.conditions)
    what = {"mean": "the weighted mean over the conditions", "worst": "the worst condition's mean"}.get(
        how, f"the weighted {how[1:]}th percentile over the conditions")
    text = (f"{n} operating condition(s) x {spec.realisations} road realisation(s); per design and condition the "
            f"mean over the realisations (95 % confidence interval of the mean: t-distribution); per design {what} "
            f"(aggregate: {how}); limits apply to the aggregate.")
    if spec.legacy_conditions:
        text += (f" The sweep file has no conditions: its axes {', '.join(spec.legacy_conditions)} are taken as "
                 "operating conditions with equal weights, not as design variables.")
    return text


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
                 extra_names: Sequence[str] = (), how: str | None = None) -> dict:
    """Write the report (see the module docstring); returns a summary dict.

    Everything is written into a temporary sibling folder of ``out`` and moved into ``out`` only
    once complete (:func:`_publish`): a report that fails leaves nothing (not even the folder).
    ``extra(folder, summary)`` (``--verify``) writes more into that folder before it is published, and
    ``extra_names`` are the names it writes (refused like the report's files when they exist);
    its return value is the summary's ``extra``. ``how``: the aggregate (None: the sweep file's).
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
    meta, spec, axes, limits, d = load_designs(result, limit_pairs, how)
    made = _make_parents(out)
    tmp = out.with_name(f".{out.name}.tmp-{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        summary = _write_report_files(result, meta, spec, axes, limits, d, tmp, envelope)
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


def spread_rows(d: Designs, designs: Sequence[int], metrics: Sequence[str] = SPREAD) -> list[list]:
    """Per design (in the order given) and condition: [design index, condition label, weight, realisations,
    then per metric its mean and the half-width of its 95 % confidence interval]."""
    rows = []
    for i in designs:
        for j, label in enumerate(d.conditions):
            row: list = [i, label, float(d.weights[j]), int(d.counts[i, j])]
            for m in metrics:
                row += [float(d.means[m][i, j]), float(d.ci95[m][i, j])]
            rows.append(row)
    return rows


def _pm(mean: float, half: float) -> str:
    """mean +- half-width as text (no interval from one realisation)."""
    if not math.isfinite(mean):
        return "-"
    return f"{mean:.4g} +- {half:.2g}" if math.isfinite(half) else f"{mean:.4g} (1 realisation)"


def _write_report_files(result: Path, meta: dict, spec: SweepSpec, axes: list[str], limits: dict[str, float],
                        d: Designs, out: Path, envelope: int) -> dict:
    points = np.column_stack([d.metrics[m] for m in OBJECTIVES]) if d.n else np.zeros((0, len(OBJECTIVES)))
    front = pareto_mask(points)
    fit = within_limits(d, limits)
    effects = axis_effects(d)
    _figures(d, front, fit, effects, out)
    best = best_designs(d, fit)[:BEST_COUNT]
    metric_cols = METRICS + tuple(k for k in limits if k not in METRICS)  # and the per-element columns limited
    env_index: list[int] = []
    env_rows, env_note = envelope_distances(spec, d, front, envelope, env_index)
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
    with (out / "conditions.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(axes + ["condition", "label", "weight", "realisations"]
                   + [f"{m}{x}" for m in METRICS for x in ("", "_ci95")])
        for i in range(d.n):
            for j, label in enumerate(d.conditions):
                w.writerow([d.values[a][i] for a in axes] + [j, label, repr(float(d.weights[j])), int(d.counts[i, j])]
                           + [repr(float(a[m][i, j])) for m in METRICS for a in (d.means, d.ci95)])
    best_rows = [[d.values[a][i] for a in axes] + [float(d.metrics[c][i]) for c in metric_cols] for i in best]
    front_rows = [[d.values[a][i] for a in axes] + [float(d.metrics[c][i]) for c in OBJECTIVES]
                  for i in np.flatnonzero(front)[np.argsort(d.metrics["head_a_w_m_s2"][front], kind="stable")]]
    rank = {i: r for r, i in enumerate(best, 1)}
    spread = [[rank[r[0]], r[1], r[2], r[3]] + [_pm(r[4 + 2 * k], r[5 + 2 * k]) for k in range(len(SPREAD))]
              for r in spread_rows(d, best)]
    limit_text = ", ".join(f"{k} <= {v:g}" for k, v in limits.items()) or "none"
    skipped = ", ".join(f"{n} {s}" for s, n in sorted(d.skipped.items())) or "none"
    cond_rows = [[j, label, float(d.weights[j])] for j, label in enumerate(d.conditions)]
    parts = [f"<h1>Sweep '{html.escape(spec.name)}'</h1>",
             f"<p>{html.escape(spec.description)}</p>",
             f"<p>{d.n} designs from {int(d.cases.sum())} cases with status ok (not used: {html.escape(skipped)}); "
             f"result <code>{html.escape(str(result))}</code>, ride_sim {html.escape(meta.get('ride_sim.version', '?'))}."
             f"</p><p>{html.escape(conditions_note(spec, d.aggregate))} Metrics skip each case's start-up window "
             "(column settle_s).</p>"
             + ("" if d.n else "<p><b>No case has status ok: there is no design to compare.</b></p>"),
             "<h2>Operating conditions</h2>", _table(["condition", "road, speed", "weight"], cond_rows),
             "<h2>Comfort against road holding and travel</h2><img src='pareto.png'>",
             f"<h2>Pareto front ({int(front.sum())} designs)</h2>",
             _table(axes + [LABELS[m] for m in OBJECTIVES], front_rows),
             f"<h2>Best designs under the limits ({html.escape(limit_text)}; aggregate: {html.escape(d.aggregate)})</h2>",
             _table(["rank"] + axes + [LABELS.get(c, c) for c in metric_cols], [[r] + row for r, row in
                                                                                 enumerate(best_rows, 1)])
             if best_rows else "<p>No design meets every limit.</p>",
             "<h3>Their spread over the road realisations (mean +- half-width of the 95 % confidence interval of the "
             "mean, per condition)</h3>",
             _table(["rank", "condition", "weight", "realisations"] + [LABELS[m] for m in SPREAD], spread)
             if spread else "<p>No design meets every limit.</p>",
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
            "ranking": best_designs(d, fit), "aggregate": d.aggregate, "note": conditions_note(spec, d.aggregate),
            "envelope": env_rows, "limits": limits, "designs_obj": d, "front": front}
