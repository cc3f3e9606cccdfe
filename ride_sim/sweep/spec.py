"""The sweep file: a base scenario, axes to vary, a sampling plan; checked before any work.

Format (``docs/SWEEPS.md`` has the full description)::

    name: seat_study                       # optional, default the file name
    description: ...                       # optional
    base:                                  # one scenario: every case starts from it
      model: quarter_car                   # shipped name or path
      set: {links.seat.damping_n_s_m: 900} # model overrides by dotted key (optional)
      road: iso8608_C                      # shipped name or path
      road_seed: 1                         # realisation r uses road seed road_seed + r
      speed_m_s: 20.0                      # optional: the road file's own speed otherwise
      controller: passive                  # shipped name or path
      controller_set: {}                   # controller overrides by dotted key (optional)
      duration_s: 10.0
      rate_hz: 1000.0
      actuator_delay_steps: 1
      tyre_lift_off: false
      bump_stops: false
      settle_s: 2.0                          # start-up window the metrics skip (default: SETTLE_ISO_S on an
                                             # ISO 8608 road that starts at its random height, else 0)
    conditions:                            # operating conditions: every design runs on every one
      road: {C: 0.7, D: 0.3}               # a list (equal weights) or value: weight
      speed_m_s: [10, 20, 30]              # crossed with the roads; a condition's weight is the product
      realisations: 4                      # road seeds per condition: road_seed + r (the same for every design)
    aggregate: mean                        # over conditions: mean (weighted) | worst | p90 (weighted percentile)
    sampling: {method: grid}               # grid | lhs | sobol (with samples:, seed:)
    axes:
      links.seat.stiffness_n_m: [20000, 40000, 80000]            # values
      links.suspension.damping_n_s_m: {min: 500, max: 3000, count: 4, scale: log}  # a range
      controller: [passive, skyhook]
      controller.damping_n_s_m: [1500, 2500]                    # a controller key (every controller)
      model: [quarter_car, quarter_car_wan_schimmels]
    limits: {suspension_travel_peak_m: 0.08, tyre_load_ratio_rms: 0.35}   # on the aggregate, for the report
    optimise: {objectives: [head_a_w_m_s2], trials: 50, seed: 0, batch: 4}  # `sweep optimise` only

Conditions are not design variables: the report ranks designs on the ``aggregate`` over them. A
file without ``conditions:`` (the older form) keeps working: ``road`` and ``speed_m_s`` under
``axes`` are then the conditions, crossed, with equal weights (:attr:`SweepSpec.legacy_conditions`
names them; the report says so), and ``realisations:`` is a top-level key.

Cases are numbered 0 .. n-1 in a fixed order (the design axes in file order, a sampled point after
the listed axes, then the condition, the realisation innermost). A case's number depends on the
whole file (a value added to an axis renumbers the cases after it), so the results are keyed by
the case's content instead: :func:`case_key` of its scenario (model and overrides, road, seed,
speed, controller and gains, duration, rate, options, start-up window) and the code version. A
grown file (more axis values, conditions or realisations) keeps the keys of the cases it had.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ride_sim import __version__
from ride_sim.core.config import Section
from ride_sim.core.errors import ConfigError
from ride_sim.app.limits import MAX_STEPS

#: Axis kinds besides model and controller dotted keys.
NAMED_AXES = ("model", "road", "speed_m_s", "controller")
#: What a condition sets (not design variables: the report aggregates over them).
CONDITION_KEYS = ("road", "speed_m_s")
#: ``aggregate:`` over conditions: a weighted mean, the worst condition, or a weighted percentile pNN.
AGGREGATES = ("mean", "worst", "pNN")
#: Default start-up window (s) on an ISO 8608 road that starts at its random height (fade_in_m 0):
#: the start is a step of the road's random height z(0) under a car at rest on z = 0. On the seed
#: quarter car its tyre-load peak rides on the wheel-hop mode (9.5 Hz, time constant 0.24 s: 2 s is
#: 8 of them) and its travel on the lightly damped body mode (0.88 Hz, zeta 0.08, 2.2 s: about one).
#: Measured (class D, 20 m/s, 8 seeds, the step's response alone): after 2 s the start's tyre-load
#: transient is at most 8 % of the rest's r.m.s. and moves the peak by 0.6 %, the travel transient at
#: most 43 % of the r.m.s. and still decaying (about 1 % of the window's r.m.s.); from t = 0 the peak
#: tyre load was up to 14 % higher (docs/SWEEPS.md). A study of travel r.m.s. on that car sets a
#: longer settle_s (3 time constants: 6.6 s).
SETTLE_ISO_S = 2.0
GAIN_PREFIX = "controller."
ISO_CLASSES = "ABCDEFGH"
METHODS = ("grid", "lhs", "sobol")
SCALES = ("linear", "log")
#: Result columns a limit may bound (see ride_sim.sweep.evaluate for their definitions).
LIMIT_COLUMNS = ("suspension_travel_peak_m", "suspension_travel_rms_m", "tyre_load_ratio_peak", "tyre_load_ratio_rms",
                 "liftoff_s", "actuator_force_peak_n", "actuator_power_peak_w", "head_a_w_m_s2")
#: Per-element metric columns a limit may bound too (e.g. ``link.seat.travel_peak_m``); the column must
#: be one of the sweep's result (checked by ``sweep check`` against its models).
ELEMENT_LIMIT = re.compile(r"^(link\.[^.]+\.travel_(peak|rms)_m|tyre\.[^.]+\.(load_ratio_(peak|rms)|liftoff_s)"
                           r"|actuator\.[^.]+\.(force_peak_n|power_peak_w)"
                           r"|seg\.[^.]+\.(peak_m_s2|a_w_m_s2|vdv_m_s1_75|mtvv_m_s2))$")
MAX_CASES = 100_000_000
MAX_SEED = 2**63 - 1  # road seeds are an int64 column
#: steps of one case (duration_s x rate_hz): the budget of one `simulate` run (a sweep has no
#: --allow-large: a case of a study is never larger than one default run)
MAX_CASE_STEPS = MAX_STEPS


@dataclass(frozen=True)
class Scenario:
    """Everything that defines one run (one case) of the sweep; hashable and picklable."""

    model: str
    model_set: tuple[tuple[str, float], ...]
    road: str
    road_seed: int
    speed_m_s: float | None
    controller: str
    controller_set: tuple[tuple[str, float], ...]
    duration_s: float
    rate_hz: float
    actuator_delay_steps: int
    tyre_lift_off: bool
    bump_stops: bool
    settle_s: float | None = None  # None: SETTLE_ISO_S on an ISO 8608 road starting at its height, else 0

    @property
    def system_key(self) -> "Scenario":
        """The scenario without the road seed: cases with the same key share one closed loop."""
        return replace(self, road_seed=0)

    @property
    def nonlinear(self) -> bool:
        return self.tyre_lift_off or self.bump_stops


@dataclass(frozen=True)
class Axis:
    """One axis: listed ``values``, or a range ``low`` .. ``high`` (``count`` points on a grid)."""

    key: str
    kind: str  # model, road, speed_m_s, controller, gain (controller key), model_key
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    scale: str = "linear"
    count: int | None = None

    @property
    def is_range(self) -> bool:
        return self.values is None

    @property
    def numeric(self) -> bool:
        return self.kind in ("speed_m_s", "gain", "model_key")

    @property
    def size(self) -> int:
        """Values on a grid (``count`` of a range, without building them)."""
        return len(self.values) if self.values is not None else int(self.count or 0)

    def grid_values(self) -> tuple:
        if self.values is not None:
            return self.values
        assert self.low is not None and self.high is not None and self.count is not None
        if self.scale == "log":
            return tuple(float(v) for v in np.geomspace(self.low, self.high, self.count))
        return tuple(float(v) for v in np.linspace(self.low, self.high, self.count))

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map points of [0, 1) (a QMC sample) onto the range."""
        assert self.low is not None and self.high is not None
        if self.scale == "log":
            return np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class Condition:
    """One operating condition: a road and speed (None: the base's), with its weight (the weights of a
    sweep sum to 1)."""

    road: str
    speed_m_s: float | None
    weight: float

    def label(self, keys: tuple[str, ...]) -> str:
        parts = []
        for k in (k for k in CONDITION_KEYS if k in keys):  # road first, whatever the file's order
            v = getattr(self, k)
            parts.append(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}")
        return ", ".join(parts) or "base"


