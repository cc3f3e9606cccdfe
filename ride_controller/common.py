"""What the controllers share: actuator limits, actuator choice and force allocation.

Sign convention (the model's): an actuator force is positive when it pushes its two points
apart, i.e. it pushes its upper point (the vehicle body for a suspension actuator, the seat
for a seat actuator) UP and its lower point down. A controller that wants to push the body
down commands a negative force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model


@dataclass
class ActuatorLimits:
    """Force and slew-rate limits of the actuators a controller drives, at one loop period.

    ``bounds(previous)`` is the interval a command may take this sample: the force limit,
    narrowed to ``previous +- rate * dt`` when ``limit_rate`` (the plant applies the same
    limits, so a controller that knows them can keep its integrators honest).
    """

    force_limit_n: np.ndarray
    rate_limit_n_s: np.ndarray
    dt: float
    limit_rate: bool = True

    def bounds(self, previous: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (lower, upper) force bounds in N of this sample, given the previous sample's forces.

        The force limits, and with ``limit_rate`` the slew rate times dt around ``previous``.
        """
        lo = -self.force_limit_n
        hi = self.force_limit_n
        if self.limit_rate:
            step = self.rate_limit_n_s * self.dt
            lo = np.maximum(lo, previous - step)
            hi = np.minimum(hi, previous + step)
        return lo, hi


def actuator_limits(
    model: Model, names: Sequence[str], dt: float, limit_rate: bool = True
) -> ActuatorLimits:
    """The force and rate limits of actuators ``names`` of ``model``, at period ``dt`` s."""
    by_name = {a.name: a for a in model.actuators}
    return ActuatorLimits(
        np.array([by_name[n].force_limit_n for n in names], dtype=float),
        np.array([by_name[n].rate_limit_n_s for n in names], dtype=float),
        float(dt),
        limit_rate,
    )


def suspension_actuators(model: Model) -> list[str]:
    """Actuators between a wheel body (lower end) and a vehicle body (upper end)."""
    group = {b.name: b.group for b in model.bodies}
    return [
        a.name
        for a in model.actuators
        if group.get(a.lower.body) == "wheel" and group.get(a.upper.body) == "vehicle"
    ]


def check_actuator(model: Model, name: str) -> str:
    """``name`` when the model has such an actuator.

    Raises:
        ConfigError: no actuator of that name (the message lists them).
    """
    names = [a.name for a in model.actuators]
    if name not in names:
        raise ConfigError(
            f"unknown actuator '{name}' (model '{model.name}' has: {', '.join(names) or 'none'})"
        )
    return name


ALLOCATIONS = {"heave": "z", "pitch": "pitch", "roll": "roll"}


def allocation(model: Model, actuator_names: Sequence[str], mode: str) -> np.ndarray:
    """Factors c, one per actuator, so that forces c * u give the body a pure heave, pitch or roll.

    Heave: a force u (N); pitch: a moment u (N m, nose-up positive); roll: a moment u (N m, left
    side up positive). The actuators must all push on the same rigid body (their upper points); c
    is the minimum-norm solution of G c = e_dof, G the generalised force of each actuator on that
    body's DOFs (z: 1, pitch: x_m, roll: y_m).

    Raises:
        ConfigError: an unknown mode, or actuators on several bodies.
    """
    if mode not in ALLOCATIONS:
        raise ConfigError(f"unknown allocation '{mode}' (choose from {', '.join(ALLOCATIONS)})")
    by_name = {a.name: a for a in model.actuators}
    for n in actuator_names:
        check_actuator(model, n)
    bodies = {by_name[n].upper.body for n in actuator_names}
    if len(bodies) != 1:
        raise ConfigError(
            f"'{mode}' allocation needs actuators on one body; these act on "
            f"{', '.join(sorted(map(str, bodies)))}"
        )
    (body_name,) = bodies
    body = next(b for b in model.bodies if b.name == body_name)
    coords = list(body.coordinates)
    dof = ALLOCATIONS[mode]
    if dof not in coords:
        raise ConfigError(f"'{mode}' allocation: body '{body_name}' has no {dof} DOF")
    G = np.zeros((len(coords), len(actuator_names)))
    for j, n in enumerate(actuator_names):
        p = by_name[n].upper
        G[coords.index("z"), j] = 1.0
        if "pitch" in coords:
            G[coords.index("pitch"), j] = p.x_m
        if "roll" in coords:
            G[coords.index("roll"), j] = p.y_m
    target = np.zeros(len(coords))
    target[coords.index(dof)] = 1.0
    c = np.linalg.pinv(G) @ target
    if not np.allclose(G @ c, target, atol=1e-9):
        raise ConfigError(
            f"actuators {', '.join(actuator_names)} cannot produce a pure {mode} on '{body_name}' "
            f"(they give {np.round(G @ c, 6).tolist()} on {coords})"
        )
    return c
