"""Ride-comfort optimisation of PID gains and passive parameters.

:func:`optimise_pid` and :func:`optimise_passive` minimise the ISO 2631-1 Wk-weighted r.m.s.
acceleration of a target (head by default) over a set of seeded ISO 8608 road realisations
(realisation i: seed ``seed + i``), subject to the limits of :class:`Limits` entered as
penalties (:func:`penalty_cost`); a closed loop with spectral radius >= 1 is refused. Each
candidate is simulated as one discrete LTI system for all realisations at once
(:mod:`ride_controller.closed_loop`), and the best is re-run through
:func:`ride_sim.core.engine.simulate` and compared. Where candidates are evaluated is the
caller's choice (``evaluate_candidates``; the default evaluates them here, in order, through
:func:`pid_candidate_figures` / :func:`passive_candidate_figures`). The method in full:
ride_controller/README.md, "Tuning".
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import scipy.optimize

from ride_sim.core import config as cfg
from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import whole_number
from ride_sim.core.model import Model, build_model

from ride_controller.closed_loop import (
    DiscretePlant,
    build_closed_loop,
    check_stable,
    discrete_plant,
    integrating_loops,
    stability,
)
from ride_controller.loader import build_controller
from ride_controller.pid import PIDController, PIDGains
from ride_controller.ziegler_nichols import with_gains

Weighting = Callable[[np.ndarray, float], np.ndarray]


def wk_weighting() -> Weighting:
    """ISO 2631-1 Wk along the last axis, from :mod:`ride_sim.core.iso2631`."""
    try:
        from ride_sim.core.iso2631 import weight
    except ModuleNotFoundError as exc:  # pragma: no cover - depends on the checkout
        raise ConfigError(
            "ride_sim.core.iso2631 is not available; pass weighting= explicitly"
        ) from exc
    return lambda x, fs: weight(x, fs, "Wk")


# ----------------------------------------------------------------------------------------------
# Evaluation scenario


@dataclass
class Limits:
    """Constraint limits of the optimisation (m, N, N/s; None: not constrained). Defaults [A].

    - peak suspension travel 80 mm: the compression clearance to the bump stop of the shipped
      models;
    - r.m.s. suspension travel 80 / 3 = 26.7 mm: three sigma inside that clearance;
    - r.m.s. dynamic tyre load ratio 1/3: three sigma before a tyre unloads (lift-off);
    - peak actuator force and slew rate: the actuators' own limits (None here = from the model),
      which also keeps the linear evaluation exact;
    - peak dynamic seat travel (seat link deflection): off by default; ``tune passive`` sets 50 mm,
      a typical suspension-seat stroke, since a seat softened without it "isolates" by travelling
      (and sagging statically) far more than any seat can.
    """

    travel_peak_m: float | None = 0.08
    travel_rms_m: float | None = 0.08 / 3.0
    tyre_load_rms: float | None = 1.0 / 3.0
    force_peak_n: float | None = None
    force_rate_n_s: float | None = None
    seat_travel_peak_m: float | None = None


LIMIT_LABELS = {
    "travel_peak_m": ("peak suspension travel", "m"),
    "travel_rms_m": ("RMS suspension travel", "m"),
    "tyre_load_rms": ("RMS dynamic tyre load ratio", ""),
    "force_peak_n": ("peak actuator force", "N"),
    "force_rate_n_s": ("peak actuator slew rate", "N/s"),
    "seat_travel_peak_m": ("peak seat travel", "m"),
}


def target_output(model: Model, target: str) -> str:
    """The output whose Wk a_w is minimised: ``head``, ``seat``, a body name or an output name."""
    if target in model.output_names:
        return target
    bodies = {b.name: b for b in model.bodies}
    if target in bodies:
        return f"{target}.z.acc"
    if target == "seat":
        seats = [b.name for b in model.bodies if b.group == "seat"]
        if seats:
            return f"{seats[0]}.z.acc"
    raise ConfigError(
        f"unknown target '{target}' (a body: {', '.join(bodies)}; or an output name)",
        source="argument",
        key="--target",
    )


@dataclass
class Scenario:
    """Roads, rate, delay, target and limits shared by every candidate of one optimisation."""

    model: Model
    rate_hz: float
    duration_s: float
    road: np.ndarray  # (n_real, 2 n_contacts, n_t): z then dz/dt
    road_description: str
    target: str
    limits: Limits
    weighting: Weighting
    actuator_delay_steps: int = 1
    seeds: tuple[int, ...] = ()

    @property
    def t_s(self) -> np.ndarray:
        """The sample times, s: shape (n_t,)."""
        return np.arange(self.road.shape[-1]) / self.rate_hz

    def describe(self) -> str:
        """One line: the road, its realisations, seeds, rate and target."""
        seeds = f"seeds {self.seeds[0]}..{self.seeds[-1]}" if self.seeds else ""
        return (
            f"{self.road_description}, {self.road.shape[0]} realisation(s) x {self.duration_s:g} s "
            f"{seeds}, "
            f"{self.rate_hz:g} Hz, actuator delay {self.actuator_delay_steps}"
        )


def road_batch(
    road: Any, t_s: np.ndarray, model: Model, n_realisations: int, seed: int
) -> np.ndarray:
    """(n_real, 2 n_contacts, n_t) road input for ``model``'s contacts."""
    if hasattr(road, "sample_batch"):
        z, vz = road.sample_batch(t_s, model.contacts, n_realisations, seed)
    else:
        z, vz = road.sample(t_s, model.contacts)
        z = np.repeat(z[np.newaxis], n_realisations, axis=0)
        vz = np.repeat(vz[np.newaxis], n_realisations, axis=0)
    return np.concatenate([z, vz], axis=1)


