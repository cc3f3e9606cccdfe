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
    realisations: 4                        # road realisations per design (default 1)
    sampling: {method: grid}               # grid | lhs | sobol (with samples:, seed:)
    axes:
      links.seat.stiffness_n_m: [20000, 40000, 80000]            # values
      links.suspension.damping_n_s_m: {min: 500, max: 3000, count: 4, scale: log}  # a range
      controller: [passive, skyhook]
      controller.damping_n_s_m: [1500, 2500]                    # a controller key (every controller)
      road: [B, C, iso8608_D]                                    # road names or ISO 8608 classes
      speed_m_s: [10, 20, 30]
      model: [quarter_car, quarter_car_wan_schimmels]
    limits: {suspension_travel_peak_m: 0.08, tyre_load_ratio_peak: 1.0}   # for the report

Cases are numbered 0 .. n-1 in a fixed order (the axes in file order, a sampled point after
the listed axes, the realisation innermost), so a case's number names the same design in every
run of the same file: the results are keyed by it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..config import Section
from ..errors import ConfigError
from ..limits import MAX_STEPS

#: Axis kinds besides model and controller dotted keys.
NAMED_AXES = ("model", "road", "speed_m_s", "controller")
GAIN_PREFIX = "controller."
ISO_CLASSES = "ABCDEFGH"
METHODS = ("grid", "lhs", "sobol")
SCALES = ("linear", "log")
#: Result columns a limit may bound (see ride_sim.sweep.evaluate for their definitions).
LIMIT_COLUMNS = ("suspension_travel_peak_m", "tyre_load_ratio_peak", "liftoff_s", "actuator_force_peak_n",
                 "actuator_power_peak_w", "head_a_w_m_s2")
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
class Case:
    """One case: its number, its axis values (axis key -> value, plus ``realisation``), its scenario."""

    case_id: int
    values: dict[str, Any]
    scenario: Scenario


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

    # -- identity ---------------------------------------------------------------------------
    def canonical(self) -> dict:
        """Everything that decides the cases and their results, as plain JSON-able data."""
        return {
            "base": {k: (list(map(list, v)) if isinstance(v, tuple) else v) for k, v in self.base.__dict__.items()},
            "axes": [{"key": a.key, "kind": a.kind, "values": list(a.values) if a.values is not None else None,
                      "low": a.low, "high": a.high, "scale": a.scale, "count": a.count} for a in self.axes],
            "realisations": self.realisations, "method": self.method, "samples": self.samples,
            "sampling_seed": self.sampling_seed,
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
        return self.n_designs * self.realisations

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
                changes["speed_m_s"] = float(value)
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
                for r in range(self.realisations):
                    yield Case(case_id, {**ordered, "realisation": r}, self.scenario_for(ordered, r))
                    case_id += 1

    # -- what the sweep touches ---------------------------------------------------------------
    def axis_values(self, kind: str) -> list:
        """Every value the sweep gives a named axis (its base value when no axis varies it)."""
        for a in self.axes:
            if a.key == kind:
                return list(a.grid_values())
        return [getattr(self.base, kind)]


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
    return Scenario(
        model=sec.string("model"), model_set=_float_pairs(sec, "set"),
        road=_road_name(sec.raw("road"), sec, "road"), road_seed=sec.integer("road_seed", 1, minimum=0),
        speed_m_s=speed, controller=sec.string("controller", "passive"),
        controller_set=_float_pairs(sec, "controller_set"),
        duration_s=sec.positive("duration_s"), rate_hz=sec.positive("rate_hz", 1000.0),
        actuator_delay_steps=sec.integer("actuator_delay_steps", 1, minimum=1),
        tyre_lift_off=sec.boolean("tyre_lift_off", False), bump_stops=sec.boolean("bump_stops", False))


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


def parse_sweep(data: Any, *, source: str, text: str = "") -> SweepSpec:
    """A :class:`SweepSpec` from the loaded YAML (syntax and ranges only; see :func:`validate`)."""
    root = Section(data, source=source)
    name = root.string("name", Path(source).stem)
    description = root.string("description", "")
    base = _parse_base(s := root.section("base"))
    s.finish()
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
    axes_sec = root.section("axes")
    if not axes_sec.data:
        raise axes_sec.error(None, "no axes: nothing to sweep")
    axes = [_parse_axis(str(k), v, axes_sec, method) for k, v in axes_sec.data.items()]
    for k in axes_sec.data:
        axes_sec.raw(str(k))
    axes_sec.finish()
    if method != "grid" and not any(a.is_range for a in axes):
        raise ConfigError(f"sampling {method} needs at least one range axis ({{min:, max:}})", source=source,
                          key="axes")
    if "realisation" in {a.key for a in axes}:
        raise ConfigError("'realisation' is not an axis: give realisations: N", source=source, key="axes.realisation")
    lim = root.section("limits", {})
    limits = {}
    for k in lim.data:
        limits[str(k)] = lim.non_negative(str(k))
        if str(k) not in LIMIT_COLUMNS:
            raise lim.error(str(k), f"unknown limit (known: {', '.join(LIMIT_COLUMNS)})")
    root.finish()
    spec = SweepSpec(source, text, name, description, base, axes, realisations, method, samples, seed, limits)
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