def _scenario_blob(scn: Scenario) -> bytes:
    return json.dumps([__version__, *(list(map(list, v)) if isinstance(v, tuple) else v
                                      for v in scn.__dict__.values())], default=str).encode()


def case_key(scn: Scenario) -> str:
    """The content key of a case: 32 hex digits of BLAKE2b over the code version and ``scn``.

    Args:
        scn: the case's scenario (every field: the road seed, the start-up window, ...).

    Returns:
        The same string for the same scenario and ``ride_sim.__version__`` in any sweep file, in
        any position; a different one when anything that decides the case's row differs.
    """
    return hashlib.blake2b(_scenario_blob(scn), digest_size=16).hexdigest()


@dataclass(frozen=True)
class Case:
    """One case: its number, its axis values (axis key -> value, plus ``realisation``), its scenario.

    ``key`` is :func:`case_key` of the scenario (computed when not given).
    """

    case_id: int
    values: dict[str, Any]
    scenario: Scenario
    key: str = ""

    def __post_init__(self) -> None:
        if not self.key:
            object.__setattr__(self, "key", case_key(self.scenario))


@dataclass
class SweepSpec:
    """A checked sweep file."""

    source: str
    text: str
    name: str
    description: str
    base: Scenario
    axes: list[Axis]
    realisations: int
    method: str
    samples: int | None
    sampling_seed: int
    limits: dict[str, float] = field(default_factory=dict)
    conditions: list[Condition] = field(default_factory=list)
    condition_keys: tuple[str, ...] = ()     # what the conditions set (columns of the result)
    aggregate: str = "mean"
    legacy_conditions: tuple[str, ...] = ()  # axes of an older file taken as conditions
    optimise: Any = None  # ``optimise:``, an optimise.OptimiseSettings (not in the digest)

    def __post_init__(self) -> None:
        if not self.conditions:
            self.conditions = [Condition(self.base.road, self.base.speed_m_s, 1.0)]

    # -- identity ---------------------------------------------------------------------------
    def canonical(self) -> dict:
        """Everything that decides the cases and their results, as plain JSON-able data."""
        return {
            "base": {k: (list(map(list, v)) if isinstance(v, tuple) else v) for k, v in self.base.__dict__.items()},
            "axes": [{"key": a.key, "kind": a.kind, "values": list(a.values) if a.values is not None else None,
                      "low": a.low, "high": a.high, "scale": a.scale, "count": a.count} for a in self.axes],
            "realisations": self.realisations, "method": self.method, "samples": self.samples,
            "sampling_seed": self.sampling_seed,
            "conditions": [[c.road, c.speed_m_s, c.weight] for c in self.conditions],
            "condition_keys": list(self.condition_keys),
        }

    @property
    def digest(self) -> str:
        """SHA-256 of :meth:`canonical`: two files with the same digest give the same cases."""
        blob = json.dumps(self.canonical(), sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()

    # -- cases ------------------------------------------------------------------------------
    @property
    def axis_keys(self) -> list[str]:
        return [a.key for a in self.axes]

    def listed_axes(self) -> list[Axis]:
        """Axes crossed as a full grid: all of them on a grid; the listed ones for lhs / sobol."""
        return self.axes if self.method == "grid" else [a for a in self.axes if not a.is_range]

    def sampled_axes(self) -> list[Axis]:
        return [] if self.method == "grid" else [a for a in self.axes if a.is_range]

    def sampled_points(self) -> np.ndarray:
        """(samples, len(sampled_axes())) values of the sampled axes (lhs / sobol), seeded."""
        axes = self.sampled_axes()
        if not axes:
            return np.zeros((1, 0))
        from scipy.stats import qmc

        d = len(axes)
        if self.method == "lhs":
            unit = qmc.LatinHypercube(d=d, seed=self.sampling_seed).random(self.samples)
        else:
            assert self.samples is not None
            unit = qmc.Sobol(d=d, scramble=True, seed=self.sampling_seed).random_base2(int(math.log2(self.samples)))
        return np.column_stack([a.from_unit(unit[:, j]) for j, a in enumerate(axes)])

    @property
    def n_designs(self) -> int:
        n = math.prod(a.size for a in self.listed_axes())
        return n * (self.samples if self.sampled_axes() else 1)

    @property
    def n_cases(self) -> int:
        return self.n_designs * len(self.conditions) * self.realisations

    def condition_values(self, c: int) -> dict[str, Any]:
        """The values condition ``c`` gives its keys (the result's condition columns)."""
        cond = self.conditions[c]
        return {k: getattr(cond, k) for k in self.condition_keys}

    def row_values(self, row: dict[str, Any]) -> dict[str, Any]:
        """A result row's design and condition values (what :meth:`scenario_for` takes)."""
        return {k: row[k] for k in self.axis_keys + list(self.condition_keys)}

    def scenario_for(self, values: dict[str, Any], realisation: int) -> Scenario:
        """The base scenario with the axis ``values`` applied, for road realisation ``realisation``."""
        s = self.base
        model_set = dict(s.model_set)
        controller_set = dict(s.controller_set)
        changes: dict[str, Any] = {}
        for key, value in values.items():
            kind = _axis_kind(key)
            if kind == "model_key":
                model_set[key] = float(value)
            elif kind == "gain":
                controller_set[key[len(GAIN_PREFIX):]] = float(value)
            elif kind == "speed_m_s":
                changes["speed_m_s"] = None if value is None else float(value)
            else:
                changes[kind] = value
        return replace(s, model_set=tuple(sorted(model_set.items())),
                       controller_set=tuple(sorted(controller_set.items())),
                       road_seed=s.road_seed + int(realisation), **changes)

    def iter_cases(self) -> Iterator[Case]:
        """Every case, in case order (lazily: a study of millions of cases is never a list)."""
        listed = self.listed_axes()
        sampled = self.sampled_axes()
        points = self.sampled_points() if sampled else None
        n_points = points.shape[0] if points is not None else 1
        case_id = 0
        for combo in itertools.product(*(a.grid_values() for a in listed)):
            base_values = dict(zip((a.key for a in listed), combo))
            for p in range(n_points):
                values = dict(base_values)
                if points is not None:
                    values.update({a.key: float(points[p, j]) for j, a in enumerate(sampled)})
                ordered = {k: values[k] for k in self.axis_keys}
                for c, cond in enumerate(self.conditions):
                    at = {**ordered, **self.condition_values(c)}
                    scn = self.scenario_for(ordered, 0)
                    scn = replace(scn, road=cond.road, speed_m_s=cond.speed_m_s if cond.speed_m_s is not None
                                  else scn.speed_m_s)
                    for r in range(self.realisations):
                        one = replace(scn, road_seed=self.base.road_seed + r)
                        yield Case(case_id, {**at, "condition": c, "weight": cond.weight, "realisation": r},
                                   one, case_key(one))
                        case_id += 1

    def iter_keys(self) -> Iterator[str]:
        """:attr:`Case.key` of every case, in case order."""
        for case in self.iter_cases():
            yield case.key

    # -- what the sweep touches ---------------------------------------------------------------
    def axis_values(self, kind: str) -> list:
        """Every value the sweep gives a named axis or condition key (its base value when none varies it)."""
        if kind in self.condition_keys:
            return list(dict.fromkeys(getattr(c, kind) for c in self.conditions))
        for a in self.axes:
            if a.key == kind:
                return list(a.grid_values())
        return [getattr(self.base, kind)]


def is_limit_key(key: str) -> bool:
    """A column a limit may bound: a summary (:data:`LIMIT_COLUMNS`) or a per-element metric (:data:`ELEMENT_LIMIT`)."""
    return key in LIMIT_COLUMNS or bool(ELEMENT_LIMIT.match(key))


def _axis_kind(key: str) -> str:
    if key in NAMED_AXES:
        return key
    if key.startswith(GAIN_PREFIX):
        return "gain"
    return "model_key"


def _float_pairs(sec: Section, name: str) -> tuple[tuple[str, float], ...]:
    sub = sec.section(name, {})
    return tuple(sorted((str(k), sub.number(str(k))) for k in sub.data))


def _road_name(value: Any, sec: Section, name: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise sec.error(name, f"expected a road name or an ISO 8608 class A-H, got {value!r}")
    return f"iso8608_{value.upper()}" if len(value) == 1 and value.upper() in ISO_CLASSES else value


def _parse_base(sec: Section) -> Scenario:
    speed = sec.raw("speed_m_s", None)
    if speed is not None:
        speed = sec.positive("speed_m_s")
    settle = sec.raw("settle_s", None)
    if settle is not None:
        settle = sec.non_negative("settle_s")
    return Scenario(
        model=sec.string("model"), model_set=_float_pairs(sec, "set"),
        road=_road_name(sec.raw("road"), sec, "road"), road_seed=sec.integer("road_seed", 1, minimum=0),
        speed_m_s=speed, controller=sec.string("controller", "passive"),
        controller_set=_float_pairs(sec, "controller_set"),
        duration_s=sec.positive("duration_s"), rate_hz=sec.positive("rate_hz", 1000.0),
        actuator_delay_steps=sec.integer("actuator_delay_steps", 1, minimum=1),
        tyre_lift_off=sec.boolean("tyre_lift_off", False), bump_stops=sec.boolean("bump_stops", False),
        settle_s=settle)


def _weighted_values(raw: Any, sec: Section, key: str) -> list[tuple[Any, float]]:
    """A condition key's values and weights: a list (equal weights) or a mapping value -> weight."""
    where = sec.key(key)
    if isinstance(raw, list):
        pairs = [(v, 1.0) for v in raw]
    elif isinstance(raw, dict):
        pairs = []
        for v, w in raw.items():
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w) and w > 0):
                raise ConfigError(f"the weight of {v!r} must be a positive number, got {w!r}", source=sec.source,
                                  key=where)
            pairs.append((v, float(w)))
    else:
        raise ConfigError(f"expected a list of values or a mapping value: weight, got {raw!r}", source=sec.source,
                          key=where)
    if not pairs:
        raise ConfigError("empty list of values", source=sec.source, key=where)
    out = []
    for v, w in pairs:
        if key == "road":
            v = _road_name(v, sec, key)
        else:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"speeds must be positive numbers, got {v!r}", source=sec.source, key=where)
            v = float(v)
        out.append((v, w))
    values = [v for v, _ in out]
    if len(set(values)) != len(values):
        raise ConfigError(f"repeated value in {values!r}", source=sec.source, key=where)
    return out


