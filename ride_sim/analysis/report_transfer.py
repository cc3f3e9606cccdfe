"""Transmissibility against frequency: from the model's transfer functions and from a sweep run.

Two ratios per body segment, both of accelerations (dimensionless):

- ``road``: a_segment / a_road, a_road = d^2 z_road / dt^2 at the LEAD contact (the frontmost
  one); contacts behind it see the same track delayed by (x_lead - x_c) / V;
- ``seat``: a_segment / a_seat, a_seat the vertical acceleration of the seat body.

Model: for a passive run the continuous linear system of ``model.state_space()`` (all tyres on
the road, no stops): H(s) = C (sI - A)^-1 B u(s) + D u(s) with the road input u = [z_c, s z_c]
per contact, z_c = e^{-s tau_c}. For an active run with a linear controller, the discrete closed
loop (:func:`ride_sim.core.lti.closed_loop`: ZOH plant from the same state space, the controller's
discrete state space, the actuator delay) at z = e^{j w T}, with the road samples [z_k, dz/dt_k]
of a sampled sinusoid.

Sweep run (road type ``sine_sweep``): the whole-record spectra of the recorded road and segment
signals give H = sum Y A_r* / sum |A_r|^2 over log-spaced frequency bins (A_r the road
acceleration spectrum, -w^2 Z_r), i.e. an H1 estimate with frequency averaging. For a linear
system that starts and ends at rest this equals the transfer function wherever the sweep put
energy; the valid band is the sweep's instantaneous frequency between the end of its fade-in and
the start of its fade-out (or the end of the record), read from the stored road description.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ride_road.profile import on_side

from ride_sim.core.contact import Contact
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model


@dataclass
class Transmissibility:
    """Acceleration transmissibility of every segment, from the road and from the seat.

    Attributes:
        f_hz: shape (n_f,), frequencies in Hz.
        road: segment key -> complex a_segment / a_road, shape (n_f,).
        seat: segment key -> complex a_segment / a_seat, shape (n_f,).
        source: where it comes from: "model (continuous, passive)", "model (discrete closed loop,
            lqr)", "sweep run ...".
        band_hz: for a sweep run, the band where the estimate is valid, Hz.
        notes: lines for the report.
    """

    f_hz: np.ndarray
    road: dict[str, np.ndarray]
    seat: dict[str, np.ndarray]
    source: str
    band_hz: tuple[float, float] | None = None
    notes: list[str] = field(default_factory=list)


def seat_body(model: Model) -> str | None:
    """The name of the model's seat body, or None."""
    for b in model.bodies:
        if b.group == "seat":
            return b.name
    return None


def response_segments(model: Model) -> list[str]:
    """Bodies shown: vehicle body(ies), seat and human (not the wheels)."""
    return [b.name for b in model.bodies if b.group in ("vehicle", "seat", "human")]


def road_speed(road_spec: dict | None, run_doc: dict | None = None) -> float:
    """The vehicle speed in m/s: the road's ``speed_m_s``, else the run's ``road_speed_m_s``.

    Without either, 20 m/s.
    """
    for source in (road_spec or {}, (run_doc or {}).get("run", {})):
        for key in ("speed_m_s", "road_speed_m_s"):
            v = source.get(key)
            if isinstance(v, (int, float)) and v > 0:
                return float(v)
    return 20.0


def contact_inputs(
    model: Model, road_spec: dict | None, speed_m_s: float
) -> list[tuple[int, float]]:
    """(contact index, delay in s behind the lead contact) of the contacts under the road track."""
    side = str((road_spec or {}).get("side", "both"))
    if side not in ("both", "left", "right"):
        side = "both"
    contacts = [c for c in model.contacts if on_side(side, Contact(c.name, c.x_m, c.y_m))] or list(
        model.contacts
    )
    lead = max(c.x_m for c in model.contacts)
    index = {c.name: i for i, c in enumerate(model.contacts)}
    return [(index[c.name], (lead - c.x_m) / speed_m_s) for c in contacts]


def _road_vector(nc: int, inputs: list[tuple[int, float]], w: np.ndarray) -> np.ndarray:
    """Complex road input [z per contact, dz/dt per contact] for a unit lead displacement.

    Shape (n_f, 2 nc).
    """
    u = np.zeros((w.size, 2 * nc), dtype=complex)
    for i, tau in inputs:
        z = np.exp(-1j * w * tau)
        u[:, i] += z
        u[:, nc + i] += 1j * w * z
    return u


