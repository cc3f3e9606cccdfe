"""Vehicle travel along the road: constant speed or a piecewise-linear speed profile.

The vehicle reference travels s(t) with s(0) = 0. With a constant speed V, s = V t. With a speed
profile given as breakpoints [[t_0 = 0, v_0], [t_1, v_1], ...] the speed is linear between the
breakpoints and held at the end values outside them (so s = v_0 t for t < 0); s(t) is the exact
integral of that piecewise-linear speed (a quadratic in each segment), not a numerical
quadrature.
"""

from __future__ import annotations

import numpy as np

from ride_sim.core.config import Section
from ride_sim.core.errors import ConfigError


class SpeedProfile:
    """Speed V(t) and travel s(t) of the vehicle reference.

    ``nominal_m_s`` is the speed used where a road is defined in time (the sine sweep's
    frequencies) and the one recorded as the run's speed. ``breakpoints`` is ``None`` for a
    constant speed, else an (m, 2) array of [t_s, speed_m_s] rows with t_0 = 0, strictly
    increasing times and speeds >= 0.
    """

    def __init__(self, nominal_m_s: float, breakpoints: np.ndarray | None = None):
        self.nominal_m_s = float(nominal_m_s)
        self.breakpoints = None if breakpoints is None else np.array(breakpoints, dtype=float)
        if self.breakpoints is not None:
            t = self.breakpoints[:, 0]
            v = self.breakpoints[:, 1]
            self._t = t
            self._v = v
            dt = np.diff(t)
            self._accel = np.append(np.diff(v) / dt, 0.0)
            self._s = np.concatenate([[0.0], np.cumsum(0.5 * (v[:-1] + v[1:]) * dt)])

    @property
    def is_constant(self) -> bool:
        """Whether the speed is constant (no breakpoints)."""
        return self.breakpoints is None

    def speed(self, t_s: np.ndarray) -> np.ndarray:
        """V(t) in m/s, same shape as t_s."""
        t = np.asarray(t_s, dtype=float)
        if self.breakpoints is None:
            return np.full(t.shape, self.nominal_m_s)
        k, tau, accel = self._segment(t)
        return self._v[k] + accel * tau

    def distance(self, t_s: np.ndarray) -> np.ndarray:
        """s(t) in m (exact integral of V), same shape as t_s; s(0) = 0."""
        t = np.asarray(t_s, dtype=float)
        if self.breakpoints is None:
            return self.nominal_m_s * t
        k, tau, accel = self._segment(t)
        return self._s[k] + self._v[k] * tau + 0.5 * accel * tau * tau

    def _segment(self, t: np.ndarray):
        k = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 1)
        tau = t - self._t[k]
        # Before t_0 = 0 the first speed is held: no acceleration there.
        accel = np.where(t < self._t[0], 0.0, self._accel[k])
        return k, tau, accel

    def to_spec(self) -> dict:
        """The keys that rebuild this speed: speed_m_s and, when not constant, speed_profile."""
        out: dict = {"speed_m_s": self.nominal_m_s}
        if self.breakpoints is not None:
            out["speed_profile"] = [[float(t), float(v)] for t, v in self.breakpoints]
        return out


DEFAULT_SPEED_M_S = 20.0


def parse_speed(
    section: Section, *, override_m_s: float | None = None, default_m_s: float = DEFAULT_SPEED_M_S
) -> SpeedProfile:
    """Read ``speed_m_s`` and the optional ``speed_profile`` of a road description.

    ``speed_profile`` is a list of [t_s, speed_m_s] pairs (t_0 = 0, times strictly increasing,
    speeds >= 0). Without ``speed_m_s`` the nominal speed is then the profile's mean speed over
    its breakpoints (distance / time span). ``override_m_s`` (the ``speed_m_s=`` argument of
    build_road, the ``--speed`` option) replaces a constant speed; combined with a speed
    profile it is refused, since it is not clear which one is meant.
    """
    profile = None
    if section.has("speed_profile"):
        raw = section.raw("speed_profile")
        key = "speed_profile"
        if not isinstance(raw, list) or len(raw) < 2:
            raise section.error(key, "expected a list of at least two [t_s, speed_m_s] pairs")
        rows = []
        for i, row in enumerate(raw):
            if (
                not isinstance(row, (list, tuple))
                or len(row) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in row)
            ):
                raise section.error(f"{key}[{i}]", f"expected [t_s, speed_m_s], got {row!r}")
            t, v = float(row[0]), float(row[1])
            if not (np.isfinite(t) and np.isfinite(v)):
                raise section.error(f"{key}[{i}]", f"values must be finite, got {row!r}")
            if v < 0:
                raise section.error(f"{key}[{i}]", f"speed must be >= 0, got {v:g}")
            if i == 0 and t != 0.0:
                raise section.error(
                    f"{key}[0]", f"the first breakpoint must be at t_s = 0, got {t:g}"
                )
            if i > 0 and t <= rows[-1][0]:
                raise section.error(
                    f"{key}[{i}]", f"time {t:g} is not greater than the previous {rows[-1][0]:g}"
                )
            rows.append((t, v))
        profile = np.array(rows)
    if override_m_s is not None:
        if profile is not None:
            raise section.error(
                "speed_profile",
                "a speed override (speed_m_s argument, --speed) cannot be "
                "combined with a speed profile",
            )
        if (
            isinstance(override_m_s, bool)
            or not isinstance(override_m_s, (int, float))
            or not np.isfinite(override_m_s)
            or override_m_s <= 0
        ):
            raise ConfigError(
                f"must be a finite speed > 0 m/s, got {override_m_s!r}",
                source="argument",
                key="speed_m_s",
            )
        section.raw("speed_m_s", None)  # mark as known: the override replaces it
        return SpeedProfile(float(override_m_s))
    if profile is None:
        return SpeedProfile(section.positive("speed_m_s", default_m_s))
    if section.has("speed_m_s"):
        nominal = section.positive("speed_m_s")
    else:
        span = profile[-1, 0] - profile[0, 0]
        nominal = float(
            np.sum(0.5 * (profile[:-1, 1] + profile[1:, 1]) * np.diff(profile[:, 0])) / span
        )
        if nominal <= 0:
            raise section.error(
                "speed_profile",
                "the mean speed of the profile must be > 0 "
                "(or give speed_m_s as the nominal speed)",
            )
    return SpeedProfile(nominal, profile)