def _crossed(base: Scenario, given: dict[str, list[tuple[Any, float]]]) -> list[Condition]:
    """The conditions of crossed condition keys (the first key outermost), weights multiplied and normalised."""
    keys = list(given)
    raw = []
    for combo in itertools.product(*(given[k] for k in keys)):
        at = {k: v for k, (v, _) in zip(keys, combo)}
        raw.append((at.get("road", base.road), at.get("speed_m_s", base.speed_m_s), math.prod(w for _, w in combo)))
    total = sum(w for _, _, w in raw)
    return [Condition(r, v, w / total) for r, v, w in raw]


def _parse_conditions(sec: Section, base: Scenario) -> tuple[list[Condition], tuple[str, ...], int]:
    """``conditions:``: crossed ``road`` / ``speed_m_s`` (lists or value: weight), or an explicit ``list`` of
    ``{road, speed_m_s, weight}``; and ``realisations`` (road seeds per condition)."""
    realisations = sec.integer("realisations", 1, minimum=1)
    explicit = sec.raw("list", None)
    given = {k: _weighted_values(sec.raw(k), sec, k) for k in CONDITION_KEYS if sec.has(k)}
    if explicit is not None:
        if given:
            raise sec.error("list", f"give either list: or {', '.join(given)}:, not both")
        if not isinstance(explicit, list) or not explicit:
            raise sec.error("list", f"expected a list of {{road:, speed_m_s:, weight:}}, got {explicit!r}")
        raw, keys = [], set()
        for i, item in enumerate(explicit):
            if not isinstance(item, dict):
                raise sec.error("list", f"item {i}: expected {{road:, speed_m_s:, weight:}}, got {item!r}")
            one = Section(item, source=sec.source, prefix=f"{sec.key('list')}[{i}]")
            road = _road_name(one.raw("road"), one, "road") if one.has("road") else base.road
            speed = one.positive("speed_m_s") if one.has("speed_m_s") else base.speed_m_s
            keys.update(k for k in CONDITION_KEYS if one.has(k))
            raw.append((road, speed, one.positive("weight", 1.0)))
            one.finish()
        if len({(r, v) for r, v, _ in raw}) != len(raw):
            raise sec.error("list", "a condition is listed twice")
        total = sum(w for _, _, w in raw)
        conditions = [Condition(r, v, w / total) for r, v, w in raw]
        ordered = tuple(k for k in CONDITION_KEYS if k in keys)
    else:
        if not given:
            raise sec.error(None, "no road: or speed_m_s: (or list:): give the operating conditions")
        conditions = _crossed(base, given)
        ordered = tuple(k for k in CONDITION_KEYS if k in given)
    sec.finish()
    return conditions, ordered, realisations