def _finish(model: Model, f: np.ndarray, Y: np.ndarray, source: str) -> Transmissibility:
    """Y: (n_f, n_outputs) complex output per unit lead road displacement."""
    w = 2 * np.pi * f
    a_road = -(w * w)
    seat = seat_body(model)
    road, seat_ratio = {}, {}
    for name in response_segments(model):
        a = Y[:, model.output_index(f"{name}.z.acc")]
        road[name] = a / a_road
    if seat is not None:
        a_seat = Y[:, model.output_index(f"{seat}.z.acc")]
        for b in model.bodies:
            if b.group == "human":
                seat_ratio[b.name] = Y[:, model.output_index(f"{b.name}.z.acc")] / a_seat
    return Transmissibility(f, road, seat_ratio, source)


def model_transmissibility(
    model: Model,
    f_hz: np.ndarray,
    *,
    road_spec: dict | None = None,
    speed_m_s: float | None = None,
    controller=None,
    rate_hz: float | None = None,
    actuator_delay_steps: int = 1,
) -> Transmissibility:
    """Transfer-function transmissibility (module docstring).

    ``controller`` None or passive: the open loop.
    """
    f = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f
    V = speed_m_s or road_speed(road_spec)
    nc = len(model.contacts)
    u = _road_vector(nc, contact_inputs(model, road_spec, V), w)
    active = controller is not None and getattr(controller, "actuator_names", ())
    if not active:
        A, B, C, D = model.state_space()
        Br, Dr = B[:, : 2 * nc], D[:, : 2 * nc]
        n = A.shape[0]
        Y = np.empty((f.size, C.shape[0]), dtype=complex)
        eye = np.eye(n)
        for k, wk in enumerate(w):
            x = np.linalg.solve(1j * wk * eye - A, Br @ u[k])
            Y[k] = C @ x + Dr @ u[k]
        return _finish(model, f, Y, "model transfer function (continuous, passive)")
    from ride_sim.core.engine import actuator_columns, linear_controller_ss, sensor_columns
    from ride_sim.core.lti import closed_loop

    if not rate_hz:
        raise ConfigError(
            "a controller's transfer function needs the loop rate", source="argument", key="rate_hz"
        )
    ss = linear_controller_ss(controller, rate_hz)
    system = closed_loop(
        model,
        rate_hz,
        controller_ss=ss,
        sensor_cols=sensor_columns(model, controller),
        actuator_cols=actuator_columns(model, controller),
        delay_steps=actuator_delay_steps,
    )
    T = 1.0 / rate_hz
    n = system.A.shape[0]
    eye = np.eye(n)
    Y = np.empty((f.size, system.C.shape[0]), dtype=complex)
    for k, wk in enumerate(w):
        zk = np.exp(1j * wk * T)
        x = np.linalg.solve(zk * eye - system.A, system.B @ u[k])
        Y[k] = system.C @ x + system.D @ u[k]
    name = getattr(controller, "name", "controller")
    return _finish(model, f, Y, f"model transfer function (discrete closed loop, {name})")


def run_controller(run, model: Model):
    """The run's controller rebuilt from the specification stored in its bag (None: passive)."""
    spec = run.document.get("controller_spec")
    if not spec or spec.get("type") in (None, "passive"):
        return None
    from ride_controller.loader import build_controller

    return build_controller(
        spec,
        model,
        run.rate_hz,
        source=f"{run.bag} (stored controller)",
        actuator_delay_steps=int(run.document["run"].get("actuator_delay_steps", 1)),
        check_stability=False,
    )


def run_model_transmissibility(run, model: Model, f_hz: np.ndarray) -> Transmissibility:
    """The transfer function of the run's own loop (its model, road geometry and controller)."""
    controller = run_controller(run, model)
    road_spec = run.document.get("road_spec") or {}
    return model_transmissibility(
        model,
        f_hz,
        road_spec=road_spec,
        speed_m_s=road_speed(road_spec, run.document),
        controller=controller,
        rate_hz=run.rate_hz,
        actuator_delay_steps=int(run.document["run"].get("actuator_delay_steps", 1)),
    )


def is_sweep(run) -> bool:
    """Whether ``run`` was driven by a sine-sweep road."""
    return (run.document.get("road_spec") or {}).get("type") == "sine_sweep"