def load_road_with_fade(
    name_or_path: str, *, fade_in_m: float | None, speed_m_s: float | None
) -> Any:
    """A road by name or path; ``fade_in_m`` overrides a random road's fade-in (ISO 8608 roads)."""
    from ride_road import build_road

    data, path = cfg.load("roads", name_or_path)
    if fade_in_m is not None and data.get("type") == "iso8608":
        data = dict(data)
        data["fade_in_m"] = float(fade_in_m)
    return build_road(data, source=str(path), speed_m_s=speed_m_s)


def make_scenario(
    model: Model,
    *,
    road: str | Any = "iso8608_C",
    rate_hz: float = 1000.0,
    duration_s: float = 10.0,
    n_realisations: int = 4,
    seed: int = 0,
    target: str = "head",
    limits: Limits | None = None,
    weighting: Weighting | None = None,
    actuator_delay_steps: int = 1,
    fade_in_m: float | None = 20.0,
    speed_m_s: float | None = None,
) -> Scenario:
    """The scenario a tuning run optimises on: a model, its road realisations, target and limits.

    Defaults [A]: ISO 8608 class C (shipped ``iso8608_C``, 20 m/s) with a 20 m fade-in (so the
    plant, which starts at rest on z = 0, is not kicked by the road's random initial elevation),
    4 realisations x 10 s (seeds 0..3), 1 kHz, one-sample actuator delay, target the head.

    Raises:
        ConfigError: an unknown road or target, a value out of range.
    """
    if isinstance(road, str):
        desc = f"{road}"
        road_obj = load_road_with_fade(road, fade_in_m=fade_in_m, speed_m_s=speed_m_s)
    else:
        road_obj = road
        desc = getattr(road, "description", type(road).__name__)
    n_t = int(round(duration_s * rate_hz))
    t = np.arange(n_t) / rate_hz
    r = road_batch(road_obj, t, model, n_realisations, seed)
    limits = limits or Limits()
    if fade_in_m and isinstance(road, str):
        desc += f" (fade-in {fade_in_m:g} m)"
    return Scenario(
        model,
        float(rate_hz),
        float(duration_s),
        r,
        desc,
        target_output(model, target),
        limits,
        weighting or wk_weighting(),
        actuator_delay_steps,
        tuple(range(seed, seed + n_realisations)),
    )


@dataclass
class Figures:
    """What one candidate achieves on a scenario (combined over the realisations)."""

    target_aw: float  # Wk r.m.s. of the target, m/s^2: sqrt(mean over realisations of a_w^2)
    target_peak: float  # peak |a| of the target (unweighted), m/s^2
    seat_aw: float | None
    body_aw: float | None
    travel_peak_m: float
    travel_rms_m: float
    tyre_load_rms: float
    force_peak_n: float
    force_rate_n_s: float
    spectral_radius: float
    per_realisation_aw: np.ndarray
    seat_travel_peak_m: float = 0.0

    def violations(
        self, limits: Limits, model: Model, actuators: Sequence[str]
    ) -> dict[str, float]:
        """V = max(0, value / limit - 1) for every active limit, by limit name."""
        out = {}
        for key in LIMIT_LABELS:
            lim = effective_limit(limits, key, model, actuators)
            if lim is None:
                continue
            value = getattr(self, key)
            out[key] = max(0.0, value / lim - 1.0) if lim > 0 else (0.0 if value == 0 else math.inf)
        return out


def effective_limit(
    limits: Limits, key: str, model: Model, actuators: Sequence[str]
) -> float | None:
    """Limit ``key`` of ``limits``; for the actuator force and rate, None means the actuators' own.

    Returns:
        The limit (m, N, N/s), or None: not constrained.
    """
    value = getattr(limits, key)
    if value is not None or key not in ("force_peak_n", "force_rate_n_s"):
        return value
    if not actuators:
        return None
    acts = {a.name: a for a in model.actuators}
    if key == "force_peak_n":
        return min(acts[a].force_limit_n for a in actuators)
    return min(acts[a].rate_limit_n_s for a in actuators)


