"""Model inspection: modes, static loads, and the human model on a rigid seat.

On a rigid seat the seat moves with a prescribed vertical displacement X e^{i w t} and only the
human bodies move freely:

    (K_hh - w^2 M_hh + i w C_hh) q_h = -(K_hs + i w C_hs) X

Seat-to-segment transmissibility is T = q_h / X (acceleration ratio), and the apparent mass is
the force the seat applies to the person per unit seat acceleration, sum_i m_i T_i (its static
value is the person's supported mass).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Mode, Model


@dataclass
class RigidSeatResponse:
    f_hz: np.ndarray
    segments: list[str]  # human body names
    transmissibility: np.ndarray  # complex, (n_segments, n_f): segment / seat acceleration
    apparent_mass_kg: np.ndarray  # complex, (n_f,)
    static_mass_kg: float
    natural_frequencies_hz: np.ndarray

    def peak(self, values: np.ndarray) -> tuple[float, float]:
        mag = np.abs(values)
        i = int(np.argmax(mag))
        return float(self.f_hz[i]), float(mag[i])


def rigid_seat_response(model: Model, f_hz: np.ndarray | None = None, seat_body: str = "seat") -> RigidSeatResponse:
    humans = model.human_bodies()
    if not humans:
        raise ConfigError(f"model '{model.name}' has no human bodies (group: human)")
    if f"{seat_body}.z" not in model.dof_names:
        raise ConfigError(f"model '{model.name}' has no body '{seat_body}'")
    f = np.linspace(0.1, 30.0, 2991) if f_hz is None else np.asarray(f_hz, dtype=float)
    h = [model.dof_names.index(f"{b.name}.z") for b in humans]
    s = model.dof_names.index(f"{seat_body}.z")
    others = set(range(model.n_dof)) - set(h) - {s}
    coupled = [model.dof_names[i] for i in others if np.any(model.K[np.ix_(h, [i])]) or np.any(model.C[np.ix_(h, [i])])]
    if coupled:
        raise ConfigError(f"human bodies are linked to {coupled[0]}, not only to the seat: no rigid-seat response")
    M = model.M[np.ix_(h, h)]
    K = model.K[np.ix_(h, h)]
    C = model.C[np.ix_(h, h)]
    Ks = model.K[h, s]
    Cs = model.C[h, s]
    T = np.empty((len(h), f.size), dtype=complex)
    for j, fj in enumerate(f):
        w = 2 * np.pi * fj
        T[:, j] = np.linalg.solve(K - w * w * M + 1j * w * C, -(Ks + 1j * w * Cs))
    masses = np.diag(M)
    am = masses @ T
    wn2 = scipy.linalg.eigh(K, M, eigvals_only=True)
    return RigidSeatResponse(f, [b.name for b in humans], T, am, float(masses.sum()), np.sqrt(wn2) / (2 * np.pi))


def _sig4(x: float) -> str:
    """x to 4 significant digits, without an exponent for the magnitudes a vehicle has."""
    return f"{x:#.4g}".rstrip(".") if x != 0 else "0"


def mode_line(mode: Mode) -> str:
    """One pole as ``model info`` prints it, every number to 4 significant digits."""
    lam = mode.pole
    if mode.real:
        return (f"{_sig4(lam.real):>10s}            real pole: undamped {_sig4(mode.undamped_hz)} Hz, "
                f"zeta {_sig4(1.0)} (overdamped)")
    return (f"{_sig4(lam.real):>10s} ± {_sig4(abs(lam.imag))}j  damped {_sig4(mode.damped_hz)} Hz, "
            f"undamped {_sig4(mode.undamped_hz)} Hz, zeta {_sig4(mode.zeta)}")


def _actuator_text(a) -> str:
    text = f"{a.name} (|F| <= {a.force_limit_n:g} N"
    if a.semi_active is not None:
        sa = a.semi_active
        text += (f"; semi-active damper, c {sa.c_min_n_s_m:g}..{sa.c_max_n_s_m:g} N s/m, response "
                 f"{sa.response_time_s * 1e3:g} ms")
    elif a.dynamics is not None:
        d = a.dynamics
        lag = (f"first-order lag {d.time_constant_s * 1e3:g} ms" if d.order == 1 else
               f"second-order lag {d.bandwidth_hz:g} Hz, zeta {d.damping_ratio:g}")
        text += f"; {lag}" + (f" ({d.preset})" if d.preset else "")
    return text + ")"


def describe(model: Model) -> str:
    """The text of ``ride-sim model info``."""
    lines = [f"model {model.name}: {model.description}", f"  source: {model.source}",
             f"  {model.n_dof} DOF: {', '.join(model.dof_names)}",
             f"  contacts: {', '.join(f'{c.name} (x={c.x_m:g} m, y={c.y_m:g} m)' for c in model.contacts)}",
             f"  actuators: {', '.join(_actuator_text(a) for a in model.actuators) or 'none'}",
             f"  total weight {model.total_weight_n:.1f} N; static tyre loads: "
             + ", ".join(f"{l.name} {model.static_tyre_load_n(l.name):.1f} N" for l in model.tyre_links),
             "  undamped natural frequencies (Hz): " + ", ".join(f"{f:.3g}" for f in model.natural_frequencies_hz()),
             "  poles (1/s; one of each conjugate pair), damped and undamped frequency (Hz), damping ratio:"]
    for mode in model.modes():
        lines.append("    " + mode_line(mode))
    if model.human_bodies():
        r = rigid_seat_response(model)
        lines.append("  human on a rigid seat:")
        lines.append("    natural frequencies (Hz): " + ", ".join(f"{f:.3g}" for f in r.natural_frequencies_hz))
        for name, row in zip(r.segments, r.transmissibility):
            fp, mp = r.peak(row)
            lines.append(f"    seat-to-{name} transmissibility peak {mp:.3f} at {fp:.2f} Hz")
        fp, mp = r.peak(r.apparent_mass_kg)
        lines.append(f"    apparent mass peak {mp:.1f} kg ({mp / r.static_mass_kg:.2f} x static {r.static_mass_kg:.1f} kg) at {fp:.2f} Hz")
    return "\n".join(lines)


def plot(model: Model, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = rigid_seat_response(model)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for name, row in zip(r.segments, r.transmissibility):
        ax1.plot(r.f_hz, np.abs(row), label=name)
    ax1.set_ylabel("|segment / seat acceleration|")
    ax1.set_title(f"{model.name}: human on a rigid seat")
    ax1.grid(True, alpha=0.3)
    ax1.legend()
    ax2.plot(r.f_hz, np.abs(r.apparent_mass_kg) / r.static_mass_kg)
    ax2.set_ylabel("apparent mass / static mass")
    ax2.set_xlabel("frequency (Hz)")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    from ride_sim.core.files import atomic_output

    try:
        with atomic_output(path) as tmp:  # whole or not at all
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
