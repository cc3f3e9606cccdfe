"""The physical limit of a sweep's Pareto axes: the envelope of LQ-optimal full-state feedback.

Following Hrovat's performance envelopes (D. Hrovat, "Survey of advanced suspension developments
and related optimal control applications", Automatica 33(10), 1997): on a random road of white
road *velocity*, the r.m.s. values a linear suspension can reach are bounded by the LQ optima of
the weighted sum of their mean squares; sweeping the weights traces the bound.

The road. An ISO 8608 class has the displacement PSD Gd(n) = Gd(n0) (n / n0)^-2 (n0 = 0.1
cycles/m, one-sided, m^3). At speed v its time-frequency PSD is Gd(n0) n0^2 v / f^2, so the road
velocity dz/dt has the flat one-sided PSD W = (2 pi n0)^2 Gd(n0) v (m^2/s^2 per Hz): white. At the
loop rate fs (step dt = 1 / fs) the road is a white sequence e_k ~ N(0, sigma^2),
sigma^2 = W fs / 2 (a sequence held over each step has the PSD W at low frequency), integrated
with the leak of the ISO 8608 band's lower end, n00 = 0.011 cycles/m (f_c = n00 v):
z_{k+1} = phi z_k + dt e_k, phi = exp(-2 pi f_c dt), and the plant's ZOH input is
(z_k, (z_{k+1} - z_k) / dt) as in ``engine.simulate``. The height PSD is then
Gd(n0) n0^2 / (n00^2 + n^2), the project's ``filtered_noise`` ISO road (config
``iso8608_C_filtered_noise``): the class PSD above 7 n00, flat below n00. Without the leak the
height would be a random walk; a controller that feeds back absolute positions (``lqr``) or
integrates body velocity (the PID controllers) ties the body to an absolute height and would
have no stationary travel. The road has no
upper band limit (2.83 cycles/m in the harmonic generator), so its r.m.s. values are *not* those of a sweep on ``iso8608_C``:
above the band (57 Hz at 20 m/s) it adds tyre deflection the harmonic road does not have. Every
comparison with the envelope is therefore made on this road: a design's own r.m.s. values on it
are computed exactly (:func:`closed_loop_rms`, a linear loop) or from a long simulation on
:class:`WhiteVelocityRoad` (a loop that is not linear: semi-active dampers, clipped forces).

The quantities (the envelope's axes, all r.m.s. over the stationary response):

- ``head_a_w_m_s2``: the Wk-weighted head acceleration (ISO 2631-1), with the Wk filter the
  metrics use at this rate (:func:`ride_sim.core.iso2631.sos_coefficients`) appended to the
  state, so the Lyapunov r.m.s. is exactly the expected a_w of the simulated signal (without the
  start-up transient);
- ``tyre_load_ratio_rms``: dynamic / static tyre load;
- ``suspension_travel_rms_m``: suspension deflection from static.

The road height z is a state of the loop. A mode exactly on the unit circle that the road
cannot excite (the constant offset between an integrator of body velocity and the body's
displacement) stays at rest and is projected out; one the road excites makes the r.m.s.
infinite (an error). Excited means a relative coupling above :data:`COUPLING_TOLERANCE`
(|l G| / (|l| |G|), l the mode's left null vector found by SVD, in balanced coordinates), so
that rounding (1e-13) is not taken for a road input.

The LQ problem: state X = [x, p_1 .. p_d, z, w] (the plant, the d commands in flight, the road
height, the Wk filter), decision c_k acting from step k + d (the loop's actuator delay, d = 1 by
default), cost E[a_w^2 / A0^2 + q_t r_t^2 / T0^2 + q_s s^2 / S0^2 + rho (c / F0)^2] with A0, T0, S0
the passive values and F0 the actuator's force limit; rho = 1e-6 makes the force nearly free (the
bound is of the ride, not of the effort). ``scipy.linalg.solve_discrete_are`` gives the gain,
``scipy.linalg.solve_discrete_lyapunov`` the stationary covariance. Full state means the
controller knows every state, the road height and tyre deflection included. For
a Gaussian road the LQ optimum is the optimum over every causal controller, linear or not, of
that class: what the envelope bounds (on this road model, in stationary r.m.s.) is any force
across the suspension that is a function of the past states, held over each sample (ZOH) and
acting d steps after it is decided, with the small force cost rho (c / F0)^2 counted (a design
whose forces are far above F0 could pass the ride-only bound by up to rho times its mean
(c / F0)^2). It is *not* a strict bound for a semi-active damper: its force -c_k v(t) follows the
stroke rate within the sample and acts in the sample its c is set, which that class does not
include (its c's response time aside), so a damper's r.m.s. values could in principle lie below
the envelope; the shipped ``skyhook_semi_active`` lies well above it (README table), which is a
measurement, not a guarantee.

A design's distance from the envelope (:func:`envelope_gap`): the lowest head a_w any full-state
controller reaches with tyre load and travel r.m.s. no larger than the design's, found exactly by
the Lagrange dual of that constrained problem (concave in the two multipliers, its gradient the
constraint residuals of the LQ solution), and the gap 1 - a_w(best) / a_w(design).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import scipy.linalg

from ride_sim.core.errors import ConfigError

N0_CYCLES_M = 0.1
MIN_FORCE_WEIGHT = 1e-9      # per (force / force limit)^2: the Riccati equation needs R > 0
NEUTRAL_TOLERANCE = 1e-8
#: A mode on the unit circle is excited by the road when |l G| > COUPLING_TOLERANCE |l| |G| (l its
#: left null vector, G the road's input column, both in the balanced coordinates the Lyapunov
#: equation is solved in). Rounding leaves ~1e-13 (quarter_car_2dof with pid_tuned: the offset
#: between the integral of body velocity and the body's height, 1.3e-13); a mode the road drives
#: couples at the order of the loop's own states (1e-3 and more).
COUPLING_TOLERANCE = 1e-9
CUTOFF_CYCLES_M = 0.011      # n00 of the road's leak: the ISO 8608 band's lower end (module docstring)
AXES = ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_rms_m")


def road_velocity_psd(gd_n0_m3: float, speed_m_s: float) -> float:
    """One-sided PSD of dz/dt, m^2/s^2 per Hz, of Gd(n) = Gd(n0) (n / n0)^-2 driven at ``speed_m_s``."""
    return (2.0 * math.pi * N0_CYCLES_M) ** 2 * float(gd_n0_m3) * float(speed_m_s)


def road_velocity_variance(gd_n0_m3: float, speed_m_s: float, rate_hz: float) -> float:
    """Variance of the white road sequence e_k per step, m^2/s^2: W fs / 2 (module docstring)."""
    return road_velocity_psd(gd_n0_m3, speed_m_s) * float(rate_hz) / 2.0


def road_leak(speed_m_s: float, rate_hz: float, cutoff_cycles_m: float = CUTOFF_CYCLES_M) -> float:
    """phi = exp(-2 pi n00 v / fs) of z_{k+1} = phi z_k + dt e_k."""
    return math.exp(-2.0 * math.pi * cutoff_cycles_m * speed_m_s / rate_hz)


def with_road(A: np.ndarray, Bz: np.ndarray, Bv: np.ndarray, C: np.ndarray, Dz: np.ndarray, Dv: np.ndarray,
              phi: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, G, C, Dv) of a loop with road inputs (z, dz/dt) driven by the module's road: the state
    [X, z] and the white e_k as the input; dz/dt = (z_{k+1} - z_k) / dt = (phi - 1) / dt z_k + e_k."""
    n = A.shape[0]
    leak = (phi - 1.0) / dt
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[:n, n] = Bz + leak * Bv
    Aa[n, n] = phi
    G = np.concatenate([Bv, [dt]])[:, None]
    Ca = np.hstack([C, (Dz + leak * Dv)[:, None]])
    return Aa, G, Ca, Dv.copy()