def _metric_outputs(model: Model, target: str, actuators: Sequence[str]) -> dict[str, list[str]]:
    seats = [f"{b.name}.z.acc" for b in model.bodies if b.group == "seat"]
    body = [f"{b.name}.z.acc" for b in model.bodies if b.group == "vehicle"]
    return {
        "target": [target],
        "seat": seats[:1],
        "body": body[:1],
        "travel": [f"{l.name}.deflection" for l in model.links if l.kind == "suspension"],
        "tyre": [f"{l.name}.load_ratio" for l in model.links if l.kind == "tyre"],
        "force": [f"actuator.{a}.force" for a in actuators],
        "seat_travel": [f"{l.name}.deflection" for l in model.links if l.kind == "seat"],
    }


def figures_from_outputs(
    scenario: Scenario, groups: Mapping[str, list[str]], y: Mapping[str, np.ndarray], rho: float
) -> Figures:
    """Figures from output arrays y[name] shaped (n_real, n_t)."""
    fs = scenario.rate_hz
    w = scenario.weighting

    def aw(name: str) -> tuple[float, np.ndarray]:
        a = w(y[name], fs)
        per = np.sqrt(np.mean(a * a, axis=-1))
        return float(np.sqrt(np.mean(per**2))), per

    target_aw, per = aw(groups["target"][0])
    seat_aw = aw(groups["seat"][0])[0] if groups["seat"] else None
    body_aw = aw(groups["body"][0])[0] if groups["body"] else None

    def peak(names: list[str]) -> float:
        return max((float(np.max(np.abs(y[n]))) for n in names), default=0.0)

    def rms(names: list[str]) -> float:
        return max((float(np.sqrt(np.mean(y[n] ** 2))) for n in names), default=0.0)

    forces = [y[n] for n in groups["force"]]
    rate = max((float(np.max(np.abs(np.diff(f, axis=-1)))) * fs for f in forces), default=0.0)
    return Figures(
        target_aw,
        peak(groups["target"]),
        seat_aw,
        body_aw,
        peak(groups["travel"]),
        rms(groups["travel"]),
        rms(groups["tyre"]),
        peak(groups["force"]),
        rate,
        rho,
        per,
        peak(groups["seat_travel"]),
    )


def evaluate_linear(
    scenario: Scenario,
    controller: Any = None,
    *,
    plant: DiscretePlant | None = None,
    model: Model | None = None,
) -> Figures:
    """Figures of a linear controller (or passive) from ONE batched LTI simulation of the loop.

    Raises ConfigError when the closed loop is unstable.
    """
    model = model or scenario.model
    plant = plant or discrete_plant(model, scenario.rate_hz)
    loop = build_closed_loop(plant, controller, actuator_delay_steps=scenario.actuator_delay_steps)
    rho = (
        check_stable(loop)
        if controller is not None and getattr(controller, "actuator_names", ())
        else stability(loop)[0]
    )
    actuators = list(getattr(controller, "actuator_names", ()) or ())
    groups = _metric_outputs(model, scenario.target, actuators)
    names = list(dict.fromkeys(n for g in groups.values() for n in g))
    out = loop.simulate(scenario.road, outputs=names, method="loop")
    y = {n: out[:, i, :] for i, n in enumerate(names)}
    return figures_from_outputs(scenario, groups, y, rho)


def evaluate_engine(
    scenario: Scenario, controller: Any = None, *, model: Model | None = None
) -> Figures:
    """The same figures from :func:`ride_sim.core.engine.simulate`, one realisation at a time.

    The check of the batched evaluation.
    """
    from ride_sim.core.engine import simulate

    model = model or scenario.model
    actuators = list(getattr(controller, "actuator_names", ()) or ())
    groups = _metric_outputs(model, scenario.target, actuators)
    names = list(dict.fromkeys(n for g in groups.values() for n in g))
    nc = len(model.contacts)
    collected: dict[str, list[np.ndarray]] = {n: [] for n in names}
    limited = 0
    for r in range(scenario.road.shape[0]):
        road = _ArrayRoad(scenario.road[r, :nc], scenario.road[r, nc:])
        res = simulate(
            model,
            road,
            controller,
            duration_s=scenario.duration_s,
            rate_hz=scenario.rate_hz,
            actuator_delay_steps=scenario.actuator_delay_steps,
        )
        limited += res.meta["limited_samples"]
        for n in names:
            collected[n].append(res.output(n))
    y = {n: np.array(v) for n, v in collected.items()}
    loop = build_closed_loop(
        model,
        controller,
        rate_hz=scenario.rate_hz,
        actuator_delay_steps=scenario.actuator_delay_steps,
    )
    fig = figures_from_outputs(
        scenario, groups, y, stability(loop, integrating_loops(controller))[0]
    )
    fig.limited_samples = limited  # type: ignore[attr-defined]
    return fig