def aggregate_name(value: Any) -> str | None:
    """``mean``, ``worst`` or ``pNN`` (0 < NN <= 100, e.g. ``p90``) from a spec or option value; None if not one."""
    text = value.strip().lower() if isinstance(value, str) else None
    if text in ("mean", "worst"):
        return text
    if text and text.startswith("p"):
        try:
            q = float(text[1:])
        except ValueError:
            return None
        if 0 < q <= 100:
            return f"p{q:g}"
    return None


def _parse_aggregate(root: Section) -> str:
    value = root.raw("aggregate", "mean")
    name = aggregate_name(value)
    if name is None:
        raise root.error("aggregate", f"expected mean, worst or a percentile such as p90 (0 < q <= 100), got {value!r}")
    return name


def _parse_axis(key: str, raw: Any, axes: Section, method: str) -> Axis:
    kind = _axis_kind(key)
    where = axes.key(key)
    src = axes.source
    if not key or key != key.strip() or key.endswith(".") or ".." in key:
        raise ConfigError("not an axis key", source=src, key=where)
    if kind == "gain" and len(key) == len(GAIN_PREFIX):
        raise ConfigError("a controller key needs a dotted key after 'controller.'", source=src, key=where)
    if isinstance(raw, list):
        if not raw:
            raise ConfigError("empty list of values", source=src, key=where)
        if kind in ("model", "controller"):
            values = tuple(raw)
            if not all(isinstance(v, str) and v.strip() for v in values):
                raise ConfigError(f"expected names, got {raw!r}", source=src, key=where)
        elif kind == "road":
            values = tuple(_road_name(v, axes, key) for v in raw)
        else:
            values = []
            for v in raw:
                if isinstance(v, str):
                    try:
                        v = float(v)
                    except ValueError:
                        pass
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f"expected finite numbers, got {v!r}", source=src, key=where)
                if kind == "speed_m_s" and not v > 0:
                    raise ConfigError(f"speeds must be positive, got {v!r}", source=src, key=where)
                values.append(float(v))
            values = tuple(values)
        if len(set(values)) != len(values):
            raise ConfigError(f"repeated value in {list(values)!r}", source=src, key=where)
        return Axis(key, kind, values=values)
    if isinstance(raw, dict):
        if kind in ("model", "controller", "road"):
            raise ConfigError("a named axis takes a list of names, not a range", source=src, key=where)
        sec = Section(raw, source=src, prefix=where)
        low, high = sec.number("min"), sec.number("max")
        scale = sec.string("scale", "linear", choices=SCALES)
        count = sec.integer("count", None, minimum=1) if sec.raw("count", None) is not None else None
        sec.finish()
        if not high > low:
            raise ConfigError(f"max must be above min (got {low:g} .. {high:g})", source=src, key=where)
        if (scale == "log" or kind == "speed_m_s") and not low > 0:
            raise ConfigError(f"min must be positive here, got {low:g}", source=src, key=where)
        if method == "grid" and count is None:
            raise ConfigError("a range on a grid needs count: (or use sampling method lhs or sobol)",
                              source=src, key=where)
        return Axis(key, kind, low=low, high=high, scale=scale, count=count)
    raise ConfigError(f"expected a list of values or a range {{min:, max:}}, got {raw!r}", source=src, key=where)


