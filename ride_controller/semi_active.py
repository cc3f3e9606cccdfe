"""Controllers for semi-active dampers: any force law, clipped to what the damper can give.

A semi-active damper (``semi_active`` on a model's actuator, see :mod:`ride_sim.core.model`) gives
only F = -c v, c_min <= c <= c_max, v its stroke rate. :class:`SemiActiveClip` wraps a force
controller and sends, for each semi-active actuator, the nearest force the damper can give at
the stroke rate it measures: F = -clip(-F_des / v, c_min, c_max) v (at v = 0: no force). On the
skyhook law F_des = -c_sky v_body this is the continuous semi-active skyhook of Karnopp, Crosby &
Harwood (ASME J. Eng. Ind. 96 (1974) 619-626): c = c_sky v_body / v when v_body v > 0, else
c_min. On the groundhook law it is the semi-active groundhook (Valasek et al., Vehicle System
Dynamics 28 (1997) 107-124, by name), and on an LQR law the clipped-optimal (clipped LQR) damper.
The plant enforces the same set (and counts what it clips), so a wrapped command is only
clipped there when the damper's response time keeps c from following.

The clip makes the law nonlinear: a wrapped controller has no state-space form (no batch runs;
the loader checks the stability of the unclipped law before wrapping).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ride_sim.core.errors import ConfigError


class SemiActiveClip:
    """``inner``'s commands clipped, actuator by actuator, to the semi-active dampers' sets."""

    def __init__(self, inner: Any, model: Any):
        self.inner = inner
        self.name = getattr(inner, "name", "semi_active")
        self.actuator_names = tuple(inner.actuator_names)
        acts = {a.name: a for a in model.actuators}
        self._semi = [
            (i, acts[a].semi_active)
            for i, a in enumerate(self.actuator_names)
            if acts[a].semi_active is not None
        ]
        if not self._semi:
            from ride_sim.core.model import SEMI_ACTIVE_PRESETS

            raise ConfigError(
                "a semi-active controller needs a semi-active damper, and none of the actuators "
                "it "
                f"drives on {model.name} ({', '.join(self.actuator_names)}) is one: give one, e.g. "
                f"--set actuators.{self.actuator_names[0]}.semi_active=cdc (presets: "
                f"{', '.join(SEMI_ACTIVE_PRESETS)})",
                key="semi_active",
            )
        self._n_inner = len(inner.sensor_names)
        self.sensor_names = tuple(inner.sensor_names) + tuple(
            f"actuator.{self.actuator_names[i]}.stroke_rate" for i, _ in self._semi
        )
        self.clipped_samples = 0

    def reset(self) -> None:
        """Return the controller to its initial state (memory of the previous forces cleared)."""
        self.inner.reset()
        self.clipped_samples = 0

    def update(self, sensors: np.ndarray) -> np.ndarray:
        """The inner controller's forces, clipped to what each semi-active damper can give now.

        Returns:
            Forces in N, ``actuator_names`` order.
        """
        sensors = np.asarray(sensors, dtype=float)
        force = np.array(self.inner.update(sensors[: self._n_inner]), dtype=float)
        clipped = False
        for k, (i, sa) in enumerate(self._semi):
            v = sensors[self._n_inner + k]
            if v == 0.0:
                clipped = clipped or force[i] != 0.0
                force[i] = 0.0
                continue
            wanted = -force[i] / v
            c = min(max(wanted, sa.c_min_n_s_m), sa.c_max_n_s_m)
            clipped = clipped or c != wanted
            force[i] = -c * v
        if clipped:
            self.clipped_samples += 1
        return force

    def spec(self) -> dict:
        """The inner controller's description with ``semi_active: true``."""
        inner = self.inner.spec() if callable(getattr(self.inner, "spec", None)) else {}
        return {**inner, "semi_active": True}

    def describe(self) -> str:
        """The inner controller's description, clipped to the semi-active dampers."""
        inner = self.inner.describe() if hasattr(self.inner, "describe") else self.name
        return f"{inner}, clipped to the semi-active dampers"
