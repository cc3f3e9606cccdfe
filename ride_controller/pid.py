"""Discrete PID loops on measured plant outputs, driving suspension or seat actuators.

Each loop measures one signal m (a plant output or a linear combination of outputs, see
:mod:`ride_controller.signals`), forms the error e = R - m (R the loop's reference, 0 by
default) and computes v = Kp e + I + D (parallel form, the seed's); the loop's actuator factors
turn v into forces (N, positive pushing the actuator's points apart); loops sharing actuators
add. The integral is backward Euler (default) or Tustin, the derivative filtered by a first-order
lag and discretised step-invariantly. Forces are limited as the plant limits them, with
conditional integration (default) or back-calculation against windup. ``reset`` starts without
a derivative kick (``reset(forces)``: bumpless hand-over), and while no limit is reached the
controller has an LTI form (:meth:`PIDController.linear_state_space`). The law in full, sign
convention included: ride_controller/README.md, "The discrete PID law".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import numpy as np

from ride_sim.core.errors import ConfigError

from ride_controller.common import ActuatorLimits
from ride_controller.signals import describe, sensor_matrix

INTEGRAL_METHODS = {"backward_euler": 1.0, "tustin": 0.5}
ANTI_WINDUP = ("conditional", "back_calculation", "none")
DERIVATIVE_ON = ("measurement", "error")
# [A] The Simulink PID block's default derivative filter coefficient N = 100 rad/s, i.e. a
# first-order filter of 10 ms; the seed built its loop in Simulink.
DEFAULT_DERIVATIVE_FILTER_S = 0.01


@dataclass(frozen=True)
class PIDGains:
    """Parallel-form gains: force per unit error (p), error-second (i) and error rate (d)."""

    p: float
    i: float = 0.0
    d: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """The gains as ``{p, i, d}``."""
        return {"p": self.p, "i": self.i, "d": self.d}

    def __str__(self) -> str:
        """The gains as ``P=.. I=.. D=..``."""
        return f"P={self.p:.6g} I={self.i:.6g} D={self.d:.6g}"


@dataclass
class PIDLoop:
    """One loop: measurement terms {output: weight}, gains, actuator factors {actuator: factor}."""

    name: str
    terms: Mapping[str, float]
    gains: PIDGains
    actuators: Mapping[str, float]
    reference: float = 0.0
    integral: str = "backward_euler"
    derivative_filter_s: float | None = DEFAULT_DERIVATIVE_FILTER_S
    derivative_filter_n: float | None = None
    derivative_on: str = "measurement"
    tracking_time_s: float | None = None
    measure_text: str | None = None  # the measurement as written (kept when a file is written back)

    def __post_init__(self) -> None:
        """Check the loop's options.

        Raises:
            ConfigError: an unknown integral method or derivative_on, or a gain that is not finite.
        """
        if self.integral not in INTEGRAL_METHODS:
            raise ConfigError(
                f"unknown integral method '{self.integral}' ({', '.join(INTEGRAL_METHODS)})"
            )
        if self.derivative_on not in DERIVATIVE_ON:
            raise ConfigError(
                f"unknown derivative_on '{self.derivative_on}' ({', '.join(DERIVATIVE_ON)})"
            )
        for k in ("p", "i", "d"):
            if not math.isfinite(getattr(self.gains, k)):
                raise ConfigError(f"gain {k} of loop '{self.name}' must be finite")

    @property
    def filter_time_s(self) -> float:
        """Tf of the derivative filter (0: backward difference)."""
        if self.derivative_filter_n is not None:
            if self.gains.d == 0.0:
                return 0.0
            if self.gains.p == 0.0:
                raise ConfigError(
                    f"loop '{self.name}': derivative_filter_n needs Td = Kd/Kp, but Kp = 0; "
                    "give derivative_filter_s instead"
                )
            return abs(self.gains.d / self.gains.p) / self.derivative_filter_n
        return float(self.derivative_filter_s or 0.0)

    def default_tracking_time_s(self, dt: float) -> float:
        """The back-calculation tracking time Tt in s at period ``dt``.

        ``tracking_time_s`` when given; else sqrt(Ti Td), or Ti without a D term (Astrom and
        Hagglund); else 10 dt. Never below dt.
        """
        g = self.gains
        if self.tracking_time_s is not None:
            return self.tracking_time_s
        if g.p != 0.0 and g.i != 0.0:
            ti = abs(g.p / g.i)
            td = abs(g.d / g.p)
            return max(math.sqrt(ti * td) if td > 0 else ti, dt)
        return max(10 * dt, dt)

    def measurement_text(self) -> str:
        """The measurement as written (or as described from its terms)."""
        return self.measure_text or describe(self.terms)


@dataclass
class _Coefficients:
    kp: np.ndarray
    ki_dt: np.ndarray
    beta: np.ndarray
    gd: np.ndarray  # Kd / Tf, or Kd / dt for a backward difference
    a: np.ndarray  # derivative filter pole
    has_i: np.ndarray
    has_d: np.ndarray


@dataclass
class _Memory:
    """What a PID controller remembers between samples (per loop; ``prev`` per actuator)."""

    xi: np.ndarray  # integrator, N of loop output
    xf: np.ndarray  # derivative filter memory
    prev: np.ndarray  # the forces of the last sample, N
    last_e: np.ndarray  # the errors of the last sample
    first: bool = True  # no sample yet: the next one initialises xf (and the preload)
    preload: np.ndarray | None = None  # forces to start from (bumpless), N


def loop_coefficients(loops: Sequence[PIDLoop], dt: float) -> _Coefficients:
    """The discrete coefficients of every loop at the sample time ``dt`` (s), arrays over loops."""
    kp, ki_dt, beta, gd, a = [], [], [], [], []
    for lp in loops:
        g = lp.gains
        kp.append(g.p)
        ki_dt.append(g.i * dt)
        beta.append(INTEGRAL_METHODS[lp.integral])
        tf = lp.filter_time_s
        if g.d == 0.0:
            gd.append(0.0)
            a.append(0.0)
        elif tf > 0.0:
            gd.append(g.d / tf)
            a.append(math.exp(-dt / tf))
        else:
            gd.append(g.d / dt)
            a.append(0.0)
    kp_a = np.array(kp)
    return _Coefficients(
        kp_a,
        np.array(ki_dt),
        np.array(beta),
        np.array(gd),
        np.array(a),
        np.array([lp.gains.i != 0.0 for lp in loops]),
        np.array([lp.gains.d != 0.0 for lp in loops]),
    )


class PIDController:
    """Discrete PID loops as a :class:`ride_sim.core.controller.Controller` (module docstring).

    ``force_limit_n`` and ``rate_limit_n_s`` map actuator names to limits (missing: unlimited);
    :func:`ride_controller.loader.build_controller` fills them from the model.
    """

    def __init__(
        self,
        loops: Sequence[PIDLoop],
        *,
        rate_hz: float,
        name: str = "pid",
        force_limit_n: Mapping[str, float] | None = None,
        rate_limit_n_s: Mapping[str, float] | None = None,
        limit_rate: bool = True,
        anti_windup: str = "conditional",
        actuator_order: Sequence[str] | None = None,
    ):
        if not loops:
            raise ConfigError("a PID controller needs at least one loop")
        if anti_windup not in ANTI_WINDUP:
            raise ConfigError(f"unknown anti_windup '{anti_windup}' ({', '.join(ANTI_WINDUP)})")
        if not rate_hz > 0:
            raise ConfigError(f"rate_hz must be positive, got {rate_hz!r}")
        self.name = name
        self.loops = list(loops)
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.anti_windup = anti_windup
        names, self.W = sensor_matrix([lp.terms for lp in self.loops])
        self.sensor_names: tuple[str, ...] = tuple(names)
        acts: list[str] = []
        for lp in self.loops:
            for a in lp.actuators:
                if a not in acts:
                    acts.append(a)
        if actuator_order is not None:
            acts = [a for a in actuator_order if a in acts] + [
                a for a in acts if a not in actuator_order
            ]
        self.actuator_names: tuple[str, ...] = tuple(acts)
        self.G = np.zeros((len(acts), len(self.loops)))
        for j, lp in enumerate(self.loops):
            for a, c in lp.actuators.items():
                self.G[acts.index(a), j] += float(c)
        self._G_pinv = np.linalg.pinv(self.G)
        fl = force_limit_n or {}
        rl = rate_limit_n_s or {}
        self.limits = ActuatorLimits(
            np.array([fl.get(a, math.inf) for a in acts], dtype=float),
            np.array([rl.get(a, math.inf) for a in acts], dtype=float),
            self.dt,
            limit_rate,
        )
        self.reference = np.array([lp.reference for lp in self.loops], dtype=float)
        self._on_measurement = np.array([lp.derivative_on == "measurement" for lp in self.loops])
        self._c = loop_coefficients(self.loops, self.dt)
        self._tt = np.array([lp.default_tracking_time_s(self.dt) for lp in self.loops])
        n = len(self.loops)
        self._mem = _Memory(np.zeros(n), np.zeros(n), np.zeros(len(acts)), np.zeros(n))
        self.saturated_samples = 0
        # one loop on one actuator (a quarter car's): update() on Python floats, see _update_one
        self._one = len(self.loops) == 1 and len(acts) == 1
        self._scalars = self._scalar_coefficients()

    # -- coefficients --------------------------------------------------------------------------
    # -- Controller protocol -------------------------------------------------------------------
    def reset(self, forces: Sequence[float] | None = None) -> None:
        """Initial state; ``forces`` (one per actuator) preloads the integrators (bumpless)."""
        mem = self._mem
        mem.xi[:] = 0.0
        mem.xf[:] = 0.0
        mem.first = True
        mem.last_e[:] = 0.0
        self.saturated_samples = 0
        if forces is None:
            mem.prev[:] = 0.0
            mem.preload = None
        else:
            f = np.asarray(forces, dtype=float)
            if f.shape != mem.prev.shape:
                raise ConfigError(
                    f"reset expects {len(self.actuator_names)} forces "
                    f"({', '.join(self.actuator_names)}), "
                    f"got shape {f.shape}"
                )
            mem.prev[:] = f
            mem.preload = f.copy()

    def _scalar_coefficients(self) -> tuple[float, ...]:
        c = self._c
        return (
            float(c.kp[0]),
            float(c.ki_dt[0]),
            float(c.beta[0]),
            float(c.gd[0]),
            float(c.a[0]),
            bool(c.has_i[0]),
            float(self.G[0, 0]),
            float(self._G_pinv[0, 0]),
            float(self.reference[0]),
            bool(self._on_measurement[0]),
        )

    def update(self, sensors: np.ndarray) -> np.ndarray:
        """Force commands for one sample's sensor values (SI units, ``sensor_names`` order).

        Returns:
            Forces in N, ``actuator_names`` order, after the actuators' force (and rate) limits.
        """
        if self._one:
            return self._update_one(sensors)
        return self._update_vector(sensors)

    def _update_one(self, sensors: np.ndarray) -> np.ndarray:
        """:meth:`_update_vector` for one loop on one actuator, on Python floats.

        The same operations in the same order, so the same result to the last bit (a test
        checks it), at a fraction of the cost: numpy's per-call overhead on one-element arrays
        dominates a co-simulation step (measured: bench/DESIGN_NOTES.md, "ride_controller:
        measured figures").
        """
        kp, ki_dt, beta, gd, a, has_i, g, g_pinv, reference, on_measurement = self._scalars
        mem = self._mem
        m = float((self.W @ np.asarray(sensors, dtype=float))[0])
        e = reference - m
        d = -m if on_measurement else e
        if mem.first:
            mem.xf[0] = d
            mem.first = False
            if mem.preload is not None:
                want = g_pinv * float(mem.preload[0])
                mem.xi[0] = want - (kp + beta * ki_dt) * e if has_i else 0.0
                mem.preload = None
        xi = float(mem.xi[0])
        xf = float(mem.xf[0])
        v = kp * e + xi + beta * ki_dt * e + gd * (d - xf)
        f = g * v
        limits = self.limits
        force_limit = float(limits.force_limit_n[0])
        lo, hi = -force_limit, force_limit
        if limits.limit_rate:
            step = float(limits.rate_limit_n_s[0]) * limits.dt
            prev = float(mem.prev[0])
            lo = max(lo, prev - step)
            hi = min(hi, prev + step)
        fs = min(max(f, lo), hi)
        high = f > hi
        low = f < lo
        if high or low:
            self.saturated_samples += 1
        di = ki_dt * e
        if self.anti_windup == "conditional":
            push = g * di
            if (push > 0 and high) or (push < 0 and low):
                di = 0.0
        elif self.anti_windup == "back_calculation":
            di = di + ((self.dt / float(self._tt[0])) * (g_pinv * (fs - f)) if has_i else 0.0)
        mem.xi[0] = xi + di
        mem.xf[0] = a * xf + (1.0 - a) * d
        mem.prev[0] = fs
        mem.last_e[0] = e
        return np.array([fs])

    def _update_vector(self, sensors: np.ndarray) -> np.ndarray:
        c = self._c
        mem = self._mem
        m = self.W @ np.asarray(sensors, dtype=float)
        e = self.reference - m
        d = np.where(self._on_measurement, -m, e)
        if mem.first:
            mem.xf[:] = d
            mem.first = False
            if mem.preload is not None:
                want = self._G_pinv @ mem.preload
                mem.xi[:] = np.where(c.has_i, want - (c.kp + c.beta * c.ki_dt) * e, 0.0)
                mem.preload = None
        v = c.kp * e + mem.xi + c.beta * c.ki_dt * e + c.gd * (d - mem.xf)
        F = self.G @ v
        lo, hi = self.limits.bounds(mem.prev)
        Fs = np.clip(F, lo, hi)
        high = F > hi
        low = F < lo
        if high.any() or low.any():
            self.saturated_samples += 1
        di = c.ki_dt * e
        if self.anti_windup == "conditional":
            push = self.G * di[np.newaxis, :]
            blocked = (((push > 0) & high[:, np.newaxis]) | ((push < 0) & low[:, np.newaxis])).any(
                axis=0
            )
            di = np.where(blocked, 0.0, di)
        elif self.anti_windup == "back_calculation":
            di = di + np.where(c.has_i, (self.dt / self._tt) * (self._G_pinv @ (Fs - F)), 0.0)
        mem.xi += di
        mem.xf = c.a * mem.xf + (1.0 - c.a) * d
        mem.prev[:] = Fs
        mem.last_e[:] = e
        return Fs.copy()

    # -- online changes ------------------------------------------------------------------------
    def set_gains(self, loop: str | int, gains: PIDGains, bumpless: bool = True) -> None:
        """Change one loop's gains between samples.

        With ``bumpless`` the integrator absorbs the change of the proportional term at the last
        error, so the output does not jump.
        """
        j = loop if isinstance(loop, int) else [lp.name for lp in self.loops].index(loop)
        old = self._c
        self.loops[j] = replace(self.loops[j], gains=gains)
        self._c = loop_coefficients(self.loops, self.dt)
        self._scalars = self._scalar_coefficients()
        self._tt[j] = self.loops[j].default_tracking_time_s(self.dt)
        if bumpless and not self._mem.first:
            e = self._mem.last_e[j]
            self._mem.xi[j] += (
                old.kp[j]
                + old.beta[j] * old.ki_dt[j]
                - self._c.kp[j]
                - self._c.beta[j] * self._c.ki_dt[j]
            ) * e

    @property
    def integrator_n(self) -> np.ndarray:
        """The integrator state of every loop (N of loop output)."""
        return self._mem.xi.copy()

    # -- linear form ---------------------------------------------------------------------------
    def linear_state_space(
        self, dt: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Discrete (Ac, Bc, Cc, Dc), sensors -> forces, valid while no limit is reached.

        States per loop: the integrator (when Ki != 0) and the derivative memory (when Kd != 0).
        ``dt`` defaults to the controller's own period.
        """
        return pid_state_space(self, self.dt if dt is None else float(dt))

    def linear_initial_state(self, sensors0: np.ndarray) -> np.ndarray:
        """xc_0 matching the bumpless start for first sensors s_0 (a vector, or columns)."""
        return pid_initial_state(self, sensors0)

    # -- description ---------------------------------------------------------------------------
    def spec(self) -> dict:
        """The description that rebuilds this controller (a controller file's entry)."""
        loops = {}
        for lp in self.loops:
            entry = {
                "measure": lp.measurement_text(),
                "gains": lp.gains.as_dict(),
                "actuators": dict(lp.actuators),
                "reference": lp.reference,
                "integral": lp.integral,
                "derivative_on": lp.derivative_on,
            }
            if lp.derivative_filter_n is not None:
                entry["derivative_filter_n"] = lp.derivative_filter_n
            else:
                entry["derivative_filter_s"] = lp.filter_time_s
            loops[lp.name] = entry
        return {
            "type": "pid",
            "name": self.name,
            "anti_windup": self.anti_windup,
            "limit_rate": self.limits.limit_rate,
            "loops": loops,
        }

    def describe(self) -> str:
        """One line per loop: its gains, measurement and actuators."""
        return "; ".join(
            f"{lp.name}: {lp.gains} on {lp.measurement_text()} -> "
            + ", ".join(f"{c:g}*{a}" for a, c in lp.actuators.items())
            for lp in self.loops
        )


def _check_linear(ctl: PIDController) -> None:
    if np.any(ctl.reference != 0.0):
        raise ConfigError(
            "the LTI form needs every loop's reference at 0 "
            "(a nonzero reference adds a constant input)"
        )


def pid_state_space(
    ctl: PIDController, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete (Ac, Bc, Cc, Dc) of ``ctl`` at step ``dt`` (s), sensors -> forces.

    Valid while no limit is reached. States per loop: the integrator (when Ki != 0) and the
    derivative memory (when Kd != 0).

    Raises:
        ConfigError: A loop's reference is not 0.
    """
    _check_linear(ctl)
    c = loop_coefficients(ctl.loops, dt)
    ns = len(ctl.sensor_names)
    rows_a, rows_b, cols_c = [], [], []
    D = np.zeros((len(ctl.actuator_names), ns))
    for j in range(len(ctl.loops)):
        w = ctl.W[j]
        g = ctl.G[:, j]
        # v = -(kp + beta ki dt + gd) w.s + xI - gd xf
        D += np.outer(g, -(c.kp[j] + c.beta[j] * c.ki_dt[j] + c.gd[j]) * w)
        if c.has_i[j]:
            rows_a.append(("i", j))
            rows_b.append(-c.ki_dt[j] * w)
            cols_c.append(g)
        if c.has_d[j]:
            rows_a.append(("d", j))
            rows_b.append(-(1.0 - c.a[j]) * w)
            cols_c.append(-c.gd[j] * g)
    nx = len(rows_a)
    A = np.zeros((nx, nx))
    for r, (kind, j) in enumerate(rows_a):
        A[r, r] = 1.0 if kind == "i" else c.a[j]
    B = np.array(rows_b).reshape(nx, ns)
    C = np.array(cols_c).T.reshape(len(ctl.actuator_names), nx)
    return A, B, C, D


def pid_initial_state(ctl: PIDController, sensors0: np.ndarray) -> np.ndarray:
    """The state of :func:`pid_state_space` matching ``ctl``'s bumpless start.

    ``sensors0`` holds the first sensors s_0: a vector, or one column per case.

    Raises:
        ConfigError: A loop's reference is not 0.
    """
    _check_linear(ctl)
    s0 = np.asarray(sensors0, dtype=float)
    m0 = ctl.W @ s0
    rows = []
    for j in range(len(ctl.loops)):
        if ctl._c.has_i[j]:
            rows.append(np.zeros_like(m0[j]))
        if ctl._c.has_d[j]:
            rows.append(-m0[j])
    if not rows:
        return np.zeros((0,) + s0.shape[1:])
    return np.array(rows)
