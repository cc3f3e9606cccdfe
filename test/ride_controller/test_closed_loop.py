"""The closed loop as one LTI system against the engine's per-sample loop, and against ride_sim.core.lti."""

from __future__ import annotations

import numpy as np
import pytest

from ride_controller import build_controller, load_controller
from ride_controller.closed_loop import build_closed_loop
from ride_sim.core.engine import simulate
from ride_sim.core.lti import closed_loop as lti_closed_loop
from ride_sim.core.model import load_model

RATE = 500.0


class Raised:
    """A road that starts 5 mm up (so outputs with road feedthrough are nonzero at k = 0) and
    carries a smooth bump."""

    def sample(self, t, contacts, hold_s=None):  # (the Road protocol; no jumps)
        t = np.asarray(t, dtype=float)
        rows_z, rows_v = [], []
        for c in contacts:
            tc = t + c.x_m / 20.0
            w = (tc > 0.3) & (tc < 0.5)
            rows_z.append(0.005 + np.where(w, 0.03 * np.sin(np.pi * (tc - 0.3) / 0.2) ** 2, 0.0))
            rows_v.append(np.where(w, 0.03 * np.pi / 0.2 * np.sin(2 * np.pi * (tc - 0.3) / 0.2), 0.0))
        return np.array(rows_z), np.array(rows_v)


def compare(model, ctl, duration=1.5, delay=1):
    res = simulate(model, Raised(), ctl, duration_s=duration, rate_hz=RATE, actuator_delay_steps=delay)
    assert res.meta["limited_samples"] == 0
    z, vz = Raised().sample(res.t_s, model.contacts)
    loop = build_closed_loop(model, ctl, rate_hz=RATE, actuator_delay_steps=delay)
    y = loop.simulate(np.vstack([z, vz]), method="loop").T
    scale = np.abs(res.outputs).max(axis=0)
    # the near-rigid human links' deflections are differences of much larger motions: compare
    # every output on the scale of the largest displacement / velocity / acceleration it mixes
    scale = np.maximum(scale, 1e-6 * np.abs(res.outputs).max())
    return np.max(np.abs(y - res.outputs) / scale), loop


@pytest.mark.parametrize("name", ["pid_seed", "pid_tuned", "skyhook", "groundhook", "lqr"])
def test_lti_loop_reproduces_the_engine(name):
    model = load_model("half_car")
    err, _ = compare(model, load_controller(name, model, RATE))
    assert err < 1e-8


def test_bumpless_start_with_a_nonzero_first_measurement_and_two_sample_delay():
    # the tyre deflection is nonzero at k = 0 on this road: the PID's derivative memory starts
    # there (no kick), which the LTI form reproduces through linear_initial_state
    model = load_model("quarter_car")
    spec = {"type": "pid", "loops": {"t": {"measure": "tyre.deflection", "gains": {"p": 2000, "i": 500, "d": 50},
                                           "actuators": "suspension", "integral": "tustin"}}}
    ctl = build_controller(spec, model, RATE)
    err, loop = compare(model, ctl, delay=2)
    assert err < 1e-8
    assert np.any(loop.initial_state(np.array([0.005, 0.0])) != 0)


def test_same_poles_as_ride_sim_lti():
    model = load_model("half_car")
    ctl = load_controller("pid_seed", model, RATE)
    mine = build_closed_loop(model, ctl, rate_hz=RATE).eigenvalues()
    other = lti_closed_loop(model, RATE, controller_ss=ctl.linear_state_space(1 / RATE),
                            sensor_cols=[model.output_index(n) for n in ctl.sensor_names],
                            actuator_cols=[model.input_index(f"actuator.{a}.force") for a in ctl.actuator_names])
    np.testing.assert_allclose(np.sort_complex(mine), np.sort_complex(other.eigenvalues), atol=1e-9)