class WhiteVelocityRoad:
    """The envelope's road as an engine road (module docstring), z_0 = 0, on a uniform time grid at
    ``rate_hz``, one track under every contact; realisation ``seed``."""

    def __init__(self, gd_n0_m3: float, speed_m_s: float, rate_hz: float, seed: int,
                 cutoff_cycles_m: float = CUTOFF_CYCLES_M):
        self.sigma_m_s = math.sqrt(road_velocity_variance(gd_n0_m3, speed_m_s, rate_hz))
        self.phi = road_leak(speed_m_s, rate_hz, cutoff_cycles_m)
        self.rate_hz, self.seed = float(rate_hz), int(seed)
        self.description = f"white road velocity, Gd(n0) {gd_n0_m3:g} m^3 at {speed_m_s:g} m/s"

    def _series(self, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        from scipy.signal import lfilter

        e = np.random.default_rng(seed).standard_normal(n + 1) * self.sigma_m_s
        dt = 1.0 / self.rate_hz
        # z_{k+1} = phi z_k + dt e_k, z_0 = 0
        z = lfilter([0.0, dt], [1.0, -self.phi], e)
        return z[:n], (z[1:] - z[:n]) / dt

    def _check(self, t_s: np.ndarray) -> int:
        t = np.asarray(t_s, dtype=float)
        if t.ndim != 1 or (t.size > 1 and not np.allclose(np.diff(t), 1.0 / self.rate_hz, rtol=1e-9, atol=0)):
            raise ConfigError(f"the white-velocity road is defined on the {self.rate_hz:g} Hz grid only")
        return t.size

    def sample(self, t_s, contacts: Sequence, hold_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        z, v = self._series(self._check(t_s), self.seed)
        return np.tile(z, (len(contacts), 1)), np.tile(v, (len(contacts), 1))

    def sample_batch(self, t_s, contacts: Sequence, n_realisations: int, seed: int,
                     hold_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        n = self._check(t_s)
        pairs = [self._series(n, seed + i) for i in range(n_realisations)]
        z = np.stack([np.tile(p[0], (len(contacts), 1)) for p in pairs])
        v = np.stack([np.tile(p[1], (len(contacts), 1)) for p in pairs])
        return z, v


# -------------------------------------------------------------------------------------------- pieces


def wk_state_space(rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Aw, Bw, Cw, Dw) of the discrete Wk filter the metrics apply at ``rate_hz`` (its SOS sections
    in cascade, each by ``scipy.signal.tf2ss``)."""
    from scipy import signal

    from ride_sim.core.iso2631 import sos_coefficients

    sos = sos_coefficients("Wk", rate_hz)
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for sec in sos:
        a2, b2, c2, d2 = signal.tf2ss(sec[:3], sec[3:])
        n1, n2 = A.shape[0], a2.shape[0]
        An = np.zeros((n1 + n2, n1 + n2))
        An[:n1, :n1] = A
        An[n1:, :n1] = b2 @ C
        An[n1:, n1:] = a2
        Bn = np.vstack([B, b2 @ D])
        Cn = np.hstack([d2 @ C, c2])
        Dn = d2 @ D
        A, B, C, D = An, Bn, Cn, Dn
    return A, B, C, D


def _neutral_modes(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right (n, m) and left (m, n) null vectors of A - I for the m eigenvalues within NEUTRAL_TOLERANCE
    of 1, L R = I. From the SVD of A - I, not from inverting the eigenvector matrix: next to modes
    just inside the circle (a PID loop has eigenvalues 1 - 1e-7) that inverse is ill-conditioned and
    its left vector wrong by 1e-5 of its size, enough to make a mode the road cannot reach look excited.
    ConfigError for a neutral mode whose left and right vectors are orthogonal (a Jordan block: it grows)."""
    w = np.linalg.eigvals(A)
    m = int(np.count_nonzero(np.abs(w - 1.0) < NEUTRAL_TOLERANCE))
    n = A.shape[0]
    if m == 0:
        return np.zeros((n, 0)), np.zeros((0, n))
    U, _, Vt = np.linalg.svd(A - np.eye(n))
    R, L = Vt[-m:].T, U[:, -m:].T
    LR = L @ R
    if not np.linalg.cond(LR) < 1e8:
        raise ConfigError("the loop has a repeated mode on the unit circle (it grows): no stationary r.m.s.")
    return R, np.linalg.solve(LR, L)


def _quantity_rows(model: Any) -> tuple[str, str, str]:
    """Output names of the envelope's quantities: head (else the last body) acceleration, tyre load
    ratio, suspension deflection; one contact, one tyre, one suspension link."""
    if len(model.contacts) != 1:
        raise ConfigError(f"model '{model.name}': the envelope is computed for one road contact (a quarter car); "
                          f"this model has {len(model.contacts)} (their inputs are the same road, delayed)")
    tyres = [lk.name for lk in model.links if lk.kind == "tyre"]
    susp = [lk.name for lk in model.links if lk.kind == "suspension"]
    if len(tyres) != 1 or len(susp) != 1:
        raise ConfigError(f"model '{model.name}': the envelope needs one tyre and one suspension link")
    bodies = [b.name for b in model.bodies]
    head = "head" if "head" in bodies else bodies[-1]
    return f"{head}.z.acc", f"{tyres[0]}.load_ratio", f"{susp[0]}.deflection"


def _append_wk(A: np.ndarray, B: np.ndarray, G: np.ndarray, C: np.ndarray, Dv: np.ndarray, rate_hz: float):
    """Append the Wk filter on quantity row 0 (the head acceleration): its output replaces row 0."""
    Aw, Bw, Cw, Dw = wk_state_space(rate_hz)
    n, m = A.shape[0], Aw.shape[0]
    Aa = np.zeros((n + m, n + m))
    Aa[:n, :n] = A
    Aa[n:, :n] = Bw @ C[:1]
    Aa[n:, n:] = Aw
    Ba = np.vstack([B, np.zeros((m, B.shape[1]))])
    Ga = np.vstack([G, Bw * Dv[0]])
    H = np.zeros((C.shape[0], n + m))
    H[:, :n] = C
    H[0, :n] = Dw[0, 0] * C[0]
    H[0, n:] = Cw[0]
    Hv = Dv.copy()
    Hv[0] = Dw[0, 0] * Dv[0]
    return Aa, Ba, Ga, H, Hv


# ------------------------------------------------------------------------------ stationary r.m.s.


def stationary_rms(A: np.ndarray, G: np.ndarray, H: np.ndarray, Hv: np.ndarray, sigma2: float) -> np.ndarray:
    """r.m.s. of q = H X + Hv v for X_{k+1} = A X_k + G v_k, v white of variance sigma2 (Lyapunov)."""
    # the states span many orders of magnitude (metres, newtons, filter states): balance by a
    # diagonal similarity first, X = T Xb, so the solver sees entries of one scale
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Ab = A / scale[:, None] * scale[None, :]
    Gb = G / scale[:, None]
    Hb = H * scale[None, :]
    R, L = _neutral_modes(Ab)
    if R.shape[1]:
        coupling = float((np.abs(L @ Gb).max(axis=1) / (np.linalg.norm(L, axis=1) * np.linalg.norm(Gb))).max())
        if coupling > COUPLING_TOLERANCE:
            raise ConfigError(f"the road excites a mode on the unit circle (relative coupling {coupling:.2g} > "
                              f"{COUPLING_TOLERANCE:g}): no stationary r.m.s.")
        Ab = Ab - R @ L  # at rest from a start at rest: project it out
    if np.max(np.abs(np.linalg.eigvals(Ab))) >= 1.0:
        raise ConfigError("the loop is not stable: no stationary r.m.s.")
    S = scipy.linalg.solve_discrete_lyapunov(Ab, sigma2 * (Gb @ Gb.T), method="bilinear")
    S = 0.5 * (S + S.T)
    residual = np.abs(Ab @ S @ Ab.T + sigma2 * (Gb @ Gb.T) - S).max()
    if not residual <= 1e-8 * max(np.abs(S).max(), 1e-300):
        raise ConfigError(f"the Lyapunov equation was not solved accurately (residual {residual:.3g} of {np.abs(S).max():.3g})")
    H = Hb
    ms = np.einsum("ij,jk,ik->i", H, S, H) + sigma2 * Hv.ravel() ** 2
    return np.sqrt(np.maximum(ms, 0.0))


@dataclass
class Rms:
    """Stationary r.m.s. values on the white-velocity road (:data:`AXES`, plus the actuator forces)."""

    head_a_w_m_s2: float
    tyre_load_ratio_rms: float
    suspension_travel_rms_m: float
    force_rms_n: dict[str, float] = field(default_factory=dict)

    def point(self) -> np.ndarray:
        return np.array([self.head_a_w_m_s2, self.tyre_load_ratio_rms, self.suspension_travel_rms_m])


def _loop_on_road(model: Any, controller: Any, rate_hz: float, speed_m_s: float, outputs: Sequence[str],
                  actuator_delay_steps: int, cutoff_cycles_m: float = CUTOFF_CYCLES_M) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, G, C, Dv) of a linear loop on the module's road (:func:`with_road`), for the named plant outputs."""
    from ride_sim.core.engine import actuator_columns, linear_controller_ss, sensor_columns
    from ride_sim.core.lti import assemble_closed_loop
    from ride_sim.core.plant import discretise

    _quantity_rows(model)  # one contact
    A, Bfull, C, D = model.state_space()
    Ad, Bd = discretise(A, Bfull, 1.0 / rate_hz)
    names = list(controller.actuator_names) if controller is not None else []
    ss = linear_controller_ss(controller, rate_hz) if names else None
    Acl, Bcl, Ccl, Dcl = assemble_closed_loop(
        (Ad, Bd, C, D), model, controller_ss=ss,
        sensor_cols=sensor_columns(model, controller) if ss is not None else (),
        actuator_cols=actuator_columns(model, controller) if ss is not None else (), delay_steps=actuator_delay_steps)
    q = [model.output_index(r) for r in outputs]
    Cq, Dq = Ccl[q], Dcl[q]
    return with_road(Acl, Bcl[:, 0], Bcl[:, 1], Cq, Dq[:, 0], Dq[:, 1], road_leak(speed_m_s, rate_hz, cutoff_cycles_m),
                     1.0 / rate_hz)


def output_rms(model: Any, controller: Any, rate_hz: float, gd_n0_m3: float, speed_m_s: float,
               outputs: Sequence[str], actuator_delay_steps: int = 1,
               cutoff_cycles_m: float = CUTOFF_CYCLES_M) -> np.ndarray:
    """Exact stationary r.m.s. of plant outputs (no weighting) of a linear loop on the white-velocity road."""
    A, G, C, Dv = _loop_on_road(model, controller, rate_hz, speed_m_s, outputs, actuator_delay_steps,
                                cutoff_cycles_m)
    return stationary_rms(A, G, C, Dv, road_velocity_variance(gd_n0_m3, speed_m_s, rate_hz))


def closed_loop_rms(model: Any, controller: Any, rate_hz: float, gd_n0_m3: float, speed_m_s: float,
                    actuator_delay_steps: int = 1) -> Rms:
    """Exact stationary r.m.s. of a linear loop (``controller`` None: passive) on the white-velocity road."""
    rows = _quantity_rows(model)
    names = list(controller.actuator_names) if controller is not None else []
    outputs = list(rows) + [f"actuator.{a}.force" for a in names]
    Ar, G, Cq, Dv = _loop_on_road(model, controller, rate_hz, speed_m_s, outputs, actuator_delay_steps)
    Aa, _, Ga, H, Hv = _append_wk(Ar, np.zeros((Ar.shape[0], 0)), G, Cq, Dv, rate_hz)
    r = stationary_rms(Aa, Ga, H, Hv, road_velocity_variance(gd_n0_m3, speed_m_s, rate_hz))
    return Rms(float(r[0]), float(r[1]), float(r[2]), {a: float(v) for a, v in zip(names, r[3:])})


def simulated_rms(model: Any, controller: Any, rate_hz: float, gd_n0_m3: float, speed_m_s: float, *,
                  duration_s: float, seed: int = 1, actuator_delay_steps: int = 1, settle_s: float = 5.0) -> Rms:
    """r.m.s. of a per-step ``engine.simulate`` run on :class:`WhiteVelocityRoad` (the first ``settle_s``
    dropped: the start-up transient); for loops that are not linear."""
    from ride_sim.core.iso2631 import weight
    from ride_sim.core.engine import simulate

    rows = _quantity_rows(model)
    road = WhiteVelocityRoad(gd_n0_m3, speed_m_s, rate_hz, seed)
    res = simulate(model, road, controller, duration_s=duration_s + settle_s, rate_hz=rate_hz,
                   actuator_delay_steps=actuator_delay_steps)
    k = int(round(settle_s * rate_hz))
    aw = weight(res.output(rows[0]), rate_hz, "Wk", "sos")[k:]
    names = [a for a in getattr(controller, "actuator_names", ())]

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

    return Rms(rms(aw), rms(res.output(rows[1])[k:]), rms(res.output(rows[2])[k:]),
               {a: rms(res.output(f"actuator.{a}.force")[k:]) for a in names})


# ------------------------------------------------------------------------------------- the envelope


class Envelope:
    """The LQ problem of one model, rate, road class and speed (module docstring)."""

    def __init__(self, model: Any, rate_hz: float, gd_n0_m3: float, speed_m_s: float, *,
                 actuators: Sequence[str] | None = None, actuator_delay_steps: int = 1):
        from ride_sim.core.plant import discretise

        if actuator_delay_steps < 1:
            raise ConfigError(f"must be >= 1, got {actuator_delay_steps}", key="actuator_delay_steps")
        self.model, self.rate_hz = model, float(rate_hz)
        self.gd_n0_m3, self.speed_m_s = float(gd_n0_m3), float(speed_m_s)
        self.delay = int(actuator_delay_steps)
        rows = _quantity_rows(model)
        susp = [lk for lk in model.links if lk.kind == "suspension"][0]
        if actuators is None:
            actuators = [a.name for a in model.actuators
                         if {a.lower.body, a.upper.body} == {_body(susp.lower), _body(susp.upper)}]
        if not actuators:
            raise ConfigError(f"model '{model.name}' has no actuator across its suspension")
        self.actuators = list(actuators)
        A, B, C, D = model.state_space()
        dt = 1.0 / rate_hz
        Ad, Bd = discretise(A, B, dt)
        q = [model.output_index(r) for r in rows]
        f_cols = [model.input_index(f"actuator.{a}.force") for a in self.actuators]
        zc, vc = model.input_index(f"road.{model.contacts[0].name}.z"), model.input_index(f"road.{model.contacts[0].name}.vz")
        Ar, G, Cr, Dv = with_road(Ad, Bd[:, zc], Bd[:, vc], C, D[:, zc], D[:, vc], road_leak(speed_m_s, rate_hz), dt)
        # Ar: [x, z]; insert the commands in flight: [x, p_1 .. p_d, z]
        nx, na, d = Ad.shape[0], len(f_cols), self.delay
        n = nx + d * na + 1
        ix = list(range(nx)) + [n - 1]
        Ap = np.zeros((n, n))
        Ap[np.ix_(ix, ix)] = Ar
        Ap[:nx, nx:nx + na] = Bd[:, f_cols]
        for j in range(d - 1):
            Ap[nx + j * na:nx + (j + 1) * na, nx + (j + 1) * na:nx + (j + 2) * na] = np.eye(na)
        Bp = np.zeros((n, na))
        Bp[nx + (d - 1) * na:nx + d * na] = np.eye(na)
        Gp = np.zeros((n, 1))
        Gp[ix] = G
        Cp = np.zeros((3 + na, n))
        Cp[:3, ix] = Cr[q]
        Cp[:3, nx:nx + na] = D[np.ix_(q, f_cols)]
        Cp[3:, nx:nx + na] = np.eye(na)  # the force acting now
        Dv = np.concatenate([Dv[q], np.zeros(na)])
        self.A, self.B, self.G, self.H, self.Hv = _append_wk(Ap, Bp, Gp, Cp, Dv, rate_hz)
        self.sigma2 = road_velocity_variance(gd_n0_m3, speed_m_s, rate_hz)
        self.force_limits = np.array([next(a.force_limit_n for a in model.actuators if a.name == name)
                                      for name in self.actuators])
        self.passive = closed_loop_rms(model, None, rate_hz, gd_n0_m3, speed_m_s)
        self.scale = self.passive.point()

    def solve(self, weights: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """(r.m.s. of :data:`AXES` then the forces, gain K) of the LQ optimum for the cost weights
        (w_a, w_t, w_s, w_f): per squared quantity in units of its passive value, the force per
        (force / force limit)^2 (w_f > 0: the Riccati equation needs it)."""
        w = np.asarray(weights, dtype=float)
        Hq = self.H[:3]
        Q = Hq.T @ np.diag(w[:3] / self.scale ** 2) @ Hq
        R = np.diag(np.full(len(self.actuators), max(w[3], MIN_FORCE_WEIGHT)) / self.force_limits ** 2)
        try:
            P = scipy.linalg.solve_discrete_are(self.A, self.B, Q, R)
            K = np.linalg.solve(R + self.B.T @ P @ self.B, self.B.T @ P @ self.A)
        except (ValueError, np.linalg.LinAlgError) as exc:  # scipy: no finite / stabilising solution
            raise ConfigError(f"the LQ problem of model '{self.model.name}' has no usable Riccati solution at the "
                              f"weights {', '.join(f'{v:.3g}' for v in w)} ({' '.join(str(exc).split())})") from None
        return stationary_rms(self.A - self.B @ K, self.G, self.H, self.Hv, self.sigma2), K

    def grid(self, weights_t: Sequence[float], weights_s: Sequence[float],
             force_weight: float = 1.0) -> np.ndarray:
        """Rows (q_t, q_s, head a_w, tyre load ratio r.m.s., travel r.m.s., force r.m.s. of the first
        actuator): the LQ optimum for weights (1, q_t, q_s, ``force_weight``), over the grid."""
        out = []
        for qt in weights_t:
            for qs in weights_s:
                r, _ = self.solve((1.0, qt, qs, force_weight))
                out.append([qt, qs, *r[:4]])
        return np.array(out)

    def force_bound_n(self) -> np.ndarray:
        """Default bound on each actuator's force r.m.s.: a third of its limit (a Gaussian force then
        stays within the limit 99.7 % of the time)."""
        return self.force_limits / 3.0

    def best_head_a_w(self, tyre_load_ratio_rms: float, suspension_travel_rms_m: float,
                      force_rms_n: Sequence[float] | float | None = None) -> dict[str, Any]:
        """The lowest head a_w of any full-state controller with tyre load ratio, travel and force r.m.s.
        at most the given ones (force: default :meth:`force_bound_n`), by the Lagrange dual
        max_{lambda >= 0} min_K [a_w^2 + sum lambda_i (q_i^2 - bound_i^2)] in passive units, whose
        inner minimum is the LQ optimum with weights (1, lambda) and whose gradient is the vector of
        constraint residuals (module docstring)."""
        from scipy.optimize import minimize

        force = self.force_bound_n() if force_rms_n is None else np.broadcast_to(
            np.asarray(force_rms_n, dtype=float), self.force_limits.shape)
        bounds = np.array([tyre_load_ratio_rms, suspension_travel_rms_m], dtype=float)
        if not (np.all(bounds > 0) and np.all(force > 0)):
            raise ConfigError("the bounds of the envelope must be positive")
        rel = np.concatenate([bounds / self.scale[1:], force / self.force_limits])
        na = len(self.actuators)
        if na != 1:
            raise ConfigError("the envelope's dual handles one actuator")

        def neg_dual(lam: np.ndarray) -> tuple[float, np.ndarray]:
            r, _ = self.solve((1.0, *lam))
            x = np.concatenate([r[:3] / self.scale, r[3:] / self.force_limits])
            residual = x[1:] ** 2 - rel ** 2
            return -(x[0] ** 2 + float(lam @ residual)), -residual

        res = minimize(neg_dual, x0=np.ones(3), jac=True, method="L-BFGS-B", bounds=[(0.0, 1e9)] * 3,
                       options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 1000})
        r, _ = self.solve((1.0, *res.x))
        dual = float(self.scale[0] * math.sqrt(max(0.0, -res.fun)))
        # solved when the LQ point at the multipliers meets the bounds and its a_w is the dual value
        # (the line search may stop short of ftol in the last digits: res.success is not the test)
        feasible = bool(np.all(np.concatenate([r[1:3] / self.scale[1:], r[3:] / self.force_limits]) <= rel * (1 + 1e-3)))
        converged = feasible and abs(r[0] - dual) <= 1e-4 * r[0]
        return {"head_a_w_m_s2": float(r[0]), "tyre_load_ratio_rms": float(r[1]),
                "suspension_travel_rms_m": float(r[2]), "force_rms_n": float(r[3]),
                "bounds": {"tyre_load_ratio_rms": float(bounds[0]), "suspension_travel_rms_m": float(bounds[1]),
                           "force_rms_n": float(force[0])},
                "multipliers": [float(v) for v in res.x], "dual_bound_a_w_m_s2": dual, "converged": converged}

    def gap(self, design: Rms) -> dict[str, Any]:
        """The design against the envelope: the best head a_w at no more tyre load, travel and force
        r.m.s. (force: the larger of the design's and a third of the limit), and ``gap`` =
        1 - best / design's a_w (0: on the envelope)."""
        own = max(design.force_rms_n.values(), default=0.0)
        best = self.best_head_a_w(design.tyre_load_ratio_rms, design.suspension_travel_rms_m,
                                  max(own, float(self.force_bound_n()[0])))
        best["gap"] = 1.0 - best["dual_bound_a_w_m_s2"] / design.head_a_w_m_s2
        return best


def _body(point: Any) -> str | None:
    return getattr(point, "body", None) if not isinstance(point, str) else point.split(".")[0]


# ---------------------------------------------------------------------------------- shipped designs


def road_intensity(road: str) -> float:
    """Gd(n0) (m^3) of an ISO 8608 class letter or an ISO 8608 road name with waviness 2."""
    from ride_road.iso8608 import CLASS_NAMES, class_gd_n0

    if len(road) == 1 and road.upper() in CLASS_NAMES:
        return class_gd_n0(road.upper())
    from ride_road import load_road

    r = load_road(road)
    gd = getattr(r, "gd_n0_m3", None)
    if gd is None or getattr(r, "waviness", 2.0) != 2.0:
        raise ConfigError(f"road '{road}': the envelope needs an ISO 8608 road of waviness 2", key="--road")
    return float(gd)


def controller_distance(env: Envelope, name: str, *, simulate_s: float, seed: int = 1,
                        model_set: dict[str, Any] | None = None) -> dict[str, Any]:
    """A shipped controller on the envelope's road: its r.m.s. values (Lyapunov when its loop is linear,
    else a ``simulate_s`` per-step run), the envelope's best head a_w at no more tyre load, travel and
    force r.m.s., and the gap. ``model_set``: overrides of the envelope's model for this design (a
    semi-active damper: ``{"actuators.suspension.semi_active": "cdc"}``); the envelope stays that of
    the force actuator, which bounds any force across the suspension, a damper's included."""
    from ride_controller.loader import build_controller

    from ride_sim.core import config as cfg
    from ride_sim.core.engine import linear_controller_ss
    from ride_sim.core.model import load_model

    model = load_model(env.model.name, overrides=model_set) if model_set else env.model
    data, path = cfg.load("controllers", name)
    controller = build_controller(data, model, env.rate_hz, source=str(path),
                                  actuator_delay_steps=env.delay, check_stability=False)
    semi = any(a.semi_active is not None for a in model.actuators)
    try:
        linear = not semi and (not controller.actuator_names or linear_controller_ss(controller, env.rate_hz) is not None)
    except ConfigError:
        linear = False
    if linear:
        rms = closed_loop_rms(model, controller if controller.actuator_names else None, env.rate_hz,
                              env.gd_n0_m3, env.speed_m_s, env.delay)
        how = "Lyapunov"
    else:
        rms = simulated_rms(model, controller, env.rate_hz, env.gd_n0_m3, env.speed_m_s,
                            duration_s=simulate_s, seed=seed, actuator_delay_steps=env.delay)
        how = f"simulated {simulate_s:g} s"
    return {"controller": name, "how": how, "rms": rms, "gap": env.gap(rms)}
