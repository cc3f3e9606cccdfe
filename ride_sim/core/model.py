"""Declarative vehicle + seated-human models: YAML description -> M, C, K and a state space.

One schema describes every model ride_sim ships (see ``config/models/`` and the README):

``bodies``
    ``name: {mass_kg: m}`` is a point mass with one vertical DOF ``name.z``. Adding
    ``pitch_inertia_kg_m2`` (and ``roll_inertia_kg_m2``) makes it a rigid body with DOFs
    ``name.pitch`` (and ``name.roll``); its reference point is its centre of gravity.
``contacts``
    ``name: {x_m, y_m}``: tyre contact points, where the road displacement enters.
``links``
    ``name: {lower: POINT, upper: POINT, stiffness_n_m, damping_n_s_m, kind}``: a linear
    spring and viscous damper in parallel. A POINT is a body name (its reference point), a
    mapping ``{body: name, x_m: .., y_m: ..}`` (an offset point on a rigid body) or
    ``road.<contact>``. ``kind`` is ``tyre`` (lower end on a road contact), ``suspension``,
    ``seat``, ``human`` or ``other``; a link may carry a ``bump_stop``.
``actuators``
    ``name: {lower: POINT, upper: POINT, force_limit_n, rate_limit_n_s, dynamics}``: a force between
    two points, positive pushing them apart (upper up, lower down). The limits act on the command.
    ``dynamics`` (default ``ideal``: the command acts at once) puts a lag between the commanded and
    the applied force, as states of the model (so of the exact ZOH plant): a preset
    (``hydraulic``, ``electromagnetic``: :data:`ACTUATOR_PRESETS`) or ``{type: first_order,
    time_constant_s}`` or ``{type: second_order, bandwidth_hz, damping_ratio}``. Then
    ``actuator.<name>.force`` is the applied force (a state), ``actuator.<name>.command`` the
    command, and a second-order lag adds ``actuator.<name>.force_rate``. ``semi_active`` (a
    preset, ``cdc`` or ``mr``: :data:`SEMI_ACTIVE_PRESETS`, or ``{c_min_n_s_m, c_max_n_s_m,
    response_time_s}``) makes the actuator a controllable damper, F = -c(t) * stroke rate: the
    linear model (controller design, stability) still sees a force input, and the plant
    realises the nearest force the damper can give (:class:`ride_sim.core.plant.Plant`).
``outputs``
    ``name: {point: POINT}``: an extra named point whose displacement, velocity and
    acceleration are outputs (for example the floor under the seat).
``parameters``
    ``name: value``: numbers that ``"${name}"`` strings anywhere else refer to (the seat
    position of the half car, for example). ``include`` lists part files merged in first.

Kinematics (small angles): a point at (x, y) on a rigid body moves by z + x*pitch + y*roll,
x positive forward, y positive left, pitch positive nose-up, roll positive left side up.

States are deviations from static equilibrium under gravity: x = [q, dq/dt]. Inputs are
``road.<contact>.z`` (m), ``road.<contact>.vz`` (m/s) and ``actuator.<name>.force`` (N). Output
names are listed by :attr:`Model.output_names`; see :func:`output_names_doc`.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ride_sim.core import config as cfg
from ride_sim.core.contact import Contact
from ride_sim.core.errors import ConfigError
from ride_sim.core.model_spec import expand_includes

GRAVITY_M_S2 = 9.80665
LINK_KINDS = ("tyre", "suspension", "seat", "human", "other")
BODY_GROUPS = ("vehicle", "wheel", "seat", "human")
_PARAM_RE = re.compile(r"^\$\{([A-Za-z_][A-Za-z0-9_]*)\}$")

#: The range a model's physical values must lie in (SI, inclusive). Wider than any vehicle or
#: human model (the shipped ones: masses 4-1,010 kg, stiffnesses 2,900-6.8e6 N/m, damping up to
#: 4,750 N s/m); a value outside is a typo or a unit mistake, which would otherwise come out later
#: as a misleading message (a 1e-30 kg body as an unstable passive loop, a 1e30 N/m tyre as a
#: rigid-body motion left unrestrained, through round-off in the stiffness matrix).
PLAUSIBLE_RANGES: dict[str, tuple[float, float, str]] = {
    "mass_kg": (1e-3, 1e6, "kg"),
    "pitch_inertia_kg_m2": (1e-4, 1e8, "kg m^2"),
    "roll_inertia_kg_m2": (1e-4, 1e8, "kg m^2"),
    "stiffness_n_m": (1.0, 1e10, "N/m"),
    "damping_n_s_m": (0.0, 1e8, "N s/m"),
}


# ----------------------------------------------------------------------------------------------
# Description objects (the parsed YAML)


@dataclass(frozen=True)
class Body:
    name: str
    mass_kg: float
    pitch_inertia_kg_m2: float | None
    roll_inertia_kg_m2: float | None
    group: str
    label: str

    @property
    def coordinates(self) -> tuple[str, ...]:
        coords = ["z"]
        if self.pitch_inertia_kg_m2 is not None:
            coords.append("pitch")
        if self.roll_inertia_kg_m2 is not None:
            coords.append("roll")
        return tuple(coords)


@dataclass(frozen=True)
class Point:
    """A body reference point, an offset point on a rigid body, or a road contact."""

    body: str | None
    contact: str | None
    x_m: float = 0.0
    y_m: float = 0.0

    def describe(self) -> str:
        if self.contact is not None:
            return f"road.{self.contact}"
        if self.x_m or self.y_m:
            return f"{self.body}@(x={self.x_m:g}, y={self.y_m:g})"
        return str(self.body)


@dataclass(frozen=True)
class BumpStop:
    """A stiff spring that engages beyond a clearance from the static position.

    Compression stop engages when the link shortens by more than ``compression_clearance_m``
    from static, rebound stop when it lengthens by more than ``rebound_clearance_m``.
    """

    compression_clearance_m: float
    rebound_clearance_m: float
    stiffness_n_m: float


@dataclass(frozen=True)
class Link:
    name: str
    lower: Point
    upper: Point
    stiffness_n_m: float
    damping_n_s_m: float
    kind: str
    bump_stop: BumpStop | None = None


@dataclass(frozen=True)
class ActuatorDynamics:
    """Between the commanded force F_c and the applied force F (states of the plant).

    ``first_order``: tau dF/dt = F_c - F (time constant ``time_constant_s``).
    ``second_order``: d2F/dt2 = w^2 (F_c - F) - 2 zeta w dF/dt, w = 2 pi ``bandwidth_hz``
    (the undamped natural frequency), ``damping_ratio`` zeta.
    """

    kind: str
    time_constant_s: float | None = None
    bandwidth_hz: float | None = None
    damping_ratio: float | None = None
    preset: str | None = None

    @property
    def order(self) -> int:
        return 1 if self.kind == "first_order" else 2


#: Actuator dynamics presets (docs/HARDWARE_PRESETS.md gives the sources and what was searched).
#: ``hydraulic``: the nominal hydraulic actuator of MathWorks' Robust Control Toolbox example
#: "Robust Control of an Active Suspension", first order 1/(1 + s/60): time constant 1/60 s
#: (16.7 ms, 9.5 Hz) [L]; published values for hydraulic suspension actuators spread widely (2.5
#: to 33 ms, docs). ``electromagnetic``: first order with its corner at 92 Hz (time constant
#: 1/(2 pi 92) = 1.73 ms), the blocked-output force bandwidth measured on an electromechanical
#: suspension actuator (an electric motor driving counter-rotating MR clutches, +-5300 N): W. East
#: et al., "Experimental assessment of a linear actuator driven by magnetorheological clutches for
#: automotive active suspensions", J. Intell. Mater. Syst. Struct. 32(9) (2021) 955-970,
#: doi:10.1177/1045389X21991237 [L, for an actuator of another type: no figure was found for a
#: linear-motor or tubular permanent-magnet actuator such as Gysen et al.'s, IEEE Trans. Veh.
#: Technol. 59(3) (2010), doi:10.1109/TVT.2009.2038706].
#: The lag acts after the actuator's ``rate_limit_n_s`` on the command: with the shipped models'
#: 3e5 N/s a 1 kN step reaches 63 % after 3.21 ms at 1 kHz, not 1.73 ms (docs/HARDWARE_PRESETS.md).
ELECTROMAGNETIC_BANDWIDTH_HZ = 92.0
ACTUATOR_PRESETS = {
    "hydraulic": ActuatorDynamics("first_order", time_constant_s=1.0 / 60.0, preset="hydraulic"),
    "electromagnetic": ActuatorDynamics("first_order", time_constant_s=1.0 / (2.0 * math.pi * ELECTROMAGNETIC_BANDWIDTH_HZ),
                                        preset="electromagnetic"),
}
DYNAMICS_KINDS = ("ideal", "first_order", "second_order")
#: actuator keys an override (--set actuators.NAME.KEY=...) may add to a model that lacks them
OPTIONAL_ACTUATOR_KEYS = ("dynamics", "semi_active")


@dataclass(frozen=True)
class SemiActive:
    """A semi-active (controllable) damper: F = -c(t) * stroke rate, c_min <= c <= c_max.

    The command is a force; the plant realises the nearest force the damper can give,
    c_cmd = clip(-F_cmd / stroke rate, c_min, c_max), and c follows c_cmd with the
    current-to-damping response time (first order) - see :class:`ride_sim.core.plant.Plant`.
    """

    c_min_n_s_m: float
    c_max_n_s_m: float
    response_time_s: float


#: Semi-active damper presets (docs/HARDWARE_PRESETS.md gives the sources and what was searched).
#: The c range of both, 1200-7100 N s/m, is an assumption [A]: 0.25x to 1.5x the critical damping
#: 2 sqrt(15 000 x 375) = 4743 N s/m of the seed's 375 kg quarter car (soft-to-firm about 6).
#: ``cdc``: a continuously variable valve damper, response 10 ms [L, for a continuously variable
#: damper of another make: Tenneco CES "typically within 10 milliseconds", Lincoln CCD 11 ms].
#: ``mr``: a magnetorheological damper (the device modelled by Spencer, Dyke, Sain, Carlson,
#: "Phenomenological model of a magnetorheological damper", ASCE J. Eng. Mech. 123 (1997)
#: 230-238), response 15 ms [L: an MR damper's measured first-order time constant, 15.4 ms on
#: activation, ASME IDETC-CIE 2003].
SEMI_ACTIVE_PRESETS = {
    "cdc": SemiActive(1200.0, 7100.0, 0.010),
    "mr": SemiActive(1200.0, 7100.0, 0.015),
}


@dataclass(frozen=True)
class Actuator:
    name: str
    lower: Point
    upper: Point
    force_limit_n: float
    rate_limit_n_s: float
    dynamics: ActuatorDynamics | None = None   # None: the commanded force acts at once
    semi_active: SemiActive | None = None      # a controllable damper instead of a force actuator

    @property
    def state_names(self) -> list[str]:
        if self.dynamics is None:
            return []
        names = [f"actuator.{self.name}.force"]
        if self.dynamics.order == 2:
            names.append(f"actuator.{self.name}.force_rate")
        return names


# ----------------------------------------------------------------------------------------------
# Parsing


def _plausible(s: cfg.Section, name: str) -> float:
    """A physical value of the model within :data:`PLAUSIBLE_RANGES` (one line naming key and value)."""
    lo, hi, unit = PLAUSIBLE_RANGES[name]
    value = s.number(name)
    if not lo <= value <= hi:
        raise s.error(name, f"{value:g} {unit} is outside the plausible range {lo:g}-{hi:g} {unit} (a typo or a "
                            "unit mistake?)")
    return value


def _substitute(value: Any, parameters: Mapping[str, float], source: str, key: str) -> Any:
    if isinstance(value, str):
        match = _PARAM_RE.match(value.strip())
        if match:
            name = match.group(1)
            if name not in parameters:
                raise ConfigError(f"refers to unknown parameter '{name}'", source=source, key=key)
            return parameters[name]
        return value
    if isinstance(value, Mapping):
        return {k: _substitute(v, parameters, source, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
    if isinstance(value, list):
        return [_substitute(v, parameters, source, f"{key}[{i}]") for i, v in enumerate(value)]
    return value


def apply_overrides(data: dict, overrides: Mapping[str, Any] | None, source: str = "override") -> dict:
    """Set dotted keys (``links.seat.stiffness_n_m``) in a description; the key must exist."""
    if not overrides:
        return data
    data = copy.deepcopy(data)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"no such key '{'.'.join(parts[: i + 1])}' to override", source=source, key=dotted)
            node = node[part]
        optional = parts[0] == "parameters" or (parts[0] == "actuators" and len(parts) == 3
                                                 and parts[-1] in OPTIONAL_ACTUATOR_KEYS)
        if not isinstance(node, dict) or (parts[-1] not in node and not optional):
            raise ConfigError("no such key to override", source=source, key=dotted)
        old = node.get(parts[-1])
        if isinstance(value, Mapping) and isinstance(old, Mapping):
            # a mapping replaces the whole entry: one that lacks keys would drop them silently
            missing = [str(k) for k in old if k not in value]
            if missing:
                one = next(iter(value), None)
                hint = f"--set {dotted}.{one}=..." if one is not None else f"--set {dotted}.KEY=VALUE"
                raise ConfigError(f"a mapping replaces the whole entry, and this one lacks {', '.join(missing)}: "
                                  f"give every key, or set one key alone ({hint})", source=source, key=f"--set {dotted}")
        node[parts[-1]] = value
    return data


class _Parser:
    def __init__(self, data: dict, source: str):
        self.source = source
        root = cfg.Section(data, source=source)
        self.name = root.string("name", Path(source).stem)
        self.description = root.string("description", "")
        params = root.section("parameters", {})
        self.parameters = {str(p): params.number(str(p)) for p in params.data}
        resolved = _substitute({k: v for k, v in data.items() if k != "parameters"}, self.parameters, source, "")
        root = cfg.Section(resolved, source=source)
        for key in ("name", "description", "include"):
            root.raw(key, None)
        self.bodies = self._bodies(root)
        self.contacts = self._contacts(root)
        self.links = self._links(root)
        self.actuators = self._actuators(root)
        self.point_outputs = self._outputs(root)
        root.finish()

    # -- sections ------------------------------------------------------------------------------
    def _bodies(self, root: cfg.Section) -> list[Body]:
        bodies = []
        entries = root.sections("bodies")
        if not entries:
            raise root.error("bodies", "at least one body is needed")
        for name, s in entries.items():
            mass = _plausible(s, "mass_kg")
            pitch = _plausible(s, "pitch_inertia_kg_m2") if s.has("pitch_inertia_kg_m2") else None
            roll = _plausible(s, "roll_inertia_kg_m2") if s.has("roll_inertia_kg_m2") else None
            group = s.string("group", "vehicle", choices=BODY_GROUPS)
            label = s.string("label", name.replace("_", " "))
            s.finish()
            bodies.append(Body(name, mass, pitch, roll, group, label))
        return bodies

    def _contacts(self, root: cfg.Section) -> list[Contact]:
        contacts = []
        for name, s in root.sections("contacts", {}).items():
            contacts.append(Contact(name=name, x_m=s.number("x_m", 0.0), y_m=s.number("y_m", 0.0)))
            s.finish()
        return contacts

    def _point(self, s: cfg.Section, key: str) -> Point:
        value = s.raw(key)
        body_names = {b.name: b for b in self.bodies}
        contact_names = {c.name for c in self.contacts}
        if isinstance(value, str):
            if value.startswith("road."):
                contact = value[len("road."):]
                if contact not in contact_names:
                    raise s.error(key, f"unknown road contact '{contact}' (contacts: {', '.join(sorted(contact_names)) or 'none'})")
                return Point(None, contact)
            if value not in body_names:
                raise s.error(key, f"unknown body '{value}' (bodies: {', '.join(body_names)})")
            return Point(value, None)
        ps = s.section(key)
        body = ps.string("body")
        if body not in body_names:
            raise ps.error("body", f"unknown body '{body}' (bodies: {', '.join(body_names)})")
        x = ps.number("x_m", 0.0)
        y = ps.number("y_m", 0.0)
        ps.finish()
        b = body_names[body]
        if x and b.pitch_inertia_kg_m2 is None:
            raise ps.error("x_m", f"body '{body}' has no pitch DOF, so a longitudinal offset has no effect; remove it or give the body pitch_inertia_kg_m2")
        if y and b.roll_inertia_kg_m2 is None:
            raise ps.error("y_m", f"body '{body}' has no roll DOF, so a lateral offset has no effect; remove it or give the body roll_inertia_kg_m2")
        return Point(body, None, x, y)

    def _links(self, root: cfg.Section) -> list[Link]:
        links = []
        entries = root.sections("links")
        for name, s in entries.items():
            lower = self._point(s, "lower")
            upper = self._point(s, "upper")
            k = _plausible(s, "stiffness_n_m")
            c = _plausible(s, "damping_n_s_m")
            kind = s.string("kind", "other", choices=LINK_KINDS)
            stop = None
            if s.has("bump_stop"):
                bs = s.section("bump_stop")
                stop = BumpStop(bs.positive("compression_clearance_m"), bs.positive("rebound_clearance_m"),
                                _plausible(bs, "stiffness_n_m"))
                bs.finish()
            s.finish()
            if upper.contact is not None:
                raise s.error("upper", "a road contact can only be the lower end of a link")
            if kind == "tyre" and lower.contact is None:
                raise s.error("lower", "a tyre link must have a road contact (road.<name>) as its lower end")
            if lower.contact is None and lower.body == upper.body:
                raise s.error("upper", "a link must join two different bodies")
            links.append(Link(name, lower, upper, k, c, kind, stop))
        return links

    def _actuators(self, root: cfg.Section) -> list[Actuator]:
        actuators = []
        for name, s in root.sections("actuators", {}).items():
            lower = self._point(s, "lower")
            upper = self._point(s, "upper")
            limit = s.positive("force_limit_n")
            rate = s.positive("rate_limit_n_s", math.inf) if s.has("rate_limit_n_s") else math.inf
            dynamics = self._dynamics(s) if s.has("dynamics") else None
            semi = self._semi_active(s) if s.has("semi_active") else None
            if semi is not None and dynamics is not None:
                raise s.error("dynamics", "a semi-active damper has its own response time (semi_active."
                                          "response_time_s): remove dynamics")
            s.finish()
            if lower.contact is not None or upper.contact is not None:
                raise s.error("lower", "an actuator acts between two bodies, not on the road")
            actuators.append(Actuator(name, lower, upper, limit, rate, dynamics, semi))
        return actuators

    def _semi_active(self, s: cfg.Section) -> SemiActive | None:
        value = s.raw("semi_active")
        if value is None or value is False:
            return None
        if isinstance(value, str):
            if value not in SEMI_ACTIVE_PRESETS:
                raise s.error("semi_active", f"unknown preset '{value}' (presets: {', '.join(SEMI_ACTIVE_PRESETS)}; "
                                             "or a mapping c_min_n_s_m, c_max_n_s_m, response_time_s)")
            return SEMI_ACTIVE_PRESETS[value]
        d = s.section("semi_active")
        lo = d.non_negative("c_min_n_s_m")
        hi = d.positive("c_max_n_s_m")
        tau = d.non_negative("response_time_s")
        d.finish()
        if not lo <= hi:
            raise d.error("c_max_n_s_m", f"must be >= c_min_n_s_m ({lo:g}), got {hi:g}")
        return SemiActive(lo, hi, tau)

    def _dynamics(self, s: cfg.Section) -> ActuatorDynamics | None:
        value = s.raw("dynamics")
        if isinstance(value, str):
            if value == "ideal":
                return None
            if value not in ACTUATOR_PRESETS:
                raise s.error("dynamics", f"unknown preset '{value}' (presets: ideal, {', '.join(ACTUATOR_PRESETS)}; "
                                          "or a mapping with type first_order or second_order)")
            return ACTUATOR_PRESETS[value]
        d = s.section("dynamics")
        kind = d.string("type", choices=DYNAMICS_KINDS)
        if kind == "ideal":
            d.finish()
            return None
        if kind == "first_order":
            out = ActuatorDynamics(kind, time_constant_s=d.positive("time_constant_s"))
        else:
            out = ActuatorDynamics(kind, bandwidth_hz=d.positive("bandwidth_hz"),
                                   damping_ratio=d.positive("damping_ratio"))
        d.finish()
        return out

    def _outputs(self, root: cfg.Section) -> dict[str, Point]:
        outputs = {}
        for name, s in root.sections("outputs", {}).items():
            outputs[name] = self._point(s, "point")
            s.finish()
        return outputs


# ----------------------------------------------------------------------------------------------
# The assembled model


@dataclass(frozen=True)
class Mode:
    """One pole lambda = -zeta w_n + i w_d of the continuous model (the upper one of a pair).

    w_n = |lambda| (undamped natural frequency), zeta = -Re(lambda) / |lambda|, w_d = |Im lambda|
    (damped frequency, zero for a real pole).
    """

    pole: complex

    @property
    def undamped_hz(self) -> float:
        return abs(self.pole) / (2 * math.pi)

    @property
    def damped_hz(self) -> float:
        return abs(self.pole.imag) / (2 * math.pi)

    @property
    def zeta(self) -> float:
        wn = abs(self.pole)
        return -self.pole.real / wn if wn > 0 else 1.0

    @property
    def real(self) -> bool:
        return self.pole.imag == 0.0


@dataclass
class Matrices:
    """Continuous-time matrices of one contact/bump-stop mode (see :class:`Model.assemble`)."""

    A: np.ndarray
    B: np.ndarray  # columns: inputs, then one bias column (constant 1)
    C: np.ndarray
    D: np.ndarray  # columns as B


@dataclass
class Model:
    """An assembled linear model. Build it with :func:`load_model` or :func:`build_model`."""

    name: str
    description: str
    source: str
    bodies: list[Body]
    contacts: list[Contact]
    links: list[Link]
    actuators: list[Actuator]
    point_outputs: dict[str, Point]
    spec: dict
    dof_names: list[str] = field(init=False)
    M: np.ndarray = field(init=False)
    K: np.ndarray = field(init=False)
    C: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.dof_names = [f"{b.name}.{c}" for b in self.bodies for c in b.coordinates]
        self._dof_index = {n: i for i, n in enumerate(self.dof_names)}
        self._contact_index = {c.name: i for i, c in enumerate(self.contacts)}
        n = len(self.dof_names)
        self.M = np.zeros((n, n))
        for b in self.bodies:
            self.M[self._dof_index[f"{b.name}.z"], self._dof_index[f"{b.name}.z"]] = b.mass_kg
            if b.pitch_inertia_kg_m2 is not None:
                i = self._dof_index[f"{b.name}.pitch"]
                self.M[i, i] = b.pitch_inertia_kg_m2
            if b.roll_inertia_kg_m2 is not None:
                i = self._dof_index[f"{b.name}.roll"]
                self.M[i, i] = b.roll_inertia_kg_m2
        self._link_rows = [(self._jac(l.upper) - self._jac(l.lower), self._road_row(l.lower)) for l in self.links]
        self._act_rows = [self._jac(a.upper) - self._jac(a.lower) for a in self.actuators]
        self.K, self.C = self._stiffness_damping(self.links)
        self._check_connected()
        self.static_link_forces_n = self._static_forces()
        self._matrices_cache: dict[tuple, Matrices] = {}
        self.input_names = ([f"road.{c.name}.z" for c in self.contacts]
                            + [f"road.{c.name}.vz" for c in self.contacts]
                            + [f"actuator.{a.name}.force" for a in self.actuators])
        self.state_names = ([f"{d}.pos" for d in self.dof_names] + [f"{d}.vel" for d in self.dof_names]
                            + [n for a in self.actuators for n in a.state_names])
        self.n_state = len(self.state_names)
        self.output_names = self._output_names()
        seen: set[str] = set()
        for name in self.output_names:
            if name in seen:
                raise ConfigError(f"two parts of the model give the output '{name}': rename one",
                                  source=self.source, key=name.rsplit(".", 1)[0])
            seen.add(name)

    # -- kinematics ----------------------------------------------------------------------------
    def _jac(self, point: Point) -> np.ndarray:
        """Row mapping q to the vertical displacement of a point (zero for a road contact)."""
        row = np.zeros(len(self.dof_names))
        if point.body is None:
            return row
        row[self._dof_index[f"{point.body}.z"]] = 1.0
        if point.x_m:
            row[self._dof_index[f"{point.body}.pitch"]] = point.x_m
        if point.y_m:
            row[self._dof_index[f"{point.body}.roll"]] = point.y_m
        return row

    def _road_row(self, point: Point) -> np.ndarray:
        """Row mapping road displacements to a link's lower end (−1 marks the contact)."""
        row = np.zeros(len(self.contacts))
        if point.contact is not None:
            row[self._contact_index[point.contact]] = 1.0
        return row

    def _stiffness_damping(self, links: Sequence[Link]) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.dof_names)
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        for link in links:
            G, _ = self._link_rows[self.links.index(link)]
            K += link.stiffness_n_m * np.outer(G, G)
            C += link.damping_n_s_m * np.outer(G, G)
        return K, C

    def _check_connected(self) -> None:
        """Every body must be tied, through links, to the road: else K is singular."""
        reached = set()
        frontier = {l.upper.body for l in self.links if l.lower.contact is not None}
        edges = [(l.lower.body, l.upper.body) for l in self.links if l.lower.body is not None]
        while frontier:
            reached |= frontier
            frontier = {b for a, c in edges for b in (a, c) if (a in reached or c in reached)} - reached
        for b in self.bodies:
            if b.name not in reached:
                raise ConfigError(f"body '{b.name}' is not connected to the road through any chain of links",
                                  source=self.source, key=f"bodies.{b.name}")
        eig = np.linalg.eigvalsh(self.K)
        if eig[0] <= 1e-9 * max(eig[-1], 1.0):
            # the geometry alone (every link 1 N/m) tells a motion no link restrains from stiffnesses
            # so far apart that the matrix is singular to round-off
            shape = sum((np.outer(G, G) for G, _ in self._link_rows), np.zeros_like(self.K))
            geo = np.linalg.eigvalsh(shape)
            if geo[0] <= 1e-9 * max(geo[-1], 1.0):
                raise ConfigError("the links leave a rigid-body motion unrestrained (e.g. a pitch or roll DOF "
                                  "with every link at the same point)", source=self.source, key="links")
            soft = min(self.links, key=lambda link: link.stiffness_n_m)
            stiff = max(self.links, key=lambda link: link.stiffness_n_m)
            raise ConfigError(f"the stiffness matrix is ill-conditioned (smallest eigenvalue {eig[0] / eig[-1]:.1e} of "
                              f"the largest, limit 1e-09): links.{soft.name}.stiffness_n_m {soft.stiffness_n_m:g} "
                              f"and links.{stiff.name}.stiffness_n_m {stiff.stiffness_n_m:g} N/m are too far "
                              "apart to compute with", source=self.source, key="links")

    # -- statics -------------------------------------------------------------------------------
    @property
    def gravity_force_n(self) -> np.ndarray:
        """Generalised gravity force (N on z DOFs, N m on rotations; CGs are body references)."""
        f = np.zeros(len(self.dof_names))
        for b in self.bodies:
            f[self._dof_index[f"{b.name}.z"]] = -b.mass_kg * GRAVITY_M_S2
        return f

    def _static_forces(self) -> np.ndarray:
        """Compressive force in every link at static equilibrium on a flat road (N)."""
        q_static = np.linalg.solve(self.K, self.gravity_force_n)
        forces = []
        for link, (G, _) in zip(self.links, self._link_rows):
            forces.append(-link.stiffness_n_m * float(G @ q_static))
        return np.array(forces)

    @property
    def static_deflection_m(self) -> np.ndarray:
        """Static displacement of every DOF from the unloaded position (m or rad)."""
        return np.linalg.solve(self.K, self.gravity_force_n)

    @property
    def total_weight_n(self) -> float:
        return sum(b.mass_kg for b in self.bodies) * GRAVITY_M_S2

    @property
    def tyre_links(self) -> list[Link]:
        return [l for l in self.links if l.kind == "tyre"]

    def static_tyre_load_n(self, link_name: str) -> float:
        return float(self.static_link_forces_n[[l.name for l in self.links].index(link_name)])

    # -- modes (nonlinear elements) -------------------------------------------------------------
    def mode_elements(self, *, tyre_lift_off: bool, bump_stops: bool) -> list[tuple[str, int, str]]:
        """The piecewise-linear elements active under these options: (kind, link index, side)."""
        elements = []
        for i, link in enumerate(self.links):
            if tyre_lift_off and link.kind == "tyre":
                elements.append(("lift_off", i, ""))
            if bump_stops and link.bump_stop is not None:
                elements.append(("stop", i, "compression"))
                elements.append(("stop", i, "rebound"))
        return elements

    def assemble(self, mode: tuple[tuple[tuple[str, int, str], bool], ...] = (),
                 damping: tuple[tuple[int, float], ...] = ()) -> Matrices:
        """Continuous state space for one mode: each element (lifted tyre / engaged stop) flag.

        x' = A x + B [u, 1];  y = C x + D [u, 1]. The last input column is a constant 1 that
        carries the force offsets of lifted tyres and engaged stops. ``damping`` = ((actuator
        index, c N s/m), ...) makes those actuators dampers of coefficient c (semi-active dampers
        over one sample): their force is -c * stroke rate and their force input has no effect.
        """
        key = (mode, damping)
        if key in self._matrices_cache:
            return self._matrices_cache[key]
        mats = self._assemble(mode, dict(damping))
        if not damping:  # continuous c: not kept (the plant keeps its own few)
            self._matrices_cache[key] = mats
        return mats

    def _assemble(self, mode: tuple, damping: dict[int, float]) -> Matrices:
        n = len(self.dof_names)
        nc = len(self.contacts)
        na = len(self.actuators)
        nu = 2 * nc + na
        lifted = {i for (kind, i, _), on in mode if on and kind == "lift_off"}
        stops = [(i, side) for (kind, i, side), on in mode if on and kind == "stop"]

        K = np.zeros((n, n))
        C = np.zeros((n, n))
        Kr = np.zeros((n, nc))  # generalised force per unit road displacement
        Cr = np.zeros((n, nc))
        bias = np.zeros(n)
        for i, (link, (G, E)) in enumerate(zip(self.links, self._link_rows)):
            if i in lifted:
                # A lifted tyre carries no force: its dynamic force is minus the static load.
                bias -= G * self.static_link_forces_n[i]
                continue
            K += link.stiffness_n_m * np.outer(G, G)
            C += link.damping_n_s_m * np.outer(G, G)
            # deflection = G q - E r (the road lifts the lower end)
            Kr -= link.stiffness_n_m * np.outer(G, E)
            Cr -= link.damping_n_s_m * np.outer(G, E)
        for i, side in stops:
            link = self.links[i]
            G, E = self._link_rows[i]
            stop = link.bump_stop
            clearance = -stop.compression_clearance_m if side == "compression" else stop.rebound_clearance_m
            # extra force on the upper end: -k_stop * (deflection - clearance)
            K += stop.stiffness_n_m * np.outer(G, G)
            Kr -= stop.stiffness_n_m * np.outer(G, E)
            bias += stop.stiffness_n_m * clearance * G
        Fa = np.array(self._act_rows).T if na else np.zeros((n, 0))
        for j, c in damping.items():
            C += c * np.outer(self._act_rows[j], self._act_rows[j])
            Fa[:, j] = 0.0
        Minv = np.linalg.inv(self.M)

        ns = self.n_state
        A = np.zeros((ns, ns))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ K
        A[n:2 * n, n:2 * n] = -Minv @ C
        B = np.zeros((ns, nu + 1))
        B[n:2 * n, :nc] = -Minv @ Kr
        B[n:2 * n, nc:2 * nc] = -Minv @ Cr
        B[n:2 * n, nu] = Minv @ bias
        row = 2 * n
        for j, act in enumerate(self.actuators):
            fa = Minv @ Fa[:, j]
            dyn = act.dynamics
            if dyn is None:  # the commanded force acts at once
                B[n:2 * n, 2 * nc + j] = fa
                continue
            A[n:2 * n, row] = fa  # the applied force is the state
            if dyn.order == 1:
                A[row, row] = -1.0 / dyn.time_constant_s
                B[row, 2 * nc + j] = 1.0 / dyn.time_constant_s
            else:
                w = 2.0 * math.pi * dyn.bandwidth_hz
                A[row, row + 1] = 1.0
                A[row + 1, row] = -w * w
                A[row + 1, row + 1] = -2.0 * dyn.damping_ratio * w
                B[row + 1, 2 * nc + j] = w * w
            row += dyn.order
        Cm, Dm = self._outputs(A, B, lifted, stops, damping)
        return Matrices(A, B, Cm, Dm)

    # -- outputs -------------------------------------------------------------------------------
    def _output_names(self) -> list[str]:
        names = []
        for d in self.dof_names:
            names += [f"{d}.pos", f"{d}.vel", f"{d}.acc"]
        for p in self.point_outputs:
            names += [f"{p}.pos", f"{p}.vel", f"{p}.acc"]
        for link in self.links:
            names += [f"{link.name}.deflection", f"{link.name}.deflection_rate", f"{link.name}.force"]
            if link.kind == "tyre":
                names.append(f"{link.name}.load_ratio")
        for a in self.actuators:
            names += [f"actuator.{a.name}.force", f"actuator.{a.name}.stroke", f"actuator.{a.name}.stroke_rate"]
            if a.dynamics is not None:
                names.append(f"actuator.{a.name}.command")
                if a.dynamics.order == 2:
                    names.append(f"actuator.{a.name}.force_rate")
        return names

    def _outputs(self, A: np.ndarray, B: np.ndarray, lifted: set, stops: list,
                 damping: Mapping[int, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        damping = damping or {}
        n = len(self.dof_names)
        nc = len(self.contacts)
        nu = B.shape[1]
        ns = A.shape[0]
        rows_C: list[np.ndarray] = []
        rows_D: list[np.ndarray] = []

        def add(c: np.ndarray, d: np.ndarray | None = None) -> None:
            if c.size < ns:  # rows written on [q, dq/dt]: no weight on the actuator states
                c = np.concatenate([c, np.zeros(ns - c.size)])
            rows_C.append(c)
            rows_D.append(np.zeros(nu) if d is None else d)

        def point_rows(J: np.ndarray) -> None:
            z = np.zeros(2 * n)
            z[:n] = J
            v = np.zeros(2 * n)
            v[n:] = J
            add(z)
            add(v)
            add(J @ A[n:2 * n], J @ B[n:2 * n])

        for i in range(n):
            J = np.zeros(n)
            J[i] = 1.0
            point_rows(J)
        for point in self.point_outputs.values():
            point_rows(self._jac(point))
        for i, (link, (G, E)) in enumerate(zip(self.links, self._link_rows)):
            defl_c = np.concatenate([G, np.zeros(n)])
            defl_d = np.zeros(nu)
            defl_d[:nc] = -E
            rate_c = np.concatenate([np.zeros(n), G])
            rate_d = np.zeros(nu)
            rate_d[nc:2 * nc] = -E
            add(defl_c, defl_d)
            add(rate_c, rate_d)
            if i in lifted:
                force_c = np.zeros(2 * n)
                force_d = np.zeros(nu)
                force_d[-1] = -self.static_link_forces_n[i]
            else:
                force_c = -(link.stiffness_n_m * defl_c + link.damping_n_s_m * rate_c)
                force_d = -(link.stiffness_n_m * defl_d + link.damping_n_s_m * rate_d)
            add(force_c, force_d)
            if link.kind == "tyre":
                add(force_c / self.static_link_forces_n[i], force_d / self.static_link_forces_n[i])
        row = 2 * n
        for j, (G, act) in enumerate(zip(self._act_rows, self.actuators)):
            d = np.zeros(nu)
            d[2 * nc + j] = 1.0
            if j in damping:
                add(-damping[j] * np.concatenate([np.zeros(n), G]))  # -c * stroke rate
            elif act.dynamics is None:
                add(np.zeros(2 * n), d)
            else:
                force = np.zeros(ns)
                force[row] = 1.0
                add(force)  # the applied force, a state
            add(np.concatenate([G, np.zeros(n)]))
            add(np.concatenate([np.zeros(n), G]))
            if act.dynamics is not None:
                add(np.zeros(ns), d)  # the command
                if act.dynamics.order == 2:
                    rate = np.zeros(ns)
                    rate[row + 1] = 1.0
                    add(rate)
                row += act.dynamics.order
        return np.array(rows_C), np.array(rows_D)

    # -- conveniences --------------------------------------------------------------------------
    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The linear (all contacts on, no stops) continuous system (A, B, C, D) without bias."""
        m = self.assemble(())
        return m.A, m.B[:, :-1], m.C, m.D[:, :-1]

    def output_index(self, name: str) -> int:
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ConfigError(f"unknown plant output '{name}' (see `ride-sim model info {self.name} --outputs`)") from None

    def input_index(self, name: str) -> int:
        try:
            return self.input_names.index(name)
        except ValueError:
            raise ConfigError(f"unknown plant input '{name}' (inputs: {', '.join(self.input_names)})") from None

    @property
    def n_dof(self) -> int:
        return len(self.dof_names)

    def natural_frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies (Hz) of the linear model: K phi = w^2 M phi, ascending."""
        import scipy.linalg

        w2 = scipy.linalg.eigh(self.K, self.M, eigvals_only=True)
        return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)

    def poles(self) -> list[tuple[float, float]]:
        """Modes as (undamped natural frequency |lambda| / 2 pi in Hz, damping ratio), ascending.

        A complex pair gives one entry; an overdamped mode gives its real poles, each as
        (|pole| / 2 pi, 1.0) so every entry reads as a frequency scale and a damping ratio.
        :meth:`modes` gives the poles themselves and the damped frequencies.
        """
        return sorted((m.undamped_hz, m.zeta) for m in self.modes())

    def modes(self) -> list["Mode"]:
        """Every pole of the linear model (one entry per conjugate pair), ascending in |pole|."""
        A = self.state_space()[0]
        entries = []
        for lam in np.linalg.eigvals(A):
            if lam.imag < -1e-9 * abs(lam):
                continue
            if abs(lam.imag) <= 1e-9 * abs(lam):
                lam = complex(lam.real, 0.0)
            entries.append(Mode(complex(lam)))
        return sorted(entries, key=lambda m: (abs(m.pole), m.pole.imag))

    def segment_bodies(self) -> list[Body]:
        """Bodies whose vertical acceleration ride comfort is judged on (seat and human)."""
        return [b for b in self.bodies if b.group in ("seat", "human")]

    def human_bodies(self) -> list[Body]:
        return [b for b in self.bodies if b.group == "human"]


def build_model(data: dict, *, source: str = "model", path: Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> Model:
    """Assemble a model from a description mapping (``include`` resolved relative to ``path``)."""
    data = expand_includes(dict(data), path)
    data = apply_overrides(data, overrides, source)
    parsed = _Parser(data, source)
    if not parsed.links:
        raise ConfigError("at least one link is needed", source=source, key="links")
    return Model(parsed.name, parsed.description, source, parsed.bodies, parsed.contacts, parsed.links,
                 parsed.actuators, parsed.point_outputs, data)


def load_model(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Model:
    """A shipped model by name (``quarter_car``) or a model file by path."""
    data, path = cfg.load("models", name_or_path)
    return build_model(data, source=str(path), path=path, overrides=overrides)


def shipped_models() -> list[str]:
    return cfg.shipped_names("models")


def output_names_doc() -> str:
    """How output names are formed (for the README and ``--help``)."""
    return (
        "<body>.z|pitch|roll.pos|vel|acc  displacement (m, rad), velocity, absolute acceleration of every DOF; "
        "<point>.pos|vel|acc  named points; <link>.deflection|deflection_rate  upper minus lower end (m, m/s; "
        "extension positive); <link>.force  dynamic compressive force (N); <tyre>.load_ratio  dynamic tyre "
        "force / static load; actuator.<name>.force|stroke|stroke_rate"
    )
