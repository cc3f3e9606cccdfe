"""The model description's objects: what a parsed model YAML holds (schema of ride_sim's models).

The keys of a model file, and what each object below stands for: docs/MODELS.md, "The model
file schema". These are plain frozen records; parsing is :mod:`ride_sim.core.model.loading`, the
assembled model :mod:`ride_sim.core.model.assembly`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY_M_S2 = 9.80665
LINK_KINDS = ("tyre", "suspension", "seat", "human", "other")
BODY_GROUPS = ("vehicle", "wheel", "seat", "human")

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


@dataclass(frozen=True)
class Body:
    """A point mass (one DOF, ``name.z``) or a rigid body (with pitch and/or roll), SI units.

    ``group`` is one of :data:`BODY_GROUPS`, ``label`` the name shown in reports.
    """

    name: str
    mass_kg: float
    pitch_inertia_kg_m2: float | None
    roll_inertia_kg_m2: float | None
    group: str
    label: str

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The body's DOFs: ``z``, then ``pitch`` and ``roll`` where it has their inertia."""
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
        """The point in messages: ``road.<contact>``, ``body@(x=.., y=..)`` or ``body``."""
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
    """A linear spring (N/m) and viscous damper (N s/m) in parallel between two points.

    ``kind`` is one of :data:`LINK_KINDS`; a tyre's lower point is a road contact.
    """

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
        """The number of states the lag adds: 1 (first order) or 2."""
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
    "electromagnetic": ActuatorDynamics(
        "first_order",
        time_constant_s=1.0 / (2.0 * math.pi * ELECTROMAGNETIC_BANDWIDTH_HZ),
        preset="electromagnetic",
    ),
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
    """A force between two points, positive pushing them apart; limits in N and N/s.

    ``rate_limit_n_s`` is inf when the model gives none.
    """

    name: str
    lower: Point
    upper: Point
    force_limit_n: float
    rate_limit_n_s: float
    dynamics: ActuatorDynamics | None = None  # None: the commanded force acts at once
    semi_active: SemiActive | None = None  # a controllable damper instead of a force actuator

    @property
    def state_names(self) -> list[str]:
        """The states its dynamics add (applied force, and its rate for a second-order lag)."""
        if self.dynamics is None:
            return []
        names = [f"actuator.{self.name}.force"]
        if self.dynamics.order == 2:
            names.append(f"actuator.{self.name}.force_rate")
        return names


@dataclass(frozen=True)
class Mode:
    """One pole lambda = -zeta w_n + i w_d of the continuous model (the upper one of a pair).

    w_n = |lambda| (undamped natural frequency), zeta = -Re(lambda) / |lambda|, w_d = |Im lambda|
    (damped frequency, zero for a real pole).
    """

    pole: complex

    @property
    def undamped_hz(self) -> float:
        """The undamped natural frequency w_n / 2 pi, Hz."""
        return abs(self.pole) / (2 * math.pi)

    @property
    def damped_hz(self) -> float:
        """The damped frequency w_d / 2 pi, Hz (0 for a real pole)."""
        return abs(self.pole.imag) / (2 * math.pi)

    @property
    def zeta(self) -> float:
        """The damping ratio (1 for a pole at the origin)."""
        wn = abs(self.pole)
        return -self.pole.real / wn if wn > 0 else 1.0

    @property
    def real(self) -> bool:
        """Whether the pole is real."""
        return self.pole.imag == 0.0


@dataclass
class Matrices:
    """Continuous-time matrices of one contact/bump-stop mode (see :class:`Model.assemble`)."""

    A: np.ndarray
    B: np.ndarray  # columns: inputs, then one bias column (constant 1)
    C: np.ndarray
    D: np.ndarray  # columns as B