# -- the optimise: section (`sweep optimise`; parsed with the spec, so `sweep check` checks it) --
#: ``optimise.sampler``: Optuna's TPE (multivariate; multi-objective, constrained) or random search.
SAMPLERS = ("tpe", "random")
DEFAULT_OBJECTIVES = ("head_a_w_m_s2",)
DEFAULT_TRIALS = 50
DEFAULT_BATCH = 4
@dataclass(frozen=True)
class OptimiseSettings:
    """The ``optimise:`` section of a sweep file.

    Attributes:
        objectives: result columns aggregated over the conditions and minimised (one: a
            single-objective study; more: multi-objective).
        trials: number of trials (designs evaluated).
        seed: the sampler's seed; the same seed and batch give the same trials.
        batch: trials asked before any of them is told (run in parallel on the cluster).
        sampler: ``tpe`` or ``random``.
    """

    objectives: tuple[str, ...] = DEFAULT_OBJECTIVES
    trials: int = DEFAULT_TRIALS
    seed: int = 0
    batch: int = DEFAULT_BATCH
    sampler: str = "tpe"


def _objective_name(value: Any, sec: Section) -> str:
    if not isinstance(value, str) or not is_limit_key(value):
        raise sec.error(
            "objectives",
            f"unknown objective {value!r} (known: {', '.join(LIMIT_COLUMNS)}, or a "
            "per-element metric column such as link.seat.travel_peak_m)",
        )
    return value


