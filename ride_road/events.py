"""Deterministic roads: flat, isolated bumps, step, pothole, continuous sine and sine sweep.

All parameters are in SI units and geometric (in distance d along the track, m), except the sine
sweep, which is defined in time for the lead contact at the nominal speed. Events are exactly
zero outside their extent and reach their stated peak. Every event starts at ``start_m``
(default 10 m) and can be restricted to the wheels of one side with ``side: left|right``
(default ``both``; y > 0 is left). Each ``build_<type>`` turns a description section into its
profile. The keys and defaults: ride_road/README.md, "Description schema"; the exact shapes and
why their edges are sampled as they are: ride_road/README.md, "Event shapes".
"""

from __future__ import annotations

import math

import numpy as np

from ride_sim.core.config import Section
from ride_sim.core.contact import Contact

from ride_road.common import Common
from ride_road.profile import SIDES, RoadProfile, cosine_ramp, on_side

DEFAULT_START_M = 10.0


class EventProfile(RoadProfile):
    """A deterministic road shape z(d), optionally under one side only."""

    def __init__(self, *, side: str = "both", **kwargs):
        super().__init__(**kwargs)
        self.side = side

    def _elevation(self, d, contact: Contact):
        if not on_side(self.side, contact):
            return np.zeros_like(d), np.zeros_like(d)
        return self.shape(d)

    def _track_key(self, contact: Contact):
        return on_side(self.side, contact)

    def _jump_under(self, contact: Contact) -> bool:
        return on_side(self.side, contact)

    def shape(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z(d) and dz/dd for the side(s) the event lies under."""
        raise NotImplementedError


class Flat(EventProfile):
    """z = 0 everywhere (``type: flat``)."""

    kind = "flat"

    def shape(self, d):
        """Zero elevation and slope."""
        return np.zeros_like(d), np.zeros_like(d)


class HalfSineBump(EventProfile):
    """z = A sin(pi (d - d0) / l) for d0 <= d < d0 + l, else 0 (``type: half_sine_bump``).

    At both edges dz/dd is the bump's own (inside) value, so the sampled dz/dt sums to the bump's
    net rise, zero.

    Args:
        amplitude_m: A, m.
        length_m: l, m.
        start_m: d0, m.
    """

    kind = "half_sine_bump"

    def __init__(self, *, amplitude_m: float, length_m: float, start_m: float, **kwargs):
        super().__init__(**kwargs)
        self.amplitude_m, self.length_m, self.start_m = amplitude_m, length_m, start_m

    def shape(self, d):
        """z(d) and dz/dd of the bump (d in m; shapes of ``d``)."""
        u = (d - self.start_m) / self.length_m
        inside = (d >= self.start_m) & (d <= self.start_m + self.length_m)
        a = self.amplitude_m
        z = np.where(inside & (u < 1.0), a * np.sin(np.pi * u), 0.0)
        slope = np.where(inside, a * np.pi / self.length_m * np.cos(np.pi * u), 0.0)
        return z, slope


class HaversineBump(EventProfile):
    """z = A (1 - cos(2 pi (d - d0) / l)) / 2 on [d0, d0 + l], else 0 (``type: haversine_bump``).

    Continuous slope, peak A at the middle; ``sign`` -1 makes it a hole (:class:`HaversinePothole`).

    Args:
        amplitude_m: A, m.
        length_m: l, m.
        start_m: d0, m.
        sign: +1 (bump) or -1 (hole).
    """

    kind = "haversine_bump"

    def __init__(
        self, *, amplitude_m: float, length_m: float, start_m: float, sign: float = 1.0, **kwargs
    ):
        super().__init__(**kwargs)
        self.amplitude_m, self.length_m, self.start_m, self.sign = (
            amplitude_m,
            length_m,
            start_m,
            sign,
        )

    def shape(self, d):
        """z(d) and dz/dd of the bump (d in m; shapes of ``d``)."""
        u = (d - self.start_m) / self.length_m
        inside = (d > self.start_m) & (d < self.start_m + self.length_m)
        a = self.sign * self.amplitude_m
        z = np.where(inside, 0.5 * a * (1.0 - np.cos(2.0 * np.pi * u)), 0.0)
        slope = np.where(inside, a * np.pi / self.length_m * np.sin(2.0 * np.pi * u), 0.0)
        return z, slope


class Step(EventProfile):
    """A step of ``height_m`` at d0, over a half-cosine rise of ``rise_length_m`` (``type: step``).

    An ideal step (rise 0) jumps at d0: :meth:`jumps_m` lists it, so a sampler with a hold interval
    can carry its impulse (:meth:`~ride_road.profile.RoadProfile.sample`).

    Args:
        height_m: the step, m (negative: down).
        rise_length_m: the rise, m (0: ideal).
        start_m: d0, m.
    """

    kind = "step"

    def __init__(self, *, height_m: float, rise_length_m: float, start_m: float, **kwargs):
        super().__init__(**kwargs)
        self.height_m, self.rise_length_m, self.start_m = height_m, rise_length_m, start_m

    def shape(self, d):
        """z(d) and dz/dd of the step (d in m; shapes of ``d``)."""
        r, dr = cosine_ramp(d, self.start_m, self.rise_length_m)
        return self.height_m * r, self.height_m * dr

    def jumps_m(self):
        """[(d0, height)] for an ideal step, else []: where z jumps, and by how much (m)."""
        return (
            [(self.start_m, self.height_m)] if self.rise_length_m == 0.0 and self.height_m else []
        )


class FlatPothole(EventProfile):
    """A flat-bottomed hole with half-cosine edges (``type: pothole``, ``shape: flat``).

    Edges of 0 give a sharp rectangular hole, whose two jumps :meth:`jumps_m` lists.

    Args:
        depth_m: the depth, m (positive: the hole goes down).
        length_m: its length, m.
        edge_length_m: each edge's length, m (2 * edge <= length).
        start_m: d0, m.
    """

    kind = "pothole"

    def __init__(
        self, *, depth_m: float, length_m: float, edge_length_m: float, start_m: float, **kwargs
    ):
        super().__init__(**kwargs)
        self.depth_m, self.length_m, self.edge_length_m, self.start_m = (
            depth_m,
            length_m,
            edge_length_m,
            start_m,
        )

    def shape(self, d):
        """z(d) and dz/dd of the hole (d in m; shapes of ``d``)."""
        e = self.edge_length_m
        down, ddown = cosine_ramp(d, self.start_m, e)
        up, dup = cosine_ramp(d, self.start_m + self.length_m - e, e)
        inside = (d >= self.start_m) & (d < self.start_m + self.length_m)
        z = np.where(inside, -self.depth_m * (down - up), 0.0)
        slope = np.where(inside, -self.depth_m * (ddown - dup), 0.0)
        return z, slope

    def jumps_m(self):
        """The two jumps (d, change in z; m) of a sharp hole, else []."""
        if self.edge_length_m or not self.depth_m:
            return []
        return [(self.start_m, -self.depth_m), (self.start_m + self.length_m, self.depth_m)]


class HaversinePothole(HaversineBump):
    """A negative haversine bump: deepest (-depth) at the middle."""

    kind = "pothole"


class Sine(EventProfile):
    """z = A sin(2 pi (d - d0) / lambda) for d >= d0, flat before (``type: sine``); f = V / lambda.

    Args:
        amplitude_m: A, m.
        wavelength_m: lambda, m.
        start_m: d0, m.
    """

    kind = "sine"

    def __init__(self, *, amplitude_m: float, wavelength_m: float, start_m: float, **kwargs):
        super().__init__(**kwargs)
        self.amplitude_m, self.wavelength_m, self.start_m = amplitude_m, wavelength_m, start_m

    def shape(self, d):
        """z(d) and dz/dd of the sine (d in m; shapes of ``d``)."""
        k = 2.0 * np.pi / self.wavelength_m
        arg = k * (d - self.start_m)
        after = d >= self.start_m
        z = np.where(after, self.amplitude_m * np.sin(arg), 0.0)
        slope = np.where(after, self.amplitude_m * k * np.cos(arg), 0.0)
        return z, slope


class SineSweep(EventProfile):
    """A chirp for frequency-response runs (``type: sine_sweep``), in time at the nominal speed.

    The lead contact's instantaneous frequency sweeps f0..f1 over ``duration_s`` when the vehicle
    runs at the nominal speed: f(tau) = f0 + (f1 - f0) tau / T (linear) or f0 (f1 / f0)^(tau / T)
    (logarithmic), phase 2 pi * integral of f, tau = (d - d0) / V_nominal. The road is geometric,
    so at another actual speed the frequencies scale with V / V_nominal.

    Args:
        f0_hz: the start frequency, Hz.
        f1_hz: the end frequency, Hz.
        duration_s: T, s.
        sweep: ``logarithmic`` or ``linear``.
        amplitude_m: a constant displacement amplitude, m (or None).
        velocity_amplitude_m_s: a constant velocity amplitude, m/s (displacement v / (2 pi f); or
            None); exactly one of the two is given.
        taper_s: half-cosine fade in and out of the amplitude, s.
        start_m: d0, m.
    """

    kind = "sine_sweep"

    def __init__(
        self,
        *,
        f0_hz: float,
        f1_hz: float,
        duration_s: float,
        sweep: str,
        amplitude_m: float | None,
        velocity_amplitude_m_s: float | None,
        taper_s: float,
        start_m: float,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.f0_hz, self.f1_hz, self.duration_s, self.sweep = f0_hz, f1_hz, duration_s, sweep
        self.amplitude_m, self.velocity_amplitude_m_s = amplitude_m, velocity_amplitude_m_s
        self.taper_s, self.start_m = taper_s, start_m
        self._log = sweep == "logarithmic" and f1_hz != f0_hz

    def frequency_hz(self, tau_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Instantaneous frequency f, its rate df/dtau and the phase psi = 2 pi integral f."""
        f0, f1, T = self.f0_hz, self.f1_hz, self.duration_s
        if self._log:
            ln_k = math.log(f1 / f0)
            growth = np.exp(ln_k * tau_s / T)
            f = f0 * growth
            return f, f * ln_k / T, 2.0 * np.pi * f0 * T / ln_k * (growth - 1.0)
        rate = (f1 - f0) / T
        return (
            f0 + rate * tau_s,
            np.full_like(tau_s, rate),
            2.0 * np.pi * (f0 * tau_s + 0.5 * rate * tau_s * tau_s),
        )

    def shape(self, d):
        """z(d) and dz/dd of the sweep (d in m; shapes of ``d``)."""
        v_nom = self.speed_m_s
        tau = (d - self.start_m) / v_nom
        inside = (d >= self.start_m) & (d < self.start_m + v_nom * self.duration_s)
        tau_in = np.where(inside, tau, 0.0)
        f, df, psi = self.frequency_hz(tau_in)
        if self.velocity_amplitude_m_s is not None:
            a = self.velocity_amplitude_m_s / (2.0 * np.pi * f)
            da = -self.velocity_amplitude_m_s * df / (2.0 * np.pi * f * f)
        else:
            a = np.full_like(tau_in, self.amplitude_m)
            da = np.zeros_like(tau_in)
        if self.taper_s > 0.0:
            w_in, dw_in = cosine_ramp(tau_in, 0.0, self.taper_s)
            w_out, dw_out = cosine_ramp(tau_in, self.duration_s - self.taper_s, self.taper_s)
            w, dw = w_in * (1.0 - w_out), dw_in * (1.0 - w_out) - w_in * dw_out
        else:
            w, dw = np.ones_like(tau_in), np.zeros_like(tau_in)
        sin_psi, cos_psi = np.sin(psi), np.cos(psi)
        z = w * a * sin_psi
        dz_dtau = (dw * a + w * da) * sin_psi + w * a * 2.0 * np.pi * f * cos_psi
        return np.where(inside, z, 0.0), np.where(inside, dz_dtau / v_nom, 0.0)


# -- builders ------------------------------------------------------------------------------------


def _side(sec: Section) -> str:
    return sec.string("side", "both", choices=SIDES)


def _where(side: str) -> str:
    return "both sides" if side == "both" else f"{side} side"


def _mm(x: float) -> str:
    return f"{x * 1e3:g} mm"


def build_flat(sec: Section, common: Common) -> RoadProfile:
    """The flat road of a ``type: flat`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    return Flat(
        spec=common.spec({}),
        speed=common.speed,
        description=common.describe(f"flat road at {common.speed.nominal_m_s:g} m/s"),
    )


def build_half_sine_bump(sec: Section, common: Common) -> RoadProfile:
    """The half-sine bump of a ``type: half_sine_bump`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    a = sec.non_negative("amplitude_m", 0.05)
    length = sec.positive("length_m", 1.0)
    start = sec.number("start_m", DEFAULT_START_M)
    side = _side(sec)
    v = common.speed.nominal_m_s
    auto = (
        f"half-sine bump {_mm(a)} high, {length:g} m long from {start:g} m ({_where(side)}); at "
        f"{v:g} m/s omega = {math.pi * v / length:.4g} rad/s "
        f"for {length / v:.4g} s"
    )
    params = {"amplitude_m": a, "length_m": length, "start_m": start, "side": side}
    return HalfSineBump(
        amplitude_m=a,
        length_m=length,
        start_m=start,
        side=side,
        spec=common.spec(params),
        speed=common.speed,
        description=common.describe(auto),
    )


def build_haversine_bump(sec: Section, common: Common) -> RoadProfile:
    """The haversine bump of a ``type: haversine_bump`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    a = sec.non_negative("amplitude_m", 0.05)
    length = sec.positive("length_m", 1.0)
    start = sec.number("start_m", DEFAULT_START_M)
    side = _side(sec)
    auto = (
        f"haversine bump {_mm(a)} high, {length:g} m long from {start:g} m ({_where(side)}) "
        f"at {common.speed.nominal_m_s:g} m/s"
    )
    params = {"amplitude_m": a, "length_m": length, "start_m": start, "side": side}
    return HaversineBump(
        amplitude_m=a,
        length_m=length,
        start_m=start,
        side=side,
        spec=common.spec(params),
        speed=common.speed,
        description=common.describe(auto),
    )


def build_step(sec: Section, common: Common) -> RoadProfile:
    """The step of a ``type: step`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    h = sec.number("height_m", 0.05)
    rise = sec.non_negative("rise_length_m", 0.0)
    start = sec.number("start_m", DEFAULT_START_M)
    side = _side(sec)
    shape = f"over {rise:g} m (half-cosine)" if rise > 0 else "ideal"
    auto = (
        f"step {'up' if h >= 0 else 'down'} {_mm(abs(h))} at {start:g} m, {shape} "
        f"({_where(side)}) at {common.speed.nominal_m_s:g} m/s"
    )
    params = {"height_m": h, "rise_length_m": rise, "start_m": start, "side": side}
    return Step(
        height_m=h,
        rise_length_m=rise,
        start_m=start,
        side=side,
        spec=common.spec(params),
        speed=common.speed,
        description=common.describe(auto),
    )


def build_pothole(sec: Section, common: Common) -> RoadProfile:
    """The pothole (haversine or flat) of a ``type: pothole`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    depth = sec.non_negative("depth_m", 0.05)
    length = sec.positive("length_m", 0.5)
    shape = sec.string("shape", "haversine", choices=("haversine", "flat"))
    start = sec.number("start_m", DEFAULT_START_M)
    side = _side(sec)
    params = {"depth_m": depth, "length_m": length, "shape": shape}
    v = common.speed.nominal_m_s
    if shape == "flat":
        edge = sec.non_negative("edge_length_m", 0.05)
        if 2.0 * edge > length:
            raise sec.error(
                "edge_length_m", f"two edges of {edge:g} m do not fit in length_m {length:g}"
            )
        params["edge_length_m"] = edge
    elif sec.has("edge_length_m"):
        raise sec.error("edge_length_m", "only applies to shape: flat")
    params.update(start_m=start, side=side)
    auto = (
        f"pothole {_mm(depth)} deep, {length:g} m long ({shape}) from {start:g} m "
        f"({_where(side)}) at {v:g} m/s"
    )
    common_kwargs = {
        "spec": common.spec(params),
        "speed": common.speed,
        "description": common.describe(auto),
        "side": side,
    }
    if shape == "flat":
        return FlatPothole(
            depth_m=depth,
            length_m=length,
            edge_length_m=params["edge_length_m"],
            start_m=start,
            **common_kwargs,
        )
    return HaversinePothole(
        amplitude_m=depth, length_m=length, start_m=start, sign=-1.0, **common_kwargs
    )


def build_sine(sec: Section, common: Common) -> RoadProfile:
    """The continuous sine of a ``type: sine`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    a = sec.non_negative("amplitude_m", 0.01)
    wavelength = sec.positive("wavelength_m", 10.0)
    start = sec.number("start_m", DEFAULT_START_M)
    side = _side(sec)
    v = common.speed.nominal_m_s
    auto = (
        f"sine {_mm(a)} amplitude, wavelength {wavelength:g} m from {start:g} m "
        f"({_where(side)}); {v / wavelength:.4g} Hz at {v:g} m/s"
    )
    params = {"amplitude_m": a, "wavelength_m": wavelength, "start_m": start, "side": side}
    return Sine(
        amplitude_m=a,
        wavelength_m=wavelength,
        start_m=start,
        side=side,
        spec=common.spec(params),
        speed=common.speed,
        description=common.describe(auto),
    )


def build_sine_sweep(sec: Section, common: Common) -> RoadProfile:
    """The sine sweep of a ``type: sine_sweep`` description section.

    Args:
        sec: the description's keys (unknown keys are refused by the caller).
        common: the keys every road shares (speed, description, seed).

    Returns:
        The road profile.

    Raises:
        ConfigError: a value out of range, naming the file and the key.
    """
    f0 = sec.positive("start_frequency_hz", 0.5)
    f1 = sec.positive("end_frequency_hz", 30.0)
    duration = sec.positive("duration_s", 40.0)
    sweep = sec.string("sweep", "logarithmic", choices=("logarithmic", "linear"))
    if sec.has("amplitude_m") and sec.has("velocity_amplitude_m_s"):
        raise sec.error(
            "velocity_amplitude_m_s",
            "give either amplitude_m (displacement) or "
            "velocity_amplitude_m_s (constant velocity), not both",
        )
    if sec.has("amplitude_m"):
        amp, vamp = sec.non_negative("amplitude_m"), None
    else:
        amp, vamp = None, sec.non_negative("velocity_amplitude_m_s", 0.05)
    taper = sec.non_negative("taper_s", 0.0)
    if 2.0 * taper > duration:
        raise sec.error(
            "taper_s", f"fade in and out of {taper:g} s do not fit in duration_s {duration:g}"
        )
    start = sec.number("start_m", DEFAULT_START_M)
    side = _side(sec)
    params = {
        "start_frequency_hz": f0,
        "end_frequency_hz": f1,
        "duration_s": duration,
        "sweep": sweep,
    }
    if amp is not None:
        params["amplitude_m"] = amp
        level = f"{_mm(amp)} displacement"
    else:
        params["velocity_amplitude_m_s"] = vamp
        level = f"{vamp:g} m/s velocity"
    params.update(taper_s=taper, start_m=start, side=side)
    v = common.speed.nominal_m_s
    auto = (
        f"{sweep} sine sweep {f0:g}-{f1:g} Hz over {duration:g} s, {level} amplitude, "
        f"from {start:g} m ({_where(side)}) at {v:g} m/s"
    )
    return SineSweep(
        f0_hz=f0,
        f1_hz=f1,
        duration_s=duration,
        sweep=sweep,
        amplitude_m=amp,
        velocity_amplitude_m_s=vamp,
        taper_s=taper,
        start_m=start,
        side=side,
        spec=common.spec(params),
        speed=common.speed,
        description=common.describe(auto),
    )


BUILDERS = {
    "flat": build_flat,
    "half_sine_bump": build_half_sine_bump,
    "haversine_bump": build_haversine_bump,
    "step": build_step,
    "pothole": build_pothole,
    "sine": build_sine,
    "sine_sweep": build_sine_sweep,
}