class _ArrayRoad:
    """A pre-sampled road (the scenario's arrays) behind the ``sample`` interface of the engine."""

    description = "scenario road"

    def __init__(self, z: np.ndarray, vz: np.ndarray):
        self.z, self.vz = z, vz

    def sample(self, t_s: np.ndarray, contacts: Sequence[Any], hold_s: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        n = np.asarray(t_s).size  # (pre-sampled: hold_s was applied, or not, when sampled)
        return self.z[:, :n], self.vz[:, :n]


# ----------------------------------------------------------------------------------------------
# Optimisation


def penalty_cost(
    fig: Figures, passive: Figures, limits: Limits, model: Model, actuators: Sequence[str]
) -> float:
    """The cost J of a candidate: a_w / a_w,passive + 10 sum v_i + 100 sum v_i^2.

    v_i = max(0, g_i / limit_i - 1) over the active limits (:meth:`Figures.violations`).
    """
    v = np.array(list(fig.violations(limits, model, actuators).values()) or [0.0])
    return fig.target_aw / passive.target_aw + 10.0 * float(v.sum()) + 100.0 * float((v**2).sum())


@dataclass
class OptimisationResult:
    """What a tuning run found, and how it compares with passive and the engine.

    Attributes:
        kind: ``"pid"`` or ``"passive"``.
        scenario: what it was tuned on.
        passive: the passive vehicle's figures there.
        best: the best candidate's figures (batched LTI loop).
        engine: the best candidate re-run through the engine (None: not verified).
        parameters: flat parameter names -> values found.
        controller: the tuned controller (PID), or None.
        evaluations: candidates evaluated.
        elapsed_s: wall time, s.
        start_cost: cost of each start, by label.
        reference: a reference controller's figures (e.g. the base, seed, controller).
        reference_label: its label.
        held_out: the constraints on realisations not tuned on.
    """

    kind: str  # "pid" or "passive"
    scenario: Scenario
    passive: Figures
    best: Figures
    engine: Figures | None
    parameters: dict[str, float]  # flat names -> values
    controller: Any = None
    evaluations: int = 0
    elapsed_s: float = 0.0
    start_cost: dict[str, float] = field(default_factory=dict)
    reference: Figures | None = None  # e.g. the base (seed) controller
    reference_label: str = ""
    held_out: "HeldOutCheck | None" = None  # the constraints on realisations not tuned on

    @property
    def feasible(self) -> bool:
        """Whether the best candidate meets every active limit."""
        acts = list(getattr(self.controller, "actuator_names", ()) or ())
        return not any(
            v > 1e-9
            for v in self.best.violations(self.scenario.limits, self.scenario.model, acts).values()
        )

    def lines(self) -> list[str]:
        """The result as report lines: objective, figures against passive, limits."""
        sc = self.scenario
        acts = list(getattr(self.controller, "actuator_names", ()) or ())
        out = [
            f"{self.kind} optimisation on {sc.model.name}: minimise Wk a_w of {sc.target}",
            f"  road {sc.describe()}",
            f"  {self.evaluations} evaluations in {self.elapsed_s:.1f} s (batched linear loop)",
        ]
        out.append(
            "  parameters: " + ", ".join(f"{k} = {v:.6g}" for k, v in self.parameters.items())
        )
        cols = [("passive", self.passive)]
        if self.reference is not None:
            cols.append((self.reference_label, self.reference))
        cols.append(("tuned", self.best))
        if self.engine is not None:
            cols.append(("tuned (engine)", self.engine))
        head = f"  {'figure':32s}" + "".join(f"{c:>16s}" for c, _ in cols) + f"{'limit':>12s}"
        out.append(head)

        def row(
            label: str, key: str, scale: float = 1.0, unit: str = "", lim_key: str | None = None
        ) -> None:
            vals = []
            for _, f in cols:
                v = getattr(f, key)
                vals.append(f"{v * scale:16.4g}" if v is not None else f"{'-':>16s}")
            lim = effective_limit(sc.limits, lim_key, sc.model, acts) if lim_key else None
            out.append(
                f"  {label + (' ' + unit if unit else ''):32s}"
                + "".join(vals)
                + (f"{lim * scale:12.4g}" if lim is not None else f"{'':12s}")
            )

        row(f"Wk a_w {sc.target}", "target_aw", unit="m/s^2")
        row(f"peak |a| {sc.target}", "target_peak", unit="m/s^2")
        row("Wk a_w seat", "seat_aw", unit="m/s^2")
        row("Wk a_w body", "body_aw", unit="m/s^2")
        row("peak suspension travel", "travel_peak_m", 1000.0, "mm", "travel_peak_m")
        row("RMS suspension travel", "travel_rms_m", 1000.0, "mm", "travel_rms_m")
        row("RMS dynamic tyre load ratio", "tyre_load_rms", 1.0, "", "tyre_load_rms")
        row("peak actuator force", "force_peak_n", 1.0, "N", "force_peak_n")
        row("peak actuator slew rate", "force_rate_n_s", 1e-3, "kN/s", "force_rate_n_s")
        row("peak seat travel", "seat_travel_peak_m", 1000.0, "mm", "seat_travel_peak_m")
        row("spectral radius", "spectral_radius")
        change = 100.0 * (self.best.target_aw / self.passive.target_aw - 1.0)
        out.append(
            f"  Wk a_w of {sc.target}: {self.best.target_aw:.4g} m/s^2 vs passive "
            f"{self.passive.target_aw:.4g} "
            f"({change:+.1f} %); constraints {'met' if self.feasible else 'NOT met'}"
        )
        if self.engine is not None:
            dev = abs(self.engine.target_aw / self.best.target_aw - 1.0)
            lim = getattr(self.engine, "limited_samples", 0)
            out.append(
                f"  engine.simulate check: a_w differs by {dev:.2e} (relative); limited samples "
                f"{lim}"
            )
        if self.held_out is not None:
            out += ["  " + line for line in self.held_out.lines()]
        return out


@dataclass
class HeldOutCheck:
    """The tuned controller on road realisations it was not tuned on, one at a time.

    A constraint met on the tuning set (combined over its realisations) may fail on another
    realisation of the same road class: the figures here are per realisation, and every
    constraint reports its range and its worst excess over the limit.
    """

    scenario: Scenario  # the held-out realisations (seeds after the tuning set)
    per_realisation: list[Figures]
    actuators: list[str]

    def excess(self) -> dict[str, float]:
        """Worst value / limit - 1 over the held-out realisations, per active limit (<= 0: met)."""
        out = {}
        for key in LIMIT_LABELS:
            lim = effective_limit(self.scenario.limits, key, self.scenario.model, self.actuators)
            if lim is None or not lim > 0:
                continue
            out[key] = max(getattr(f, key) for f in self.per_realisation) / lim - 1.0
        return out

    @property
    def met(self) -> bool:
        """Whether every held-out realisation meets every active limit."""
        return all(v <= 1e-9 for v in self.excess().values())

    def lines(self) -> list[str]:
        """The check as report lines, one per realisation."""
        sc = self.scenario
        seeds = f"seeds {sc.seeds[0]}..{sc.seeds[-1]}" if sc.seeds else ""
        aw = [f.target_aw for f in self.per_realisation]
        out = [
            f"held out: {len(self.per_realisation)} realisation(s) not tuned on ({seeds}); Wk a_w "
            f"{sc.target} "
            f"{min(aw):.4g}..{max(aw):.4g} m/s^2"
        ]
        for key, worst in self.excess().items():
            label, unit = LIMIT_LABELS[key]
            lim = effective_limit(sc.limits, key, sc.model, self.actuators)
            vals = [getattr(f, key) for f in self.per_realisation]
            u = f" {unit}" if unit else ""
            verdict = (
                "met" if worst <= 1e-9 else f"NOT met, worst {100 * worst:+.1f} % over the limit"
            )
            out.append(
                f"  {label}: {min(vals):.4g}..{max(vals):.4g}{u} (limit {lim:.4g}): {verdict}"
            )
        out.append("held-out constraints " + ("met" if self.met else "NOT met"))
        return out


def held_out_check(scenario: Scenario, controller: Any, model: Model | None = None) -> HeldOutCheck:
    """Figures of ``controller`` on each realisation of ``scenario`` separately (batched LTI loop).

    ``model`` replaces the scenario's (a tuned passive model).
    """
    from dataclasses import replace

    if model is not None:
        scenario = replace(scenario, model=model)
    figures = []
    plant = discrete_plant(scenario.model, scenario.rate_hz)
    for r in range(scenario.road.shape[0]):
        one = replace(
            scenario,
            road=scenario.road[r : r + 1],
            seeds=scenario.seeds[r : r + 1] if scenario.seeds else (),
        )
        figures.append(evaluate_linear(one, controller, plant=plant))
    return HeldOutCheck(scenario, figures, list(getattr(controller, "actuator_names", ()) or ()))


def _asinh(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return np.arcsinh(np.asarray(x) / scale)


def _sinh(u: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return np.sinh(np.asarray(u)) * scale


def check_evaluations(max_evaluations: Any) -> int:
    """A budget of candidate evaluations is a whole number >= 1."""
    return whole_number(max_evaluations, "--max-evaluations", source="argument", minimum=1)


CandidateEvaluator = Callable[[Sequence[Any]], list["Figures | None"]]


def pid_candidate_figures(
    scenario: Scenario,
    base: PIDController,
    gains: Sequence[PIDGains],
    *,
    name: str,
    plant: DiscretePlant | None = None,
) -> Figures | None:
    """Figures of ``base`` with ``gains`` (one per loop) on ``scenario``; None when unstable."""
    try:
        return evaluate_linear(scenario, with_gains(base, gains, name=name), plant=plant)
    except ConfigError:
        return None


@dataclass
class PassiveProblem:
    """What turns a vector of passive parameter values into a model (and its controller)."""

    model_data: Mapping[str, Any]
    model_path: Any
    keys: list[str]
    base_overrides: Mapping[str, Any] | None = None
    controller_spec: Mapping | None = None
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)  # key -> (low, high)
    base_model: Model | None = None  # with base_overrides only

    def candidate(
        self, values: Sequence[float], rate_hz: float, actuator_delay_steps: int
    ) -> tuple[Model, Any]:
        """The model with passive parameter ``values`` (in ``names`` order) and its controller.

        Returns:
            (model, controller) at ``rate_hz`` with ``actuator_delay_steps``.
        """
        ov = dict(self.base_overrides or {})
        ov.update({k: float(v) for k, v in zip(self.keys, values)})
        m = build_model(
            self.model_data, source=str(self.model_path), path=self.model_path, overrides=ov
        )
        ctl = None
        if self.controller_spec is not None:
            ctl = build_controller(
                self.controller_spec,
                m,
                rate_hz,
                source="controller",
                actuator_delay_steps=actuator_delay_steps,
                check_stability=False,
            )
        return m, ctl


def passive_candidate_figures(
    scenario: Scenario, problem: PassiveProblem, values: Sequence[float]
) -> Figures | None:
    """Figures of the model with passive parameters ``values`` on ``scenario``; None: unstable."""
    m, ctl = problem.candidate(values, scenario.rate_hz, scenario.actuator_delay_steps)
    try:
        return evaluate_linear(scenario, ctl, model=m)
    except ConfigError:
        return None


def _evaluate_one(evaluate_candidates: CandidateEvaluator, candidate: Any) -> Figures | None:
    figures = evaluate_candidates([candidate])
    if len(figures) != 1:
        raise RuntimeError(
            f"the candidate evaluator returned {len(figures)} results for 1 candidate"
        )
    return figures[0]


def optimise_pid(
    scenario: Scenario,
    base: PIDController,
    *,
    starts: Sequence[Sequence[PIDGains]] | None = None,
    tie_loops: bool = False,
    max_evaluations: int = 400,
    verify: bool = True,
    name: str = "pid_tuned",
    progress: Callable[[str], None] | None = None,
    held_out: Scenario | None = None,
    evaluate_candidates: CandidateEvaluator | None = None,
    parallel_starts: bool = False,
) -> OptimisationResult:
    """Tune every loop's P, I, D of ``base`` (same measurements and actuators) on ``scenario``.

    Nelder-Mead from a few starts on asinh-scaled gains.

    Args:
        scenario: what to tune on.
        base: the controller whose loops are tuned.
        starts: the starting gains (one list of PIDGains per start; default: from ``base``).
        tie_loops: tune one set of gains shared by every loop.
        max_evaluations: candidates evaluated at most.
        verify: re-run the best through the engine.
        name: the tuned controller's name.
        progress: called with a line per start.
        held_out: check the constraints on those realisations too (see :class:`HeldOutCheck`).
        evaluate_candidates: takes a list of candidates (each a list of PIDGains, one per loop of
            ``base``) and returns their :func:`pid_candidate_figures` in order; default: here,
            serially.
        parallel_starts: the starts' Nelder-Mead runs wait on the evaluator at the same time (same
            result: each run depends only on its own costs, the best is picked in start order).

    Returns:
        The result.
    """
    check_evaluations(max_evaluations)
    t0 = time.time()
    model = scenario.model
    plant = discrete_plant(model, scenario.rate_hz)
    passive = evaluate_linear(scenario, None, plant=plant)
    if evaluate_candidates is None:

        def evaluate_candidates(candidates: Sequence[Any]) -> list[Figures | None]:
            return [
                pid_candidate_figures(scenario, base, g, name=name, plant=plant) for g in candidates
            ]

    n_loops = len(base.loops)
    groups = 1 if tie_loops else n_loops
    actuators = list(base.actuator_names)
    scale = np.ones(3 * groups)  # asinh scale: 1 N per unit; log-like above ~3
    evaluations = 0
    best: dict[str, Any] = {"cost": math.inf}

    def gains_of(u: np.ndarray) -> list[PIDGains]:
        g = _sinh(u, scale).reshape(groups, 3)
        per = [PIDGains(*map(float, g[0 if tie_loops else j])) for j in range(n_loops)]
        return per

    def take(record: list[tuple[float, list[PIDGains], Figures]]) -> None:
        """Take one run's evaluations, in order, into the best so far (first strict minimum)."""
        nonlocal evaluations
        evaluations += len(record)
        for c, gains, fig in record:
            if fig is not None and c < best["cost"]:
                best.update(cost=c, gains=gains, fig=fig)

    def cost_into(record: list) -> Callable[[np.ndarray], float]:
        def cost(u: np.ndarray) -> float:
            gains = gains_of(u)
            fig = _evaluate_one(evaluate_candidates, gains)
            c = (
                1e3
                if fig is None
                else penalty_cost(fig, passive, scenario.limits, model, actuators)
            )
            record.append((c, gains, fig))
            return c

        return cost

    if starts is None:
        seed_gains = [lp.gains for lp in base.loops]
        starts = [
            seed_gains,
            [PIDGains(1000.0, 10.0, 10.0)] * n_loops,
            [PIDGains(3000.0, 100.0, 1.0)] * n_loops,
        ]
    start_cost = {}
    per_start = max(50, max_evaluations // max(1, len(starts)))

    def run_start(s: list[PIDGains]) -> list:
        record: list = []
        cost = cost_into(record)
        u0 = _asinh(np.array([[g.p, g.i, g.d] for g in s]).ravel(), scale)
        cost(u0)
        simplex = np.vstack([u0] + [u0 + np.eye(u0.size)[k] * 1.0 for k in range(u0.size)])
        scipy.optimize.minimize(
            cost,
            u0,
            method="Nelder-Mead",
            options={"maxfev": per_start, "initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-6},
        )
        return record

    start_points = [list(s)[:groups] if tie_loops else list(s) for s in starts]
    if parallel_starts and len(start_points) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=len(start_points)) as pool:
            records = list(pool.map(run_start, start_points))
    else:
        records = None
    for i, s in enumerate(start_points):
        record = records[i] if records is not None else run_start(s)
        start_cost[f"start {i}: " + "; ".join(str(g) for g in s)] = record[0][0]
        take(record)
        if progress:
            progress(
                f"start {i}: best cost so far {best['cost']:.6f} after {evaluations} evaluations"
            )
    if "gains" not in best:
        raise ConfigError(
            "no start point gives a stable closed loop", source="argument", key="--base"
        )
    # polish from the best point
    polish: list = []
    cost = cost_into(polish)
    u_best = _asinh(np.array([[g.p, g.i, g.d] for g in best["gains"][:groups]]).ravel(), scale)
    scipy.optimize.minimize(
        cost,
        u_best,
        method="Nelder-Mead",
        options={
            "maxfev": per_start,
            "xatol": 1e-4,
            "fatol": 1e-7,
            "initial_simplex": np.vstack(
                [u_best] + [u_best + np.eye(u_best.size)[k] * 0.2 for k in range(u_best.size)]
            ),
        },
    )
    take(polish)
    ctl = with_gains(base, best["gains"], name=name)
    reference = evaluate_linear(scenario, base, plant=plant)
    engine = evaluate_engine(scenario, ctl) if verify else None
    params = {}
    for lp, g in zip(base.loops, best["gains"]):
        params.update({f"{lp.name}.p": g.p, f"{lp.name}.i": g.i, f"{lp.name}.d": g.d})
    check = held_out_check(held_out, ctl) if held_out is not None else None
    return OptimisationResult(
        "pid",
        scenario,
        passive,
        best["fig"],
        engine,
        params,
        ctl,
        evaluations,
        time.time() - t0,
        start_cost,
        reference,
        base.name,
        check,
    )


MAX_SEAT_SAG_M = 0.10


def default_passive_parameters(model: Model) -> dict[str, tuple[float, float]]:
    """[A] The passive parameters to tune, with their ranges.

    The seat link's stiffness and damping and every suspension link's damping, each between 0.2x
    and 5x its value in the model; the seat stiffness also at least the one that lets the seat sag
    MAX_SEAT_SAG_M (100 mm) under its static load (a softer seat "isolates" by sagging further than
    any seat can).
    """
    out = {}
    for i, link in enumerate(model.links):
        if link.kind == "seat":
            k_sag = float(model.static_link_forces_n[i]) / MAX_SEAT_SAG_M
            lo = max(0.2 * link.stiffness_n_m, k_sag)
            out[f"links.{link.name}.stiffness_n_m"] = (
                min(lo, link.stiffness_n_m),
                5.0 * link.stiffness_n_m,
            )
            out[f"links.{link.name}.damping_n_s_m"] = (
                0.2 * link.damping_n_s_m,
                5.0 * link.damping_n_s_m,
            )
    for link in model.links:
        if link.kind == "suspension":
            out[f"links.{link.name}.damping_n_s_m"] = (
                0.2 * link.damping_n_s_m,
                5.0 * link.damping_n_s_m,
            )
    return out


def current_value(model: Model, dotted: str) -> float:
    """The model specification's value at ``dotted`` (e.g. ``links.seat.stiffness_n_m``).

    Raises:
        ConfigError: no number there.
    """
    node: Any = model.spec
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError(f"no such model key '{dotted}'", source="argument", key="--param")
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise ConfigError(
            f"model key '{dotted}' is not a number ({node!r})", source="argument", key="--param"
        )
    return float(node)


def passive_problem(
    model_name: str,
    *,
    parameters: Mapping[str, tuple[float, float]] | None = None,
    base_overrides: Mapping[str, Any] | None = None,
    controller_spec: Mapping | None = None,
) -> PassiveProblem:
    """The :class:`PassiveProblem` of tuning ``parameters`` of the model ``model_name``.

    ``parameters`` default to :func:`default_passive_parameters`; ``base_overrides`` change the
    model first.
    """
    data, path = cfg.load("models", model_name)
    base_model = build_model(data, source=str(path), path=path, overrides=base_overrides)
    ranges = dict(parameters or default_passive_parameters(base_model))
    if not ranges:
        raise ConfigError(
            f"model '{base_model.name}' has no seat or suspension link to tune; give --param",
            source="argument",
            key="--param",
        )
    return PassiveProblem(
        data, path, list(ranges), base_overrides, controller_spec, ranges, base_model
    )


def optimise_passive(
    scenario: Scenario,
    model_name: str,
    *,
    parameters: Mapping[str, tuple[float, float]] | None = None,
    base_overrides: Mapping[str, Any] | None = None,
    controller_spec: Mapping | None = None,
    max_evaluations: int = 300,
    verify: bool = True,
    progress: Callable[[str], None] | None = None,
    held_out: Scenario | None = None,
    evaluate_candidates: CandidateEvaluator | None = None,
) -> OptimisationResult:
    """Tune passive model parameters (``{dotted key: (low, high)}``) on ``scenario``.

    ``evaluate_candidates`` takes a list of candidates (each an array of values of the tuned
    keys, in ``parameters``' order) and returns their :func:`passive_candidate_figures` in order;
    default: here, serially.

    ``controller_spec`` (a controller description) keeps a controller in the loop while the
    passive parameters change (it is rebuilt for every candidate model); None: passive.
    """
    check_evaluations(max_evaluations)
    t0 = time.time()
    problem = passive_problem(
        model_name,
        parameters=parameters,
        base_overrides=base_overrides,
        controller_spec=controller_spec,
    )
    parameters, keys = problem.ranges, problem.keys
    base_model = problem.base_model
    lo = np.log(np.array([parameters[k][0] for k in keys], dtype=float))
    hi = np.log(np.array([parameters[k][1] for k in keys], dtype=float))
    x_nominal = np.array([current_value(base_model, k) for k in keys])
    if np.any(~np.isfinite(lo)) or np.any(hi <= lo):
        raise ConfigError(
            "every --param range must be LOW:HIGH with 0 < LOW < HIGH",
            source="argument",
            key="--param",
        )
    evaluations = 0
    best: dict[str, Any] = {"cost": math.inf}
    if evaluate_candidates is None:

        def evaluate_candidates(candidates: Sequence[Any]) -> list[Figures | None]:
            return [passive_candidate_figures(scenario, problem, v) for v in candidates]

    def candidate(values: np.ndarray) -> tuple[Model, Any]:
        return problem.candidate(values, scenario.rate_hz, scenario.actuator_delay_steps)

    m_nominal, ctl_nominal = candidate(x_nominal)
    passive_fig = evaluate_linear(scenario, ctl_nominal, model=m_nominal)
    acts = list(getattr(ctl_nominal, "actuator_names", ())) if controller_spec is not None else []

    def cost(u: np.ndarray) -> float:
        nonlocal evaluations
        evaluations += 1
        values = np.exp(np.clip(u, lo, hi))
        fig = _evaluate_one(evaluate_candidates, values)
        if fig is None:
            return 1e3
        c = penalty_cost(fig, passive_fig, scenario.limits, scenario.model, acts)
        c += 10.0 * float(np.sum((u - np.clip(u, lo, hi)) ** 2))  # keep the simplex inside the box
        if c < best["cost"]:
            best.update(cost=c, values=values, fig=fig)
        return c

    u0 = np.clip(np.log(x_nominal), lo, hi)
    simplex = np.vstack([u0] + [u0 + np.eye(u0.size)[k] * 0.5 for k in range(u0.size)])
    scipy.optimize.minimize(
        cost,
        u0,
        method="Nelder-Mead",
        options={
            "maxfev": max_evaluations,
            "initial_simplex": simplex,
            "xatol": 1e-3,
            "fatol": 1e-6,
        },
    )
    if progress:
        progress(f"best cost {best['cost']:.6f} after {evaluations} evaluations")
    params = {k: float(v) for k, v in zip(keys, best["values"])}
    engine = None
    m_best, ctl_best = candidate(best["values"])
    if verify:
        engine = evaluate_engine(replace(scenario, model=m_best), ctl_best, model=m_best)
    check = held_out_check(held_out, ctl_best, m_best) if held_out is not None else None
    res = OptimisationResult(
        "passive",
        scenario,
        passive_fig,
        best["fig"],
        engine,
        params,
        ctl_best,
        evaluations,
        time.time() - t0,
        {},
        None,
        "",
        check,
    )
    res.nominal = {k: float(v) for k, v in zip(keys, x_nominal)}  # type: ignore[attr-defined]
    return res