def parse_settings(sec: Section) -> OptimiseSettings:
    """``optimise: {objectives: [...], trials: N, seed: S, batch: B, sampler: tpe}`` (every key
    optional); ConfigError naming the key for a bad value.

    Args:
        sec: the ``optimise`` section of the sweep file.

    Returns:
        The settings.

    Raises:
        ConfigError: an unknown key, objective or sampler, a count below 1, a repeated objective.
    """
    raw = sec.raw("objectives", list(DEFAULT_OBJECTIVES))
    items = [raw] if isinstance(raw, str) else raw
    if not isinstance(items, list) or not items:
        raise sec.error("objectives", f"expected a metric name or a list of them, got {raw!r}")
    objectives = tuple(_objective_name(v, sec) for v in items)
    if len(set(objectives)) != len(objectives):
        raise sec.error("objectives", f"repeated objective in {list(objectives)!r}")
    settings = OptimiseSettings(
        objectives=objectives,
        trials=sec.integer("trials", DEFAULT_TRIALS, minimum=1),
        seed=sec.integer("seed", 0, minimum=0),
        batch=sec.integer("batch", DEFAULT_BATCH, minimum=1),
        sampler=sec.string("sampler", "tpe", choices=SAMPLERS),
    )
    sec.finish()
    return settings


