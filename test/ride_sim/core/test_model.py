"""The model builder against closed forms, invariants and independently derived expressions."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.cli.inspection import rigid_seat_response
from ride_sim.core.model import GRAVITY_M_S2, build_model, load_model, shipped_models


def frequency_response(model, f_hz, input_name, output_name):
    """y/u at s = j w from the continuous state space; road z and vz move together (vz = s z)."""
    A, B, C, D = model.state_space()
    out = model.output_names.index(output_name)
    cols = [model.input_names.index(input_name)]
    gains = [1.0]
    if input_name.endswith(".z") and input_name.startswith("road."):
        cols.append(model.input_names.index(input_name[:-2] + ".vz"))
    result = []
    for f in np.atleast_1d(f_hz):
        s = 2j * np.pi * f
        b = B[:, cols[0]] * gains[0] + (B[:, cols[1]] * s if len(cols) > 1 else 0)
        d = D[out, cols[0]] + (D[out, cols[1]] * s if len(cols) > 1 else 0)
        x = np.linalg.solve(s * np.eye(A.shape[0]) - A, b)
        result.append(C[out] @ x + d)
    return np.array(result)


@pytest.mark.parametrize("name", shipped_models())
def test_matrices_symmetric_and_definite(name):
    model = load_model(name)
    assert np.allclose(model.M, model.M.T)
    assert np.linalg.eigvalsh(model.M).min() > 0
    for matrix in (model.K, model.C):
        assert np.allclose(matrix, matrix.T, rtol=0, atol=1e-9 * np.abs(matrix).max())
        assert np.linalg.eigvalsh(matrix).min() >= -1e-9 * np.abs(matrix).max()
    assert np.linalg.eigvalsh(model.K).min() > 0  # every body is held


@pytest.mark.parametrize("name", shipped_models())
def test_static_tyre_loads_sum_to_weight(name):
    model = load_model(name)
    loads = [model.static_tyre_load_n(link.name) for link in model.tyre_links]
    assert all(load > 0 for load in loads)
    expected = GRAVITY_M_S2 * sum(b.mass_kg for b in model.bodies)
    assert math.isclose(sum(loads), expected, rel_tol=1e-12)


def test_half_car_static_axle_split_follows_lever_rule():
    # Body on two axles with the seat+human at seat_x: moments about the CG balance.
    model = load_model("half_car")
    a, b = 1.098, 1.468
    seat_x = model.spec["parameters"]["seat_x_m"]
    occupant = sum(body.mass_kg for body in model.bodies if body.group in ("seat", "human"))
    sprung = 505.1
    front_body = (sprung * b + occupant * (b + seat_x)) / (a + b) * GRAVITY_M_S2
    front_tyre = front_body + 28.58 * GRAVITY_M_S2
    assert math.isclose(model.static_tyre_load_n("front_tyre"), front_tyre, rel_tol=1e-12)


def two_dof_body_transfer(f_hz, m1, m2, k1, c1, k2, c2):
    """Body / road displacement of a 2-DOF quarter car, derived by hand from
    m1 x1'' = k1 (r - x1) + c1 (r' - x1') - k2 (x1 - x2) - c2 (x1' - x2')
    m2 x2'' = k2 (x1 - x2) + c2 (x1' - x2')."""
    s = 2j * np.pi * np.asarray(f_hz)
    wheel = m1 * s**2 + (c1 + c2) * s + k1 + k2
    body = m2 * s**2 + c2 * s + k2
    coupling = c2 * s + k2
    return (k1 + c1 * s) * coupling / (wheel * body - coupling**2)


def test_two_dof_quarter_car_transfer_function():
    model = load_model("quarter_car_2dof")
    f = np.logspace(-1, 2, 60)
    got = frequency_response(model, f, "road.wheel.z", "body.z.pos")
    expected = two_dof_body_transfer(f, 60.0, 375.0, 200000.0, 7.0, 15000.0, 475.0)
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    # acceleration output is s^2 times displacement
    acc = frequency_response(model, f, "road.wheel.z", "body.z.acc")
    np.testing.assert_allclose(acc, (2j * np.pi * f) ** 2 * expected, rtol=1e-8)


def test_dynamic_tyre_force_output():
    model = load_model("quarter_car_2dof")
    f = np.array([0.5, 3.0, 9.5, 20.0])
    s = 2j * np.pi * f
    x1 = frequency_response(model, f, "road.wheel.z", "wheel.z.pos")
    force = frequency_response(model, f, "road.wheel.z", "tyre.force")
    np.testing.assert_allclose(force, (200000.0 + 7.0 * s) * (1 - x1), rtol=1e-9)
    ratio = frequency_response(model, f, "road.wheel.z", "tyre.load_ratio")
    np.testing.assert_allclose(ratio, force / (435.0 * GRAVITY_M_S2), rtol=1e-9)


def symmetric_half_car_spec():
    spec = copy.deepcopy(load_model("half_car").spec)
    half = 1.3
    spec["parameters"]["seat_x_m"] = 0.0
    spec["contacts"]["front"]["x_m"] = half
    spec["contacts"]["rear"]["x_m"] = -half
    for end, sign in (("front", 1.0), ("rear", -1.0)):
        spec["links"][f"{end}_suspension"]["upper"]["x_m"] = sign * half
        spec["links"][f"{end}_suspension"]["stiffness_n_m"] = 17500.0
        spec["links"][f"{end}_suspension"]["damping_n_s_m"] = 1000.0
        spec["actuators"][end]["upper"]["x_m"] = sign * half
        spec["outputs"][f"body_{end}"]["point"]["x_m"] = sign * half
        spec["bodies"][f"{end}_axle"]["mass_kg"] = 40.0
    spec["links"]["seat"]["lower"]["x_m"] = "${seat_x_m}"
    return spec


def test_symmetric_half_car_does_not_pitch():
    model = build_model(symmetric_half_car_spec(), source="symmetric")
    A, B, C, D = model.state_space()
    # identical front and rear road input: sum the two contacts' columns
    f = np.logspace(-1, 1.7, 40)
    pitch = model.output_names.index("body.pitch.pos")
    worst = 0.0
    for fj in f:
        s = 2j * np.pi * fj
        b = sum(B[:, model.input_names.index(f"road.{c}.z")] + s * B[:, model.input_names.index(f"road.{c}.vz")]
                for c in ("front", "rear"))
        x = np.linalg.solve(s * np.eye(A.shape[0]) - A, b)
        worst = max(worst, abs(C[pitch] @ x))
    assert worst < 1e-12
    # and it does pitch when only the front is excited (the test can fail)
    front = frequency_response(model, [1.2], "road.front.z", "body.pitch.pos")
    assert abs(front[0]) > 1e-3


def test_seat_position_is_a_parameter():
    base = load_model("half_car")
    moved = load_model("half_car", overrides={"parameters.seat_x_m": -0.9})
    assert moved.static_tyre_load_n("rear_tyre") > base.static_tyre_load_n("rear_tyre")
    link = next(l for l in moved.links if l.name == "seat")
    assert link.lower.x_m == -0.9


def test_rigid_seat_human_matches_reference_checks():
    # docs/MODELS.md, "Provenance": Wan & Schimmels rigid-seat modes about 4.4, 12.4, 19.4, 34.0 Hz
    r = rigid_seat_response(load_model("half_car_wan_schimmels"))
    np.testing.assert_allclose(r.natural_frequencies_hz, [4.4, 12.4, 19.4, 34.0], rtol=0.02)
    head = r.segments.index("head")
    f_peak, t_peak = r.peak(r.transmissibility[head])
    assert abs(t_peak - 1.37) < 0.03 and abs(f_peak - 4.0) < 0.3
    assert abs(r.apparent_mass_kg[0] - r.static_mass_kg) < 0.01 * r.static_mass_kg  # ~static at 0.1 Hz
    br = rigid_seat_response(load_model("quarter_car_boileau_rakheja"))
    f_peak, t_peak = br.peak(br.transmissibility[br.segments.index("head")])
    assert abs(t_peak - 1.78) < 0.03 and abs(f_peak - 4.7) < 0.3


def test_full_car_is_general():
    model = load_model("full_car")
    assert {"body.z", "body.pitch", "body.roll"} <= set(model.dof_names)
    assert model.n_dof == 12
    # a left-only input rolls the body, an identical left+right input at the axle does not roll it
    # much beyond the seat's small lateral offset
    left = frequency_response(model, [1.5], "road.front_left.z", "body.roll.pos")
    assert abs(left[0]) > 1e-3


MINIMAL = {
    "contacts": {"c": {"x_m": 0.0}},
    "bodies": {"m": {"mass_kg": 10.0}, "n": {"mass_kg": 5.0}},
    "links": {
        "tyre": {"kind": "tyre", "lower": "road.c", "upper": "m", "stiffness_n_m": 1000.0, "damping_n_s_m": 1.0},
        "top": {"lower": "m", "upper": "n", "stiffness_n_m": 500.0, "damping_n_s_m": 2.0},
    },
}


@pytest.mark.parametrize("mutate, key, words", [
    (lambda s: s["bodies"]["m"].update(colour="red"), "bodies.m.colour", "unknown key"),
    (lambda s: s["bodies"]["m"].pop("mass_kg"), "bodies.m.mass_kg", "missing"),
    (lambda s: s["bodies"]["m"].update(mass_kg=0.0), "bodies.m.mass_kg", "0 kg is outside the plausible range "
                                                                          "0.001-1e+06 kg"),
    (lambda s: s["links"]["top"].update(stiffness_n_m=-5.0), "links.top.stiffness_n_m", "-5 N/m is outside"),
    (lambda s: s["links"]["top"].update(damping_n_s_m=-1.0), "links.top.damping_n_s_m", "range 0-1e+08 N s/m"),
    # issue 30, item 7: absurd values are refused as such, not as an unstable loop or a free motion
    (lambda s: s["bodies"]["m"].update(mass_kg=1e-30), "bodies.m.mass_kg", "1e-30 kg is outside"),
    (lambda s: s["bodies"]["m"].update(mass_kg=2e6), "bodies.m.mass_kg", "2e+06 kg is outside"),
    (lambda s: s["links"]["tyre"].update(stiffness_n_m=1e30), "links.tyre.stiffness_n_m", "1e+30 N/m is outside "
                                                                                            "the plausible range 1-1e+10"),
    (lambda s: s["links"]["top"].update(stiffness_n_m=1.0) or s["links"]["tyre"].update(stiffness_n_m=1e10),
     "links", "ill-conditioned"),
    (lambda s: s["links"]["top"].update(upper="ghost"), "links.top.upper", "unknown body 'ghost'"),
    (lambda s: s["bodies"].update(island={"mass_kg": 1.0}), "bodies.island", "not connected"),
    (lambda s: s["bodies"]["n"].update(mass_kg=float("nan")), "bodies.n.mass_kg", "finite"),
    (lambda s: s["links"]["top"].update(stiffness_n_m=float("inf")), "links.top.stiffness_n_m", "finite"),
    (lambda s: s["links"]["tyre"].update(lower="road.nowhere"), "links.tyre.lower", "unknown road contact"),
    (lambda s: s.update(extras={}), "extras", "unknown key"),
])
def test_bad_model_refused_naming_file_and_key(mutate, key, words):
    spec = copy.deepcopy(MINIMAL)
    mutate(spec)
    with pytest.raises(ConfigError) as err:
        build_model(spec, source="bad.yaml")
    message = str(err.value)
    assert message.startswith("bad.yaml: ")
    assert key in message and words in message
    assert "\n" not in message


def test_minimal_model_builds():
    model = build_model(copy.deepcopy(MINIMAL), source="ok.yaml")
    assert model.dof_names == ["m.z", "n.z"]


def test_every_shipped_model_value_carries_a_provenance_tag():
    """A line of config/models that sets a number says where it comes from: [S], [L], [A]
    (docs/MODELS.md, "Provenance"); values given as ${parameter} inherit the parameter's tag."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[3] / "config" / "models"
    number = re.compile(r":\s*-?\d|[{,]\s*\w+:\s*-?\d")
    missing = []
    for path in sorted(root.rglob("*.yaml")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if code.lstrip().startswith(("description:", "name:")):
                continue
            if number.search(code) and not re.search(r"\[(S|L|A)\]", line):
                missing.append(f"{path.relative_to(root)}:{i}: {line.strip()}")
    assert not missing, "\n".join(missing)


def test_modes_are_the_closed_form_poles_and_model_info_prints_four_digits():
    """1-DOF m, k, c on the road: lambda = -zeta wn +- i wn sqrt(1 - zeta^2), wn = sqrt(k/m)."""
    from ride_sim.cli.inspection import describe

    m, k, c = 12.0, 4800.0, 30.0
    model = build_model({"name": "one", "contacts": {"w": {}}, "bodies": {"b": {"mass_kg": m}},
                         "links": {"t": {"kind": "tyre", "lower": "road.w", "upper": "b", "stiffness_n_m": k,
                                         "damping_n_s_m": c}}})
    wn = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    (mode,) = model.modes()
    assert mode.pole.real == pytest.approx(-zeta * wn, rel=1e-12)
    assert mode.pole.imag == pytest.approx(wn * math.sqrt(1 - zeta**2), rel=1e-12)
    assert mode.undamped_hz == pytest.approx(wn / (2 * math.pi), rel=1e-12)
    assert mode.damped_hz == pytest.approx(wn * math.sqrt(1 - zeta**2) / (2 * math.pi), rel=1e-12)
    assert mode.zeta == pytest.approx(zeta, rel=1e-12)
    text = describe(model)
    # -1.25 +- 19.96j; damped 3.177 Hz, undamped 3.183 Hz, zeta 0.06250
    assert "-1.250 ± 19.96j  damped 3.177 Hz, undamped 3.183 Hz, zeta 0.06250" in text


def test_a_motion_no_link_restrains_is_told_from_stiffnesses_too_far_apart():
    """The geometry decides: a pitch DOF with every link at the CG is unrestrained whatever the
    stiffnesses; two links with 1e10 between them are merely ill-conditioned, and the message
    names the two stiffnesses (issue 30: a 1e30 N/m tyre was reported as a free motion)."""
    spec = copy.deepcopy(MINIMAL)
    spec["bodies"]["m"]["pitch_inertia_kg_m2"] = 10.0
    with pytest.raises(ConfigError, match="rigid-body motion unrestrained"):
        build_model(spec, source="bad.yaml")
    spec = copy.deepcopy(MINIMAL)
    spec["links"]["top"]["stiffness_n_m"] = 1.0
    spec["links"]["tyre"]["stiffness_n_m"] = 1e10
    with pytest.raises(ConfigError) as err:
        build_model(spec, source="bad.yaml")
    assert "ill-conditioned" in str(err.value) and "links.top.stiffness_n_m 1 " in str(err.value) \
        and "links.tyre.stiffness_n_m 1e+10" in str(err.value)
    spec["links"]["tyre"]["stiffness_n_m"] = 1e8  # 1e8 apart: fine
    build_model(spec, source="ok.yaml")
