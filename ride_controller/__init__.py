"""ride_controller: controllers for ride_sim plants (library; the ROS node is ride_controller.node).

Every controller implements :class:`ride_sim.core.controller.Controller` (sensor values in, actuator
forces out, once a sample) and, while no actuator limit is reached, exposes its discrete LTI form
``linear_state_space(dt) -> (Ac, Bc, Cc, Dc)`` (sensors -> forces) for the closed-loop analysis of
:mod:`ride_controller.closed_loop`. Load one with :func:`load_controller`.
"""

from ride_sim.core.controller import Controller, PassiveController

from ride_controller.loader import (
    build_controller,
    controller_for_run,
    controller_named,
    load_controller,
    shipped_controllers,
)
from ride_controller.pid import PIDController, PIDGains, PIDLoop

__all__ = [
    "Controller",
    "PassiveController",
    "PIDController",
    "PIDGains",
    "PIDLoop",
    "build_controller",
    "controller_for_run",
    "controller_named",
    "load_controller",
    "shipped_controllers",
]