def parse_sweep(data: Any, *, source: str, text: str = "") -> SweepSpec:
    """A :class:`SweepSpec` from the loaded YAML (syntax and ranges only; see :func:`validate`)."""
    root = Section(data, source=source)
    name = root.string("name", Path(source).stem)
    description = root.string("description", "")
    base = _parse_base(s := root.section("base"))
    s.finish()
    aggregate = _parse_aggregate(root)
    has_conditions = root.has("conditions")
    if has_conditions and root.has("realisations"):
        raise root.error("realisations", "with conditions:, give realisations as conditions.realisations")
    realisations = root.integer("realisations", 1, minimum=1)
    sampling = root.section("sampling", {"method": "grid"})
    method = sampling.string("method", "grid", choices=METHODS)
    samples = None
    if method != "grid":
        samples = sampling.integer("samples", minimum=1)
        if method == "sobol" and samples & (samples - 1):
            raise sampling.error("samples", f"sobol needs a power of 2 (balance of the sequence), got {samples}")
    seed = sampling.integer("seed", 0, minimum=0)
    sampling.finish()
    axes_sec = root.section("axes", {} if has_conditions else ...)
    if not axes_sec.data and not has_conditions:
        raise axes_sec.error(None, "no axes: nothing to sweep")
    axes = [_parse_axis(str(k), v, axes_sec, method) for k, v in axes_sec.data.items()]
    for k in axes_sec.data:
        axes_sec.raw(str(k))
    axes_sec.finish()
    if method != "grid" and not any(a.is_range for a in axes):
        raise ConfigError(f"sampling {method} needs at least one range axis ({{min:, max:}})", source=source,
                          key="axes")
    for reserved in ("realisation", "condition", "weight", "settle_s"):
        if reserved in {a.key for a in axes}:
            raise ConfigError(f"'{reserved}' is not an axis (a column of the result)", source=source,
                              key=f"axes.{reserved}")
    legacy: tuple[str, ...] = ()
    condition_keys: tuple[str, ...] = ()
    conditions: list[Condition] = []
    if has_conditions:
        conditions, condition_keys, realisations = _parse_conditions(root.section("conditions"), base)
        for a in axes:
            if a.key in CONDITION_KEYS:
                raise ConfigError(f"{a.key} is an operating condition, not a design variable: give it under "
                                  f"conditions.{a.key}", source=source, key=f"axes.{a.key}")
    else:  # the older form: road and speed axes are the conditions, crossed, with equal weights
        moved = [a for a in axes if a.key in CONDITION_KEYS]
        if moved:
            legacy = condition_keys = tuple(a.key for a in moved)  # in file order, the first outermost
            for a in moved:
                if a.is_range and a.count is None:
                    raise ConfigError(f"{a.key} is an operating condition, not a sampled design variable: give its "
                                      f"values under conditions.{a.key}", source=source, key=f"axes.{a.key}")
            conditions = _crossed(base, {a.key: [(v, 1.0) for v in a.grid_values()] for a in moved})
            axes = [a for a in axes if a.key not in CONDITION_KEYS]
    lim = root.section("limits", {})
    limits = {}
    for k in lim.data:
        limits[str(k)] = lim.non_negative(str(k))
        if not is_limit_key(str(k)):
            raise lim.error(str(k), f"unknown limit (known: {', '.join(LIMIT_COLUMNS)}, or a per-element metric "
                                    "column such as link.seat.travel_peak_m)")
    optimise = None
    if root.has("optimise"):  # `sweep optimise`'s settings, checked here: `sweep check` checks them
        optimise = parse_settings(root.section("optimise"))
    root.finish()
    spec = SweepSpec(source, text, name, description, base, axes, realisations, method, samples, seed, limits,
                     conditions, condition_keys, aggregate, legacy, optimise)
    if spec.n_cases > MAX_CASES:
        raise ConfigError(f"{spec.n_cases:,} cases, more than the limit of {MAX_CASES:,} a sweep", source=source,
                          key="axes")
    if base.road_seed + realisations - 1 > MAX_SEED:
        raise ConfigError(f"with {realisations} realisation(s) the road seeds reach {base.road_seed + realisations - 1:,}, "
                          f"above {MAX_SEED:,} (the result's 64-bit road_seed column)", source=source,
                          key="base.road_seed")
    steps = base.duration_s * base.rate_hz
    if not steps <= MAX_CASE_STEPS:
        raise ConfigError(f"{steps:,.0f} steps a case ({base.duration_s:g} s at {base.rate_hz:g} Hz), more than the "
                          f"limit of {MAX_CASE_STEPS:,} steps a case (each case's outputs are held in memory)",
                          source=source, key="base.duration_s")
    return spec
