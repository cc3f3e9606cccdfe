"""Validity warnings: a linear tyre in tension (total tyre force < 0), in simulate, run (from the bag)
and analyse, checked against the load ratio computed here."""

from __future__ import annotations

import numpy as np
import pytest

from ride_sim.analysis import validity
from ride_sim.analysis.metrics import TyreTension
from ride_sim.cli import main
from ride_sim.core.engine import simulate
from ride_sim.core.runconfig import RunConfig
from ride_road import road_for_run
from ride_controller import controller_for_run


def test_tension_counts_only_a_negative_total_force():
    t = TyreTension("tyre", 3000.0, 1000.0)
    t.add(np.array([0.0, -0.5, -1.0, -1.5, -2.0]))  # totals 3000, 1500, 0 (lifted, not pulling), -1500, -3000
    t.add(np.array([-1.25, 0.5]))
    assert (t.samples, t.in_tension) == (7, 3)
    assert t.seconds == pytest.approx(3e-3) and t.percent == pytest.approx(100 * 3 / 7)
    assert t.min_total_n == pytest.approx(-3000.0)
    line = t.warning()
    assert "'tyre' in tension" in line and "0.003 s" in line and "42.9 % of the run" in line and "-3 kN" in line
    quiet = TyreTension("tyre", 3000.0, 1000.0)
    quiet.add(np.array([-1.0, 0.0, 2.0]))
    assert quiet.warning() is None


@pytest.fixture(scope="module")
def bump():
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="passive", duration_s=2.0, rate_hz=1000.0)
    model = config.build_model()
    return config, model


def test_simulated_run_on_the_seed_bump_is_in_tension_as_its_load_ratio_says(bump):
    config, model = bump
    res = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=2.0, rate_hz=1000.0)
    total = model.static_tyre_load_n("tyre") * (1.0 + res.output("tyre.load_ratio"))
    n = int(np.count_nonzero(total < 0))
    assert n > 0 and total.min() == pytest.approx(-7.95e3, rel=2e-3)  # the issue's -7.95 kN
    lines = validity.simulated_lines(res, model, tyre_lift_off=False)
    assert len(lines) == 1 and "linear tyre 'tyre' in tension" in lines[0]
    assert f"for {n / 1000.0:.3g} s ({100 * n / total.size:.3g} % of the run)" in lines[0]
    lifted = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=2.0, rate_hz=1000.0,
                      tyre_lift_off=True)
    assert validity.simulated_lines(lifted, model, tyre_lift_off=True) == []


def test_recorded_run_gives_the_same_line_as_the_offline_one(bump, tmp_path):
    from ride_sim.app.offline_bag import write_offline_bag

    config, model = bump
    bag = write_offline_bag(config, tmp_path / "bag")
    res = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=2.0, rate_hz=1000.0)
    assert validity.recorded_lines(bag) == validity.simulated_lines(res, model, tyre_lift_off=False)
    assert len(validity.recorded_lines(bag)) == 1
    assert validity.recorded_lines(tmp_path / "not_a_bag") == []  # its problems are the run's own lines


@pytest.mark.parametrize("lift_off", [False, True])
def test_simulate_prints_the_warning_in_its_summary(capsys, lift_off):
    argv = ["simulate", "--model", "quarter_car", "--road", "seed_sine_bump", "--duration", "2"]
    assert main(argv + (["--tyre-lift-off"] if lift_off else [])) == 0
    out = capsys.readouterr().out
    warned = "validity warning: linear tyre 'tyre' in tension" in out
    assert warned is not lift_off


def test_analyse_warns_on_stderr(bump, tmp_path, capsys):
    from ride_sim.app.offline_bag import write_offline_bag

    config, _ = bump
    bag = write_offline_bag(config, tmp_path / "bag")
    assert main(["analyse", str(bag)]) == 0
    captured = capsys.readouterr()
    assert f"ride-sim: warning: passive ({bag}): linear tyre 'tyre' in tension" in captured.err
    assert "### Validity warnings" in captured.out
