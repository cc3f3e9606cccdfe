"""ride_sim.sweep.evaluate.metrics_rows: the row's metrics, computed for many cases and bodies at
once, equal segment_report of each signal."""

from __future__ import annotations

import numpy as np
import pytest

from ride_sim.analysis.metrics import segment_report
from ride_sim.sweep.evaluate import build_system, metrics_rows
from ride_sim.sweep.spec import Scenario


@pytest.mark.parametrize("rate_hz", [1000.0, 200.0])  # Wk by SOS at 1 kHz, by FFT at 200 Hz (auto)
def test_metrics_rows_equal_segment_report_for_every_body(rate_hz):
    from ride_road import load_road
    from ride_sim.core import engine

    scn = Scenario("quarter_car", (), "iso8608_C", 1, 20.0, "skyhook", (), 3.0, rate_hz, 1, False, False)
    system = build_system(scn)
    road = load_road("iso8608_C", speed_m_s=20.0)
    batch = engine.simulate_batch(system.model, road, 3, seed=4, duration_s=3.0, rate_hz=rate_hz,
                                  controller=system.controller, outputs=system.outputs)
    ys = batch.outputs
    rows = metrics_rows(system, ys, rate_hz)
    col = {n: i for i, n in enumerate(system.outputs)}
    assert len(system.bodies) == 7
    for y, row in zip(ys, rows):
        rep = segment_report({b: y[:, col[f"{b}.z.acc"]] for b in system.bodies}, rate_hz)
        for b in system.bodies:
            assert row[f"seg.{b}.a_w_m_s2"] == pytest.approx(rep[b]["weighted_rms_m_s2"], rel=1e-9, abs=0)
            assert row[f"seg.{b}.vdv_m_s1_75"] == pytest.approx(rep[b]["vdv_m_s1_75"], rel=1e-9, abs=0)
            assert row[f"seg.{b}.mtvv_m_s2"] == pytest.approx(rep[b]["mtvv_m_s2"], rel=1e-9, abs=0)
            assert row[f"seg.{b}.peak_m_s2"] == pytest.approx(rep[b]["peak_m_s2"], rel=1e-9, abs=0)
            assert row[f"seg.{b}.comfort"] == rep[b]["comfort"]
        assert row["head_a_w_m_s2"] == row["seg.head.a_w_m_s2"]
        travel = {n: np.abs(y[:, col[f"{n}.deflection"]]).max() for n in system.travel_links}
        assert row["link.seat.travel_peak_m"] == travel["seat"]
        assert row["suspension_travel_peak_m"] == travel["suspension"]
        for n in system.travel_links:  # r.m.s. of the deflection from static
            d = y[:, col[f"{n}.deflection"]]
            assert row[f"link.{n}.travel_rms_m"] == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-12)
        assert row["suspension_travel_rms_m"] == row["link.suspension.travel_rms_m"]
        ratio = y[:, col["tyre.load_ratio"]]
        assert row["tyre_load_ratio_peak"] == np.abs(ratio).max()
        assert row["tyre_load_ratio_rms"] == row["tyre.tyre.load_ratio_rms"] == pytest.approx(
            np.sqrt(np.mean(ratio ** 2)), rel=1e-12)
        assert row["liftoff_s"] == np.count_nonzero(ratio <= -1.0) / rate_hz
        f, v = y[:, col["actuator.suspension.force"]], y[:, col["actuator.suspension.stroke_rate"]]
        assert row["actuator_force_peak_n"] == max(np.abs(f).max(), np.abs(y[:, col["actuator.seat.force"]]).max())
        assert row["actuator.suspension.power_peak_w"] == np.abs(f * v).max() > 0
    assert rows[0]["head_a_w_m_s2"] != rows[1]["head_a_w_m_s2"]


def test_the_settle_window_removes_the_peak_of_an_iso_roads_start(tmp_path):
    """An ISO 8608 road starts at its random height: from t = 0 the peak tyre load of some realisations sits at
    t = 0 (the road's start, not the design). With the default settle_s (2 s) the rows' peaks and r.m.s. are
    those of t >= 2 s of the simulated signal (the per-step engine, computed here independently), lower than
    from t = 0 where the start held the peak, and no longer at the window's first sample."""
    from ride_road import load_road
    from ride_sim.core import engine
    from ride_sim.sweep import load_sweep
    from ride_sim.sweep.evaluate import run_chunk
    from ride_sim.sweep.spec import SETTLE_ISO_S

    text = ("base: {model: quarter_car, road: iso8608_D, speed_m_s: 20, controller: passive, duration_s: 4.0, "
            "rate_hz: 1000SETTLE}\nconditions: {road: [D], realisations: 8}\n")
    rows = {}
    for name, settle in (("default", ""), ("zero", ", settle_s: 0")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text.replace("SETTLE", settle))
        rows[name] = run_chunk(list(load_sweep(path).iter_cases()))
    assert SETTLE_ISO_S == 2.0 and {r["settle_s"] for r in rows["default"]} == {2.0}
    system = build_system(Scenario("quarter_car", (), "iso8608_D", 1, 20.0, "passive", (), 4.0, 1000.0, 1, False, False))
    at_start = 0
    k = 2000
    for late, early in zip(rows["default"], rows["zero"]):
        road = load_road("iso8608_D", seed=late["road_seed"], speed_m_s=20.0)
        ref = engine.simulate(system.model, road, system.controller, duration_s=4.0, rate_hz=1000.0)
        ratio, travel = ref.output("tyre.load_ratio"), ref.output("suspension.deflection")
        assert early["tyre_load_ratio_peak"] == pytest.approx(np.abs(ratio).max(), rel=1e-9)
        assert late["tyre_load_ratio_peak"] == pytest.approx(np.abs(ratio[k:]).max(), rel=1e-9)
        assert late["tyre_load_ratio_rms"] == pytest.approx(np.sqrt(np.mean(ratio[k:] ** 2)), rel=1e-9)
        assert late["suspension_travel_peak_m"] == pytest.approx(np.abs(travel[k:]).max(), rel=1e-9)
        assert late["suspension_travel_rms_m"] == pytest.approx(np.sqrt(np.mean(travel[k:] ** 2)), rel=1e-9)
        assert late["tyre_load_ratio_peak"] <= early["tyre_load_ratio_peak"]
        assert np.argmax(np.abs(ratio[k:])) > 0  # the window's peak is not its first sample
        if np.argmax(np.abs(ratio)) == 0:  # the start held the peak: settle_s removes it
            at_start += 1
            assert late["tyre_load_ratio_peak"] < early["tyre_load_ratio_peak"]
    assert at_start >= 1  # the case: at least one realisation's peak at t = 0 without the window
