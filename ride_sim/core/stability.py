"""Refuse a closed loop that is unstable before anything runs.

The linear plant under a linear controller, at the loop rate and with the actuator delay, is one
discrete LTI system (:func:`ride_sim.core.lti.closed_loop`); it is stable when every eigenvalue lies
inside the unit circle. Controllers without a state-space form are not checked here.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ride_sim.core.errors import ConfigError


def closed_loop_spectral_radius(
    model, controller, rate_hz: float, delay_steps: int = 1
) -> float | None:
    """Largest eigenvalue magnitude among the modes the road can excite (None: not linear).

    A mode the road input cannot reach (for example the constant offset between an integrator
    of body velocity and the body displacement, exactly on the unit circle) stays at rest in a
    run that starts at equilibrium, so it does not count.
    """
    from ride_sim.core.engine import actuator_columns, linear_controller_ss, sensor_columns
    from ride_sim.core.lti import closed_loop

    try:
        ss = linear_controller_ss(controller, rate_hz)
    except ConfigError:
        return None
    system = closed_loop(
        model,
        rate_hz,
        controller_ss=ss,
        sensor_cols=sensor_columns(model, controller),
        actuator_cols=actuator_columns(model, controller),
        delay_steps=delay_steps,
    )
    lam, left = scipy.linalg.eig(system.A, left=True, right=False)
    reach = np.abs(left.conj().T @ system.B).max(axis=1)
    scale = np.abs(system.B).max() * np.linalg.norm(left, axis=0)
    excitable = reach > 1e-9 * scale
    return float(np.abs(lam[excitable]).max()) if excitable.any() else 0.0


def check_closed_loop(model, controller, rate_hz: float, delay_steps: int = 1) -> float | None:
    """The spectral radius of the closed loop; ConfigError when it is 1 or more."""
    radius = closed_loop_spectral_radius(model, controller, rate_hz, delay_steps)
    if radius is not None and not radius < 1.0:
        raise ConfigError(
            f"controller '{getattr(controller, 'name', controller)}' makes the closed loop of "
            f"{model.name} unstable at {rate_hz:g} Hz "
            f"(largest eigenvalue magnitude {radius:.6f} >= 1)",
            source="controller",
        )
    fastest = float(np.max(model.natural_frequencies_hz()))
    if rate_hz < 4.0 * fastest:
        import sys

        sys.stderr.write(
            f"ride-sim: warning: {rate_hz:g} Hz is less than 4 x the fastest mode of {model.name} "
            f"({fastest:.1f} Hz): it is poorly resolved\n"
        )
    return radius
