"""Ziegler-Nichols tuning from the discrete closed loop.

Ziegler-Nichols (:func:`ziegler_nichols`)
    The loop is the one that runs: the plant's exact ZOH at the loop rate, the actuator delay
    (one sample by default) and P-only control on the chosen measurement (every loop of the
    base controller gets the same P, or one loop alone with ``loop=``). Its stability is read
    from the closed-loop eigenvalues, not from trial simulations: the spectral radius rho(Kp)
    is scanned on a logarithmic grid for the first crossing of 1, which is then bisected. The
    ultimate gain Ku is that crossing; the ultimate period is Tu = 2 pi dt / angle of the
    critical eigenvalue. When rho stays below 1 over the range, or the crossing eigenvalue is
    real and positive (a non-oscillatory loss of stability, Tu infinite), there is no ZN
    tuning and the result says so. Table (classic, parallel gains):
    P: Kp = 0.5 Ku;  PI: Kp = 0.45 Ku, Ki = Kp / (Tu / 1.2);  PID: Kp = 0.6 Ku, Ki = Kp / (Tu / 2),
    Kd = Kp Tu / 8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model

from ride_controller.closed_loop import (
    DiscretePlant,
    build_closed_loop,
    discrete_plant,
    integrating_loops,
    stability,
)
from ride_controller.pid import PIDController, PIDGains


@dataclass
class ZNResult:
    """Ultimate gain and period of the discrete loop, and the classic table."""

    model: str
    rate_hz: float
    delay_steps: int
    loops: list[str]
    measurement: str
    ku: float | None
    tu_s: float | None
    critical_eigenvalue: complex | None
    rho_below: float | None = None
    rho_above: float | None = None
    note: str = ""
    table: dict[str, PIDGains] = field(default_factory=dict)
    table_rho: dict[str, float] = field(default_factory=dict)

    def lines(self) -> list[str]:
        """The result as report lines: the ultimate gain and period, and the tuned gains."""
        out = [
            f"Ziegler-Nichols, {self.model} at {self.rate_hz:g} Hz, actuator delay "
            f"{self.delay_steps} sample(s), "
            f"P-only on {self.measurement}"
        ]
        if self.ku is None:
            out.append(f"  no ultimate gain: {self.note}")
            return out
        out.append(
            f"  Ku = {self.ku:.6g} (spectral radius {self.rho_below:.9f} at 0.999 999 Ku, "
            f"{self.rho_above:.9f} at 1.000 001 Ku)"
        )
        lam = self.critical_eigenvalue
        out.append(
            f"  critical eigenvalue {lam.real:.6f}{lam.imag:+.6f}j, |z| = {abs(lam):.9f}, "
            f"angle {abs(np.angle(lam)):.6f} rad"
        )
        if self.tu_s is None:
            out.append(f"  no ultimate period: {self.note}")
            return out
        out.append(f"  Tu = {self.tu_s:.6g} s ({1.0 / self.tu_s:.4g} Hz)")
        for kind, g in self.table.items():
            rho = self.table_rho.get(kind)
            verdict = (
                ""
                if rho is None
                else (f"  closed loop rho {rho:.6f}" + ("" if rho < 1 else "  UNSTABLE"))
            )
            out.append(f"  {kind:4s} {g}{verdict}")
        return out


def p_only(base: PIDController, kp: float, loops: Sequence[int]) -> PIDController:
    """``base`` with loops ``loops`` P-only at gain ``kp`` (the others as they are)."""
    chosen = [replace(base.loops[j], gains=PIDGains(kp, 0.0, 0.0)) for j in loops]
    return PIDController(
        chosen,
        rate_hz=base.rate_hz,
        name="p_only",
        anti_windup="none",
        force_limit_n=dict(zip(base.actuator_names, base.limits.force_limit_n)),
        rate_limit_n_s=dict(zip(base.actuator_names, base.limits.rate_limit_n_s)),
    )


def with_gains(
    base: PIDController,
    gains: Sequence[PIDGains],
    loops: Sequence[int] | None = None,
    name: str | None = None,
) -> PIDController:
    """``base`` with ``gains`` in loops ``loops`` (default: all), renamed ``name``."""
    loops = range(len(base.loops)) if loops is None else loops
    chosen = [replace(base.loops[j], gains=g) for j, g in zip(loops, gains)]
    return PIDController(
        chosen,
        rate_hz=base.rate_hz,
        name=name or base.name,
        anti_windup=base.anti_windup,
        force_limit_n=dict(zip(base.actuator_names, base.limits.force_limit_n)),
        rate_limit_n_s=dict(zip(base.actuator_names, base.limits.rate_limit_n_s)),
        limit_rate=base.limits.limit_rate,
    )


def ziegler_nichols(
    model: Model,
    base: PIDController,
    *,
    loop: str | None = None,
    actuator_delay_steps: int = 1,
    k_range: tuple[float, float] = (1e-3, 1e9),
    sign: float = 1.0,
    plant: DiscretePlant | None = None,
) -> ZNResult:
    """Ku, Tu and the ZN table for P-only control on ``base``'s loops (all, or ``loop``)."""
    plant = plant or discrete_plant(model, base.rate_hz)
    dt = 1.0 / base.rate_hz
    names = [lp.name for lp in base.loops]
    if loop is not None and loop not in names:
        raise ConfigError(
            f"no loop '{loop}' (loops: {', '.join(names)})", source="argument", key="--loop"
        )
    idx = [names.index(loop)] if loop is not None else list(range(len(names)))
    measurement = "; ".join(
        f"{base.loops[j].name}: {base.loops[j].measurement_text()}" for j in idx
    )

    def loop_at(k: float):
        return build_closed_loop(
            plant, p_only(base, sign * k, idx), actuator_delay_steps=actuator_delay_steps
        )

    def rho(k: float) -> float:
        return stability(loop_at(k))[0]

    result = ZNResult(
        model.name,
        base.rate_hz,
        actuator_delay_steps,
        [names[j] for j in idx],
        measurement,
        None,
        None,
        None,
    )
    lo, hi = k_range
    if not (0 < lo < hi < math.inf):
        raise ConfigError(
            f"need 0 < k_min < k_max, got k_min {lo:g}, k_max {hi:g}",
            source="argument",
            key="--k-min/--k-max",
        )
    grid = np.logspace(math.log10(lo), math.log10(hi), 241)
    values = np.array([rho(k) for k in grid])
    if values[0] >= 1.0:
        result.note = f"already unstable at Kp = {sign * lo:g} (spectral radius {values[0]:.6f})"
        return result
    above = np.nonzero(values >= 1.0)[0]
    if not above.size:
        result.note = (
            f"the spectral radius stays below 1 for {sign * lo:g} <= Kp <= {sign * hi:g} "
            f"(largest {values.max():.9f}): no finite ultimate gain in this range"
        )
        return result
    k_hi = grid[above[0]]
    k_lo = grid[above[0] - 1]
    for _ in range(200):
        mid = math.sqrt(k_lo * k_hi)
        if rho(mid) >= 1.0:
            k_hi = mid
        else:
            k_lo = mid
        if k_hi / k_lo - 1.0 < 1e-13:
            break
    ku = math.sqrt(k_lo * k_hi)
    eig = loop_at(ku).eigenvalues()
    crit = complex(eig[np.argmax(np.abs(eig))])
    result.ku = sign * ku
    result.critical_eigenvalue = crit
    result.rho_below = rho(ku * (1 - 1e-6))
    result.rho_above = rho(ku * (1 + 1e-6))
    angle = abs(float(np.angle(crit)))
    if angle < 1e-9:
        result.note = (
            "the critical eigenvalue is real and positive (non-oscillatory instability); "
            "Tu is infinite"
        )
        return result
    result.tu_s = 2.0 * math.pi * dt / angle
    ku_s, tu = result.ku, result.tu_s
    result.table = {
        "P": PIDGains(0.5 * ku_s, 0.0, 0.0),
        "PI": PIDGains(0.45 * ku_s, 0.45 * ku_s / (tu / 1.2), 0.0),
        "PID": PIDGains(0.6 * ku_s, 0.6 * ku_s / (tu / 2.0), 0.6 * ku_s * tu / 8.0),
    }
    for kind, g in result.table.items():
        ctl = with_gains(base, [g] * len(idx), idx)
        result.table_rho[kind] = stability(
            build_closed_loop(plant, ctl, actuator_delay_steps=actuator_delay_steps),
            integrating_loops(ctl),
        )[0]
    return result