def sweep_band(run, *, ring_down_s: float = 1.0) -> tuple[float, float]:
    """Frequencies the lead contact swept through between fade-in and fade-out, in the record."""
    spec = run.document["road_spec"]
    V = road_speed(spec, run.document)
    f0, f1 = float(spec["start_frequency_hz"]), float(spec["end_frequency_hz"])
    T = float(spec["duration_s"])
    taper = float(spec.get("taper_s", 0.0))
    t0 = float(spec.get("start_m", 0.0)) / V  # the lead contact reaches the sweep
    t_end = float(run.t_end_s)
    tau_lo = taper
    tau_hi = min(T - taper, t_end - t0 - ring_down_s)
    if tau_hi <= tau_lo:
        raise ConfigError(
            "the record ends before the sweep has covered any frequency", source=str(run.bag)
        )

    def freq(tau: float) -> float:
        if spec.get("sweep", "logarithmic") == "logarithmic" and f1 != f0:
            return f0 * (f1 / f0) ** (tau / T)
        return f0 + (f1 - f0) * tau / T

    lo, hi = sorted((freq(tau_lo), freq(tau_hi)))
    return lo, min(hi, 0.4 * run.rate_hz)


def sweep_transmissibility(run, model: Model, *, n_bins: int = 80) -> Transmissibility:
    """Measured transmissibility from a sweep run (module docstring)."""
    if not is_sweep(run):
        raise ConfigError("not a sine-sweep run (road type sine_sweep)", source=str(run.bag))
    lo, hi = sweep_band(run)
    fs = run.rate_hz
    lead = max(model.contacts, key=lambda c: c.x_m).name
    zr = run.output(f"road.{lead}.z")
    n = zr.size
    f = np.fft.rfftfreq(n, 1.0 / fs)
    Ar = -((2 * np.pi * f) ** 2) * np.fft.rfft(zr)
    edges = np.geomspace(lo, hi, n_bins + 1)
    which = np.digitize(f, edges) - 1
    keep = (which >= 0) & (which < n_bins)
    bins = which[keep]

    def binned(num: np.ndarray, den: np.ndarray) -> np.ndarray:
        out_num = np.bincount(bins, weights=num[keep].real, minlength=n_bins) + 1j * np.bincount(
            bins, weights=num[keep].imag, minlength=n_bins
        )
        out_den = np.bincount(bins, weights=den[keep], minlength=n_bins)
        with np.errstate(invalid="ignore", divide="ignore"):
            return out_num / out_den

    power = np.abs(Ar) ** 2
    f_bin = binned(f * power, power).real  # power-weighted centre frequency of each bin
    valid = np.isfinite(f_bin)
    seat = seat_body(model)
    spectra = {name: np.fft.rfft(run.output(f"{name}.z.acc")) for name in response_segments(model)}
    road = {name: binned(Y * np.conj(Ar), power)[valid] for name, Y in spectra.items()}
    seat_ratio = {}
    if seat is not None:
        S = spectra[seat]
        ps = np.abs(S) ** 2
        for b in model.bodies:
            if b.group == "human":
                seat_ratio[b.name] = binned(spectra[b.name] * np.conj(S), ps)[valid]
    result = Transmissibility(
        f_bin[valid], road, seat_ratio, f"sweep run {run.bag.name}", band_hz=(lo, hi)
    )
    result.notes.append(
        f"sweep estimate valid {lo:.3g}-{hi:.3g} Hz (between the sweep's fade-in and fade-out, "
        "within the record)"
    )
    return result


def compare(
    measured: Transmissibility, model_tf: Transmissibility, *, floor: float = 0.05
) -> dict[str, dict]:
    """Relative magnitude error of the sweep estimate against the transfer function.

    Per ratio and segment.

    Bins where the model's |T| is below ``floor`` times its largest value in the band are left out
    (there the ratio of two small numbers is not informative).
    """
    out: dict[str, dict] = {}
    for kind in ("road", "seat"):
        for name, h in getattr(measured, kind).items():
            ref = getattr(model_tf, kind).get(name)
            if ref is None:
                continue
            href = np.interp(measured.f_hz, model_tf.f_hz, np.abs(ref))
            mask = href >= floor * href.max()
            err = np.abs(np.abs(h[mask]) - href[mask]) / href[mask]
            out[f"{kind}:{name}"] = {
                "max_rel_error": float(err.max()) if err.size else math.nan,
                "median_rel_error": float(np.median(err)) if err.size else math.nan,
                "bins": int(mask.sum()),
            }
    return out
