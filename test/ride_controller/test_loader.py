"""Controller files: shipped names for every model family, strict keys, errors naming file and key."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_controller import PassiveController, PIDController, build_controller, load_controller
from ride_controller.signals import parse_measurement
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import load_model


@pytest.fixture(scope="module")
def quarter():
    return load_model("quarter_car")


@pytest.fixture(scope="module")
def half():
    return load_model("half_car")


@pytest.mark.parametrize("name", ["passive", "pid_seed", "pid_tuned", "skyhook", "groundhook", "lqr"])
@pytest.mark.parametrize("model_name", ["quarter_car", "half_car"])
def test_shipped_controllers_load_for_quarter_and_half_car(name, model_name):
    model = load_model(model_name)
    ctl = load_controller(name, model, 1000.0)
    assert isinstance(ctl.name, str)
    for s in ctl.sensor_names:
        assert s in model.output_names
    for a in ctl.actuator_names:
        assert f"actuator.{a}.force" in model.input_names
    ctl.reset()
    out = ctl.update(np.zeros(len(ctl.sensor_names)))
    assert np.shape(out) == (len(ctl.actuator_names),)


def test_pid_seed_reads_the_gains_as_printed(quarter, half):
    q = load_controller("pid_seed", quarter, 1000.0)
    assert isinstance(q, PIDController)
    (loop,) = q.loops
    assert (loop.gains.p, loop.gains.i, loop.gains.d) == (94.205, 15.741, 51.358)
    assert dict(loop.terms) == {"body.z.vel": 1.0}
    assert q.actuator_names == ("suspension",)
    h = load_controller("pid_seed", half, 1000.0)
    assert [(lp.gains.p, lp.gains.i, lp.gains.d) for lp in h.loops] == [(152.32, 68.921, 19.826)] * 2
    assert h.actuator_names == ("front", "rear")
    # front loop measures the body velocity above the front axle: z + a * pitch rate
    a = next(c.x_m for c in half.contacts if c.name == "front")
    assert dict(h.loops[0].terms) == {"body.z.vel": 1.0, "body.pitch.vel": pytest.approx(a)}


def test_family_selection_by_prefix_and_structure():
    # quarter_car_boileau_rakheja uses the quarter_car entry (prefix), half_car_* the half_car one
    ctl = load_controller("pid_seed", load_model("quarter_car_boileau_rakheja"), 500.0)
    assert ctl.loops[0].gains.p == 94.205
    ctl = load_controller("pid_seed", load_model("half_car_wan_schimmels"), 500.0)
    assert ctl.loops[0].gains.p == 152.32
    with pytest.raises(ConfigError) as info:
        load_controller("pid_seed", load_model("full_car"), 500.0)
    assert "pid_seed.yaml" in str(info.value) and "models" in str(info.value) and "full_car" in str(info.value)


def test_passive_file_gives_the_passive_controller(quarter):
    assert isinstance(load_controller("passive", quarter, 1000.0), PassiveController)


def _error(tmp_path, text, model, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_controller(str(path), model, 1000.0)
    return info.value


def test_errors_name_file_and_key(tmp_path, quarter):
    e = _error(tmp_path, "type: pid\nloops:\n  body:\n    measure: body.z.vell\n    gains: {p: 1}\n"
                         "    actuators: suspension\n", quarter)
    assert e.source.endswith("bad.yaml") and e.key == "loops.body.measure"
    assert "body.z.vell" in str(e) and "body.z.vel" in str(e)        # names the output and suggests
    e = _error(tmp_path, "type: pid\nloops:\n  body:\n    measure: body.z.vel\n    gains: {p: 1}\n"
                         "    actuators: wheel\n", quarter)
    assert e.key == "loops.body.actuators" and "unknown actuator 'wheel'" in str(e)
    e = _error(tmp_path, "type: pid\nloops:\n  body:\n    measure: body.z.vel\n    gains: {p: 1, q: 2}\n"
                         "    actuators: suspension\n", quarter)
    assert e.key == "loops.body.gains.q" and "unknown key" in str(e)
    e = _error(tmp_path, "type: pid\nloops:\n  body:\n    measure: body.z.vel\n    gains: {p: fast}\n"
                         "    actuators: suspension\n", quarter)
    assert e.key == "loops.body.gains.p" and "'fast'" in str(e)
    e = _error(tmp_path, "type: pidd\n", quarter)
    assert e.key == "type" and "pidd" in str(e)
    e = _error(tmp_path, "type: skyhook\ndamping_n_s_m: 100\nactuators: [suspension, roof]\n", quarter)
    assert e.key == "actuators" and "roof" in str(e)
    e = _error(tmp_path, "type: lqr\nweights: {body_acceleration: 1, head.z.jerk: 2}\nforce_weight: 1.0e-7\n", quarter)
    assert e.key == "weights.head.z.jerk"
    e = _error(tmp_path, "type: lqr\nweights: {body_acceleration: 1}\nforce_weight: 0\n", quarter)
    assert e.key == "force_weight"
    e = _error(tmp_path, "models:\n  quarter_car:\n    type: pid\n    loops:\n      b:\n        measure: body.z.vel\n"
                         "        gains: {p: 1}\n        actuators: suspension\n        extra: 1\n", quarter)
    assert e.key == "models.quarter_car.loops.b.extra"
    # the message is one line naming file and key
    assert "\n" not in str(e) and str(e).startswith(str(tmp_path / "bad.yaml") + ": models.quarter_car.loops.b.extra")


def test_unknown_shipped_name_lists_the_shipped_ones(quarter):
    with pytest.raises(ConfigError) as info:
        load_controller("pid_sed", quarter, 1000.0)
    assert "pid_seed" in str(info.value) and "pid_sed" in str(info.value)


def test_unstable_gains_are_refused_naming_gains_and_spectral_radius(tmp_path, quarter):
    # body-velocity feedback far above the ultimate gain (~ body mass / dt = 375 kN s/m at 1 kHz)
    e = _error(tmp_path, "type: pid\nloops:\n  body:\n    measure: body.z.vel\n    gains: {p: 900000}\n"
                         "    actuators: suspension\n", quarter)
    text = str(e)
    assert "unstable" in text and "P=900000" in text and "spectral radius" in text and "\n" not in text
    assert e.key == "loops"
    # positive feedback (the seed's printed e = Y - R taken literally with a large gain)
    e = _error(tmp_path, "type: pid\nloops:\n  body:\n    measure: body.z.pos\n    gains: {p: -20000}\n"
                         "    actuators: suspension\n", quarter)
    assert "unstable" in str(e) and "P=-20000" in str(e)


def test_allocation_gives_pure_heave_and_pitch(half):
    spec = {"type": "pid", "loops": {
        "bounce": {"measure": "body.z.vel", "gains": {"p": 1000}, "actuators": ["front", "rear"], "allocate": "heave"},
        "pitch": {"measure": "body.pitch.vel", "gains": {"p": 500}, "actuators": ["front", "rear"], "allocate": "pitch"}}}
    ctl = build_controller(spec, half, 1000.0)
    a = next(c.x_m for c in half.contacts if c.name == "front")
    b = -next(c.x_m for c in half.contacts if c.name == "rear")
    G = ctl.G  # columns: loops, rows: front, rear
    # heave column: Ff + Fr = 1, a Ff - b Fr = 0;  pitch column: Ff + Fr = 0, a Ff - b Fr = 1
    np.testing.assert_allclose([G[0, 0] + G[1, 0], a * G[0, 0] - b * G[1, 0]], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose([G[0, 1] + G[1, 1], a * G[0, 1] - b * G[1, 1]], [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(G[:, 0], [b / (a + b), a / (a + b)])


def test_measurement_expressions(half):
    assert parse_measurement("0.5*(body_front.vel + body_rear.vel)", half) == {"body_front.vel": 0.5,
                                                                             "body_rear.vel": 0.5}
    assert parse_measurement({"body.z.acc": 2, "seat.z.acc": -1}, half) == {"body.z.acc": 2.0, "seat.z.acc": -1.0}
    assert parse_measurement("-(body.z.vel - 2*front_axle.z.vel)/4", half) == {"body.z.vel": -0.25,
                                                                             "front_axle.z.vel": 0.5}
    x = next(a.lower.x_m for a in half.actuators if a.name == "seat")
    assert parse_measurement("actuator.seat.lower.acc", half) == {"body.z.acc": 1.0, "body.pitch.acc": x}
    for bad, why in [("body.z.vel * seat.z.vel", "linear"), ("body.z.vel + 1", "constant"), ("body.z.vel +", "early"),
                     ("nose.z.vel", "unknown plant output"), ("body.z.vel - body.z.vel", "zero"),
                     ("actuator.roof.upper.vel", "unknown actuator")]:
        with pytest.raises(ConfigError, match=why):
            parse_measurement(bad, half)


def test_skyhook_and_groundhook_laws(quarter):
    sky = load_controller("skyhook", quarter, 1000.0)
    gnd = load_controller("groundhook", quarter, 1000.0)
    assert sky.sensor_names == ("body.z.vel",) and gnd.sensor_names == ("wheel.z.vel",)
    c_sky = 2500.0
    sky.reset()
    assert sky.update(np.array([0.1]))[0] == pytest.approx(-c_sky * 0.1)    # body up -> push body down
    gnd.reset()
    assert gnd.update(np.array([0.1]))[0] > 0                               # wheel up -> push wheel down
    # seat skyhook by explicit actuator mapping, default velocity = the seat (upper end)
    ctl = build_controller({"type": "skyhook", "actuators": {"seat": {"damping_n_s_m": 300}}}, quarter, 1000.0)
    assert ctl.sensor_names == ("seat.z.vel",) and ctl.actuator_names == ("seat",)
    ctl.reset()
    assert ctl.update(np.array([-0.2]))[0] == pytest.approx(60.0)
    # force limit respected (3 kN suspension actuator); the slew limit 300 kN/s at 1 kHz = 300 N/sample
    sky.reset()
    assert sky.update(np.array([10.0]))[0] == pytest.approx(-300.0)
    out = [sky.update(np.array([10.0]))[0] for _ in range(20)]
    assert min(out) == pytest.approx(-3000.0) and math.isclose(out[-1], -3000.0)


@pytest.mark.parametrize("name", ["pid_seed", "pid_tuned", "skyhook", "groundhook", "lqr"])
def test_spec_rebuilds_the_same_controller(name, half):
    import json

    ctl = load_controller(name, half, 1000.0)
    again = build_controller(json.loads(json.dumps(ctl.spec())), half, 1000.0)   # as stored in a bag
    assert again.sensor_names == ctl.sensor_names and again.actuator_names == ctl.actuator_names
    for a, b in zip(ctl.linear_state_space(), again.linear_state_space()):
        np.testing.assert_array_equal(a, b)
