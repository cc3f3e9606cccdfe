"""The CTMS bus suspension example (test/ride_sim/core/test_engine_ctms_bus.py explains it): the
model, the PID, the road step and the continuous-time reference its tests share."""

from __future__ import annotations

import functools

import numpy as np
import scipy.signal

from ride_controller.loader import build_controller
from ride_sim.core.model import build_model

M1, M2, K1, B1, K2, B2 = 2500.0, 320.0, 80_000.0, 350.0, 500_000.0, 15_020.0
KD, KP, KI = 208_025.0, 832_100.0, 624_075.0
STEP_M = 0.1
RATE_HZ = 1000.0
#: the simulated time of the step tests: |Y| peaks about 55 ms after the step and stays below a
#: third of its peak over the window's second half, on both gain scales (checked by
#: :func:`continuous_peak_m`)
PEAK_WINDOW_S = 1.0


def bus_spec() -> dict:
    return {
        "name": "ctms_bus",
        "contacts": {"wheel": {"x_m": 0.0}},
        "bodies": {"wheel": {"mass_kg": M2, "group": "wheel"}, "body": {"mass_kg": M1}},
        "links": {"tyre": {"kind": "tyre", "lower": "road.wheel", "upper": "wheel", "stiffness_n_m": K2,
                           "damping_n_s_m": B2},
                  "suspension": {"kind": "suspension", "lower": "wheel", "upper": "body", "stiffness_n_m": K1,
                                 "damping_n_s_m": B1}},
        "actuators": {"suspension": {"lower": "wheel", "upper": "body", "force_limit_n": 1e12}},
    }


def bus_model():
    return build_model(bus_spec())


STEP_ROAD = {"type": "step", "height_m": STEP_M, "rise_length_m": 0.0, "start_m": 0.0, "speed_m_s": 20.0}


def pid(model, scale: float):
    """The CTMS PID. Its ideal derivative Kd Y' is Kd times the measured deflection rate (a plant
    output, so exact); P and I act on the deflection (backward-Euler integral). The "within 1 %"
    holds only so (measured: 9.665 and 5.078 mm at 1 kHz, +0.45 % and +0.53 %). A backward-
    difference derivative of the deflection instead gives 9.642 and 5.349 mm at 1 kHz (+0.20 % and
    +5.90 %; 9.624 and 5.052 mm at 10 kHz): the half-sample lag of the difference, not the plant
    (:func:`test_backward_difference_derivative_is_not_within_one_percent_at_doubled_gains`)."""
    return build_controller(pid_spec(scale), model, RATE_HZ, actuator_delay_steps=0)


def pid_spec(scale: float) -> dict:
    return {
        "name": "ctms_pid", "type": "pid", "anti_windup": "none", "integral": "backward_euler",
        "derivative_filter_s": 0.0,
        "loops": {"y": {"measure": "suspension.deflection", "gains": {"p": scale * KP, "i": scale * KI, "d": 0.0},
                        "actuators": "suspension"},
                  "y_rate": {"measure": "suspension.deflection_rate", "gains": {"p": scale * KD, "i": 0.0, "d": 0.0},
                             "actuators": "suspension"}},
    }


@functools.cache
def continuous_peak_m(scale: float) -> float:
    """Peak |Y| of the continuous loop for the 0.1 m step (states X1, X2, V1, V2, integral of Y),
    over PEAK_WINDOW_S; asserted to have decayed to under a third of it over the window's second
    half (the loop is stable: no larger peak can follow)."""
    kp, ki, kd = scale * KP, scale * KI, scale * KD
    A = np.zeros((5, 5))
    A[0, 2] = A[1, 3] = 1.0
    A[4, 0], A[4, 1] = 1.0, -1.0
    # U = -(kp Y + ki I + kd Y'),  Y = X1 - X2
    u_x = np.array([-kp, kp, -kd, kd, -ki])
    A[2] = (np.array([-K1, K1, -B1, B1, 0.0]) + u_x) / M1
    A[3] = (np.array([K1, -(K1 + K2), B1, -(B1 + B2), 0.0]) - u_x) / M2
    Bw = np.zeros((5, 1))
    Bw[3, 0] = K2 / M2             # W enters through k2 ...
    Bwd = np.zeros((5, 1))
    Bwd[3, 0] = B2 / M2            # ... and W' through b2: for a step, an impulse
    C = np.array([[1.0, -1.0, 0.0, 0.0, 0.0]])
    assert np.all(np.linalg.eigvals(A).real < 0)  # a stable loop: the response decays
    t = np.linspace(0.0, PEAK_WINDOW_S, round(PEAK_WINDOW_S * 20_000) + 1)  # 50 us: the peak to 1e-5
    _, y_step = scipy.signal.step((A, Bw, C, np.zeros((1, 1))), T=t)
    _, y_imp = scipy.signal.impulse((A, Bwd, C, np.zeros((1, 1))), T=t)
    y = np.abs(STEP_M * (y_step + y_imp))
    assert y[t >= PEAK_WINDOW_S / 2].max() < y.max() / 3, "the window ends before the response has settled"
    return float(y.max())
