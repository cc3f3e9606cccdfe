"""The road-profile interface every road type implements, and the shared wheel geometry.

Geometry. The vehicle reference travels s(t) (see :mod:`ride_road.speed`). Contact i sits at the
ground distance

    d_i(t) = s(t) + (x_i - x_lead),   x_lead = max over the contacts passed of x,

so the leading contact is at d = 0 at t = 0 and every wheel evaluates the SAME track at its own
offset: the rear wheel of a half car sees the front track delayed by wheelbase / V. Contacts
behind the leader start at negative d (the road exists there too: events are flat there, random
tracks are defined on the whole line).

Lateral. A road is one track under every contact unless the road type says otherwise: events
(bumps, steps, ...) may be restricted to one side (``side: left|right``, y > 0 is left), and
random roads can give each lateral position its own independent realisation
(``lateral: independent``; the default ``lateral: identical`` puts the same track under the left
and right wheels).

Output. ``sample`` returns the elevation z (m, up positive) and its time derivative
dz/dt = (dz/dd)(d) * V(t) (m/s), each of shape (n_contacts, n_t). It is a pure, element-wise
function of t: any chunking of t gives bit-identical values, so a ROS node sampling in chunks and
an offline engine sampling the whole run see the same road.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from ride_sim.core.contact import Contact
from ride_sim.core.parameters import whole_number

from ride_road.speed import SpeedProfile


def check_times(t_s) -> np.ndarray:
    """t_s as a 1-D float array (a scalar becomes one sample); finite values only."""
    t = np.asarray(t_s, dtype=float)
    if t.ndim == 0:
        t = t.reshape(1)
    if t.ndim != 1:
        raise ValueError(f"t_s must be one-dimensional, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t_s must be finite")
    return t


def check_contacts(contacts: Sequence[Contact]) -> list[Contact]:
    """The contacts as a list, checked.

    Raises:
        ValueError: no contacts.
        TypeError: an item that is not a :class:`~ride_road.common.Contact`.
    """
    contacts = list(contacts)
    if not contacts:
        raise ValueError("at least one contact is needed")
    for c in contacts:
        if not isinstance(c, Contact):
            raise TypeError(f"expected ride_road.Contact, got {c!r}")
    return contacts


class RoadProfile:
    """A road under a moving vehicle: elevation and its rate at each tyre contact.

    Subclasses implement :meth:`_elevation` (z and dz/dd of the track under one contact at ground
    distances d); random roads also override :meth:`sample_batch`.
    """

    #: ``type`` key of the description
    kind = "road"

    def __init__(self, *, spec: dict, speed: SpeedProfile, description: str):
        self._spec = spec
        self._speed = speed
        self._description = description

    # -- description -------------------------------------------------------------------------
    @property
    def speed_m_s(self) -> float:
        """Nominal speed in m/s (the constant speed, or the nominal one of a speed profile)."""
        return self._speed.nominal_m_s

    @property
    def speed(self) -> SpeedProfile:
        """The vehicle's speed profile along the track."""
        return self._speed

    @property
    def description(self) -> str:
        """One line for logs and plot titles."""
        return self._description

    @property
    def spec(self) -> dict:
        """The resolved description, defaults included; ``build_road(spec)`` rebuilds this road."""
        return copy.deepcopy(self._spec)

    def __repr__(self) -> str:
        """The road's type and description."""
        return f"<{type(self).__name__}: {self._description}>"

    # -- geometry ----------------------------------------------------------------------------
    def distance_m(self, t_s) -> np.ndarray:
        """Travel s(t) of the vehicle reference in m (s(0) = 0)."""
        return self._speed.distance(check_times(t_s))

    def contact_distances(self, t_s, contacts: Sequence[Contact]) -> np.ndarray:
        """Ground distance d_i(t) of each contact, shape (n_contacts, n_t)."""
        t = check_times(t_s)
        contacts = check_contacts(contacts)
        s = self._speed.distance(t)
        lead = max(c.x_m for c in contacts)
        return np.stack([s + (float(c.x_m) - lead) for c in contacts])

    # -- sampling ----------------------------------------------------------------------------
    def sample(
        self, t_s, contacts: Sequence[Contact], hold_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Elevation z (m) and dz/dt (m/s) at each contact, each shape (n_contacts, n_t).

        ``hold_s``: the samples drive a zero-order hold of this period (the loop's 1 / rate).
        A jump of the road (an ideal step, a sharp pothole edge: :meth:`jumps_m`) then adds
        jump / hold_s to dz/dt of the sample whose hold interval [t, t + hold_s) holds it (the
        ground distance d(t) <= d_jump < d(t + hold_s)), so the integral of the held velocity
        over that interval is the jump and a damped tyre passes on its impulse c * jump. Without
        ``hold_s`` a jump has dz/dt = 0 (its infinite rate is not represented). Still a pure,
        element-wise function of t for a given ``hold_s``.
        """
        t = check_times(t_s)
        contacts = check_contacts(contacts)
        d = self.contact_distances(t, contacts)
        v = self._speed.speed(t)
        jumps = self.jumps_m() if hold_s is not None else []
        if jumps:
            if not (hold_s > 0 and np.isfinite(hold_s)):
                raise ValueError(f"hold_s must be positive and finite, got {hold_s!r}")
            d_next = self.contact_distances(t + hold_s, contacts)
        z = np.empty_like(d)
        zdot = np.empty_like(d)
        done: dict = {}
        for i, contact in enumerate(contacts):
            # contacts at the same x on the same track (left and right wheels of an axle on an
            # identical road) have identical values: evaluate once
            key = (float(contact.x_m), self._track_key(contact))
            if key in done:
                j = done[key]
                z[i], zdot[i] = z[j], zdot[j]
                continue
            done[key] = i
            zi, slope = self._elevation(d[i], contact)
            z[i] = zi
            zdot[i] = slope * v
            for d_jump, rise_m in jumps:
                if not self._jump_under(contact):
                    continue
                inside = (d[i] <= d_jump) & (d_jump < d_next[i])
                zdot[i] = np.where(inside, zdot[i] + rise_m / hold_s, zdot[i])
        return z, zdot

    def jumps_m(self) -> list[tuple[float, float]]:
        """Where the track jumps: (ground distance m, rise m) pairs; none for a continuous road."""
        return []

    def _jump_under(self, contact: Contact) -> bool:
        """Whether the jumps lie under ``contact`` (events restricted to one side say no)."""
        return True

    def sample_batch(
        self,
        t_s,
        contacts: Sequence[Contact],
        n_realisations: int,
        seed: int,
        hold_s: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Elevation and dz/dt of ``n_realisations`` realisations, shape (n_real, n_contacts, n_t).

        Realisation i is the road built with seed ``seed + i``. A deterministic road has one
        realisation, repeated; ``hold_s`` as in :meth:`sample` (a jump's velocity pulse).
        """
        n = check_realisations(n_realisations, seed)
        z, zdot = self.sample(t_s, contacts, hold_s=hold_s)
        return (np.repeat(z[np.newaxis], n, axis=0), np.repeat(zdot[np.newaxis], n, axis=0))

    def _elevation(self, d: np.ndarray, contact: Contact) -> tuple[np.ndarray, np.ndarray]:
        """z(d) and dz/dd(d) of the track under ``contact``; d is 1-D."""
        raise NotImplementedError

    def _track_key(self, contact: Contact):
        """Contacts with equal keys run on the same track (default: one track for all)."""
        return


def check_realisations(n_realisations, seed) -> int:
    """``n_realisations`` as int, checked together with ``seed``.

    Raises:
        ConfigError: ``n_realisations`` is not a whole number >= 1, or ``seed`` not one >= 0
            (a ValueError).
    """
    n = whole_number(n_realisations, "n_realisations", minimum=1)
    whole_number(seed, "seed", minimum=0)
    return n


SIDES = ("both", "left", "right")


def on_side(side: str, contact: Contact) -> bool:
    """Whether an event restricted to ``side`` lies under ``contact`` (y > 0 is left)."""
    if side == "both":
        return True
    return contact.y_m > 0 if side == "left" else contact.y_m < 0


def cosine_ramp(d: np.ndarray, start_m: float, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 0 -> 1 ramp r(d) = (1 - cos(pi u)) / 2, u = (d - start) / length, and dr/dd.

    Exactly 0 for d <= start and exactly 1 for d >= start + length; the slope is continuous
    (zero at both ends). A zero length is an ideal step (1 from d >= start on, slope 0).
    """
    if length_m == 0.0:
        return np.where(d >= start_m, 1.0, 0.0), np.zeros_like(d)
    end_m = start_m + length_m
    u = (d - start_m) / length_m
    inside = (d > start_m) & (d < end_m)
    r = np.where(d >= end_m, 1.0, np.where(inside, 0.5 * (1.0 - np.cos(np.pi * u)), 0.0))
    dr = np.where(inside, 0.5 * np.pi / length_m * np.sin(np.pi * u), 0.0)
    return r, dr
