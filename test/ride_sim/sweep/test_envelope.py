"""The LQ envelope (ride_sim.sweep.envelope): Lyapunov r.m.s. against closed forms, against long
simulations of the same loop through the engine, and the bound it must be."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_sim.core import engine
from ride_sim.core.iso2631 import weight
from ride_sim.core.model import load_model
from ride_sim.sweep import envelope as ev

GD_C = 256e-6  # class C geometric mean, m^3
SPEED = 20.0
RATE = 1000.0


def _controller(name: str, model, rate_hz: float = RATE):
    from ride_controller.loader import build_controller

    from ride_sim.core import config as cfg

    data, path = cfg.load("controllers", name)
    return build_controller(data, model, rate_hz, source=str(path), actuator_delay_steps=1, check_stability=False)


def test_road_velocity_is_white_of_the_iso_intensity():
    # (2 pi n0)^2 Gd(n0) v: the velocity PSD of Gd(n0) (n / n0)^-2, at any frequency
    w = ev.road_velocity_psd(GD_C, SPEED)
    f = np.array([0.5, 3.0, 40.0])
    displacement_psd = GD_C * (f / SPEED / 0.1) ** -2 / SPEED
    np.testing.assert_allclose((2 * np.pi * f) ** 2 * displacement_psd, w, rtol=1e-12)
    # the held per-step sequence: variance W fs / 2, its periodogram tends to W at low frequency
    road = ev.WhiteVelocityRoad(GD_C, SPEED, RATE, seed=3)
    _, v = road.sample(engine.time_vector(200.0, RATE), [None])
    assert np.var(v[0]) == pytest.approx(w * RATE / 2, rel=0.02)
    spectrum = np.abs(np.fft.rfft(v[0])) ** 2 * 2 / (RATE * v.shape[1])
    freq = np.fft.rfftfreq(v.shape[1], 1 / RATE)
    assert np.mean(spectrum[(freq > 1) & (freq < 20)]) == pytest.approx(w, rel=0.03)


@pytest.mark.parametrize("rate_hz", [1000.0, 8000.0])
def test_passive_two_dof_quarter_car_matches_the_closed_forms(rate_hz):
    """Continuous closed forms for white road velocity of intensity q (E[v(t) v(s)] = q delta(t - s),
    q = W / 2), no tyre damping (Gobbi & Mastinu, J. Sound Vib. 245 (2001); Hrovat 1997):
    E[travel^2] = q (m_s + m_u) / (2 c_s),  E[body acc^2] = q / 2 (c_s k_t / m_s^2 + k_s^2 (m_s + m_u) / (c_s m_s^2)).
    The sampled loop (held road velocity, ZOH plant) agrees to well within 1e-4 at 1 kHz already."""
    model = load_model("quarter_car_2dof", overrides={"links.tyre.damping_n_s_m": 0.0})
    ms, mu, ks, cs, kt = 375.0, 60.0, 15000.0, 475.0, 200000.0
    q = ev.road_velocity_psd(GD_C, SPEED) / 2
    # a leak 100 times below the envelope's: the road velocity white down to 0.02 mHz
    travel, acc = ev.output_rms(model, None, rate_hz, GD_C, SPEED, ["suspension.deflection", "body.z.acc"],
                                cutoff_cycles_m=ev.CUTOFF_CYCLES_M / 100)
    tol = 1e-4
    assert travel ** 2 == pytest.approx(q * (ms + mu) / (2 * cs), rel=tol)
    assert acc ** 2 == pytest.approx(q / 2 * (cs * kt / ms ** 2 + ks ** 2 * (ms + mu) / (cs * ms ** 2)), rel=tol)


def _simulated(model, controller, seconds: float, n: int):
    """a_w of the head, tyre load ratio r.m.s., travel r.m.s. and the force r.m.s., per realisation,
    through engine.simulate_batch on the white-velocity road (the first 5 s dropped)."""
    road = ev.WhiteVelocityRoad(GD_C, SPEED, RATE, seed=0)
    outs = list(ev._quantity_rows(model)) + ["actuator.suspension.force"]  # the head (else the last body) first
    batch = engine.simulate_batch(model, road, n, seed=11, duration_s=seconds + 5.0, rate_hz=RATE,
                                  controller=controller, outputs=outs)
    k = int(5 * RATE)
    y = batch.outputs
    aw = weight(np.ascontiguousarray(y[:, :, 0]), RATE, "Wk", "sos")[:, k:]
    rms = np.sqrt(np.mean(y[:, k:, 1:] ** 2, axis=1))
    return np.column_stack([np.sqrt(np.mean(aw ** 2, axis=1)), rms])


@pytest.mark.parametrize("name", ["passive", "skyhook", "lqr", "pid_seed"])
def test_lyapunov_rms_equals_a_long_simulation_of_the_same_loop(name):
    model = load_model("quarter_car")
    controller = None if name == "passive" else _controller(name, model)
    exact = ev.closed_loop_rms(model, controller, RATE, GD_C, SPEED)
    sims = _simulated(model, controller, 60.0, 8)
    mean = sims.mean(axis=0)
    err = sims.std(axis=0, ddof=1) / math.sqrt(sims.shape[0])
    want = [exact.head_a_w_m_s2, exact.tyre_load_ratio_rms, exact.suspension_travel_rms_m,
            exact.force_rms_n.get("suspension", 0.0)]
    for j, (m, e, w) in enumerate(zip(mean, err, want)):
        # a bias of the r.m.s. estimator of 1 % (60 s of a process with ~1 s correlation) is allowed
        assert abs(m - w) <= 4 * e + 0.01 * w, (name, j, m, w, e)


def test_a_neutral_mode_the_road_cannot_reach_is_projected_out_pid_tuned_on_the_2dof_car():
    """pid_tuned integrates body velocity: the offset between that integral and the body's height is a
    mode exactly on the unit circle, next to modes at 1 - 1e-7. Its coupling to the road is rounding
    (relative 1e-13): the r.m.s. exists and equals a long simulation of the same loop."""
    model = load_model("quarter_car_2dof")
    controller = _controller("pid_tuned", model)
    exact = ev.closed_loop_rms(model, controller, RATE, GD_C, SPEED)
    sims = _simulated(model, controller, 60.0, 8)
    mean, err = sims.mean(axis=0), sims.std(axis=0, ddof=1) / math.sqrt(sims.shape[0])
    want = [exact.head_a_w_m_s2, exact.tyre_load_ratio_rms, exact.suspension_travel_rms_m, exact.force_rms_n["suspension"]]
    for j, (m, e, w) in enumerate(zip(mean, err, want)):
        assert abs(m - w) <= 4 * e + 0.01 * w, (j, m, w, e)
    env = ev.Envelope(model, RATE, GD_C, SPEED)
    gap = env.gap(exact)
    assert 0 < gap["gap"] < 1 and gap["dual_bound_a_w_m_s2"] < exact.head_a_w_m_s2


def test_a_neutral_mode_the_road_drives_is_refused_and_the_threshold_is_relative():
    A = np.diag([1.0, 0.5])
    H, Hv = np.eye(2), np.zeros(2)
    for scale in (1.0, 1e-6, 1e6):  # relative: the same verdict at any units of the road input
        with pytest.raises(ev.ConfigError, match="excites a mode on the unit circle"):
            ev.stationary_rms(A, scale * np.array([[1e-3], [1.0]]), H, Hv, 1.0)
        rms = ev.stationary_rms(A, scale * np.array([[ev.COUPLING_TOLERANCE / 10], [1.0]]), H, Hv, 1.0)
        # the neutral state does not accumulate (only this step's rounding-sized input); the other has
        # variance scale^2 / (1 - 0.25)
        assert rms[0] == pytest.approx(scale * ev.COUPLING_TOLERANCE / 10, rel=1e-9) and rms[1] == pytest.approx(scale / math.sqrt(0.75), rel=1e-12)


def test_envelope_command_takes_numbers_and_names_in_set(capsys):
    from ride_sim.cli import main

    assert main(["sweep", "envelope", "--controller", "passive", "--set", "links.seat.stiffness_n_m=20000"]) == 0
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| passive")][0]
    soft = ev.closed_loop_rms(load_model("quarter_car", overrides={"links.seat.stiffness_n_m": 20000}), None, RATE,
                              GD_C, SPEED)
    assert float(row.split("|")[3]) == pytest.approx(soft.head_a_w_m_s2, abs=5e-4)
    assert main(["sweep", "envelope", "--controller", "passive", "--set", "links.seat.nope=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "links.seat.nope" in err
    with pytest.raises(SystemExit) as stop:  # refused by the option's type, as argparse refuses a usage error
        main(["sweep", "envelope", "--speed", "inf"])
    assert stop.value.code == 2
    assert "--speed: expected a positive number in m/s" in capsys.readouterr().err


def test_lq_closed_loop_rms_equals_its_own_simulation():
    env = ev.Envelope(load_model("quarter_car"), RATE, GD_C, SPEED)
    r, K = env.solve((1.0, 1.0, 1.0, 1.0))
    acl = env.A - env.B @ K
    rng = np.random.default_rng(5)
    n_real, n_t, skip = 16, 40_000, 5_000
    X = np.zeros((env.A.shape[0], n_real))
    acc = np.zeros((env.H.shape[0], n_real))
    for k in range(n_t):
        v = rng.standard_normal(n_real) * math.sqrt(env.sigma2)
        if k >= skip:
            acc += (env.H @ X + env.Hv[:, None] * v) ** 2
        X = acl @ X + env.G @ v[None, :]
    rms = np.sqrt(acc / (n_t - skip))
    np.testing.assert_allclose(rms.mean(axis=1), r, rtol=0.03)


def test_envelope_bounds_every_linear_controller_and_dual_is_consistent():
    model = load_model("quarter_car")
    env = ev.Envelope(model, RATE, GD_C, SPEED)
    for name in ("passive", "skyhook", "lqr", "pid_seed"):
        design = env.passive if name == "passive" else ev.closed_loop_rms(model, _controller(name, model), RATE,
                                                                           GD_C, SPEED)
        g = env.gap(design)
        assert g["converged"]
        # weak duality: the dual bound is below any controller meeting the bounds, this design included
        assert g["dual_bound_a_w_m_s2"] <= design.head_a_w_m_s2 * (1 + 1e-9), name
        assert g["gap"] >= -1e-9, name
        # the primal LQ point at the optimal multipliers meets the bounds and reaches the dual value
        assert g["tyre_load_ratio_rms"] <= g["bounds"]["tyre_load_ratio_rms"] * (1 + 1e-3)
        assert g["suspension_travel_rms_m"] <= g["bounds"]["suspension_travel_rms_m"] * (1 + 1e-3)
        assert g["force_rms_n"] <= g["bounds"]["force_rms_n"] * (1 + 1e-3)
        assert g["head_a_w_m_s2"] == pytest.approx(g["dual_bound_a_w_m_s2"], rel=2e-3)


def test_more_weight_on_a_quantity_lowers_it():
    env = ev.Envelope(load_model("quarter_car"), RATE, GD_C, SPEED)
    grid = env.grid([0.1, 1.0, 10.0], [1.0])
    assert np.all(np.diff(grid[:, 3]) < 0)      # tyre load r.m.s. falls with its weight
    assert np.all(np.diff(grid[:, 2]) > 0)      # and the head pays for it
    grid = env.grid([1.0], [0.1, 1.0, 10.0])
    assert np.all(np.diff(grid[:, 4]) < 0)      # travel r.m.s. falls with its weight


def test_envelope_refuses_a_two_contact_model():
    from ride_sim.core.errors import ConfigError

    with pytest.raises(ConfigError, match="one road contact"):
        ev.Envelope(load_model("half_car"), RATE, GD_C, SPEED)



def test_sweep_report_shows_each_front_design_against_the_envelope(tmp_path, capsys):
    from ride_sim.cli import main

    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: env\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, "
                     "duration_s: 1.0, rate_hz: 500, speed_m_s: 20, settle_s: 0.2}\naxes:\n  controller.damping_n_s_m: [800, 2500]\n")
    result, out = tmp_path / "r.parquet", tmp_path / "rep"
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    assert main(["sweep", "report", str(result), "--out", str(out), "--envelope", "1"]) == 0
    html_text = (out / "report.html").read_text()
    assert "Distance from the physical limit" in html_text and "Lyapunov" in html_text
    from ride_sim.sweep.report import envelope_distances, load_designs, pareto_mask, OBJECTIVES

    _, spec, _, _, d = load_designs(result)
    front = pareto_mask(np.column_stack([d.metrics[m] for m in OBJECTIVES]))
    rows, _ = envelope_distances(spec, d, front, 1)
    best = int(np.flatnonzero(front)[np.argmin(d.metrics["head_a_w_m_s2"][front])])
    # the row is the design's own Lyapunov r.m.s. and its distance from its model's envelope
    model = load_model("quarter_car_2dof")
    ctl_gain = d.values["controller.damping_n_s_m"][best]
    from ride_controller.loader import build_controller

    ctl = build_controller({"type": "skyhook", "damping_n_s_m": ctl_gain}, model, 500.0, source="t",
                           actuator_delay_steps=1, check_stability=False)
    own = ev.closed_loop_rms(model, ctl, 500.0, GD_C, 20.0)
    env = ev.Envelope(model, 500.0, GD_C, 20.0)
    assert rows[0][2:5] == pytest.approx([own.head_a_w_m_s2, own.tyre_load_ratio_rms, own.suspension_travel_rms_m],
                                         rel=1e-12)
    assert rows[0][6] == pytest.approx(env.gap(own)["gap"], rel=1e-6) and 0 < rows[0][6] < 1
