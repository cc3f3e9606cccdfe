"""Tuning: Ziegler-Nichols from eigenvalues (checked by simulation), the shipped tuned PID against
passive through engine.simulate, the batched linear evaluation, the CLI."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
import scipy.linalg

from ride_controller import build_controller, load_controller
from ride_controller.closed_loop import build_closed_loop, stability
from ride_controller.controller_file import pid_yaml_block, write_controller_block
from ride_controller.optimise import Limits, evaluate_engine, evaluate_linear, make_scenario, optimise_passive, optimise_pid
from ride_controller.ziegler_nichols import ziegler_nichols
from ride_road import build_road
from ride_sim.core import config as cfg
from ride_sim.core.iso2631 import weight
from ride_sim.cli.tune import add_tune_commands
from ride_sim.core.engine import simulate, simulate_batch
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import load_model

RATE = 1000.0
P_ONLY = {"type": "pid", "loops": {"body": {"measure": "body.z.vel", "gains": {"p": 1.0}, "actuators": "suspension"}}}


@pytest.fixture(scope="module")
def unlimited():
    """The 2-DOF quarter car with actuator limits far away, so growth stays linear."""
    return load_model("quarter_car_2dof", overrides={"actuators.suspension.force_limit_n": 1e15,
                                                      "actuators.suspension.rate_limit_n_s": 1e18})


@pytest.fixture(scope="module")
def zn(unlimited):
    base = build_controller(P_ONLY, unlimited, RATE, check_stability=False)
    return ziegler_nichols(unlimited, base)


def p_controller(model, kp):
    spec = {"type": "pid", "loops": {"body": {"measure": "body.z.vel", "gains": {"p": kp}, "actuators": "suspension"}}}
    return build_controller(spec, model, RATE, check_stability=False)


def test_zn_ultimate_gain_is_marginally_stable(unlimited, zn):
    assert zn.ku is not None and zn.tu_s is not None
    rho = lambda k: stability(build_closed_loop(unlimited, p_controller(unlimited, k), rate_hz=RATE))[0]  # noqa: E731
    assert abs(rho(zn.ku) - 1.0) < 1e-9
    assert rho(0.99 * zn.ku) < 1.0 < rho(1.01 * zn.ku)
    # Independent estimate: well above the suspension and wheel-hop frequencies, the body is a
    # free mass m for the actuator, so v_{k+1} = v_k - (K dt / m) v_{k-1}; its characteristic
    # polynomial z^2 - z + K dt / m has |z| = 1 at K = m / dt, z = exp(+-j pi/3): Tu = 6 dt.
    m_body = next(b.mass_kg for b in unlimited.bodies if b.name == "body")
    assert zn.ku == pytest.approx(m_body * RATE, rel=0.03)
    assert zn.tu_s == pytest.approx(6.0 / RATE, rel=0.03)


class Kick:
    """A 1 mm road step at t = 0.1 s, then a constant road."""

    def sample(self, t, contacts, hold_s=None):  # (the Road protocol; no jumps)
        return (np.where(np.asarray(t) >= 0.1, 1e-3, 0.0)[np.newaxis], np.zeros((1, np.size(t))))


def critical_mode(model, zn, kp):
    loop = build_closed_loop(model, p_controller(model, kp), rate_hz=RATE)
    lam, vl = scipy.linalg.eig(loop.A, left=True, right=False)
    i = int(np.argmin(np.abs(lam - zn.critical_eigenvalue)))
    return lam[i], vl[:, i]


@pytest.mark.parametrize("factor", [0.98, 1.02])
def test_zn_eigenvalues_agree_with_the_simulated_loop(unlimited, zn, factor):
    """Just below / above Ku the critical mode of the engine's own run decays / grows by lambda."""
    kp = factor * zn.ku
    lam, w = critical_mode(unlimited, zn, kp)
    assert (abs(lam) < 1.0) == (factor < 1.0)
    res = simulate(unlimited, Kick(), p_controller(unlimited, kp), duration_s=0.5, rate_hz=RATE)
    assert res.meta["limited_samples"] == 0
    # The loop state X_k = [plant state, force acting at k] rebuilt from the engine's signals;
    # with the road constant after the kick, the modal coordinate q = w^H X obeys
    # (q_{k+1} - q_k) = lambda (q_k - q_{k-1}).
    X = np.hstack([np.column_stack([res.output(n) for n in unlimited.state_names]),
                   res.input("actuator.suspension.force")[:, np.newaxis]])
    dq = np.diff(X @ w.conj())[110:300]
    ratio = dq[1:] / dq[:-1]
    np.testing.assert_allclose(ratio, lam, rtol=1e-6)


def test_zn_growth_and_period_just_above_ku_seen_in_the_raw_signal(unlimited, zn):
    kp = 1.02 * zn.ku
    lam, _ = critical_mode(unlimited, zn, kp)
    res = simulate(unlimited, Kick(), p_controller(unlimited, kp), duration_s=0.6, rate_hz=RATE)
    # second difference: keeps the ~170 Hz critical mode, suppresses the 1 and 10 Hz modes
    v = np.diff(res.output("body.z.vel")[150:], 2)
    period = int(round(zn.tu_s * RATE))
    peaks = np.array([np.abs(v[i:i + period]).max() for i in range(0, v.size - period, period)])
    growth_per_sample = np.polyfit(np.arange(peaks.size) * period, np.log(peaks), 1)[0]
    assert growth_per_sample == pytest.approx(math.log(abs(lam)), rel=0.02)
    crossings = np.nonzero(np.diff(np.sign(v)) != 0)[0]
    assert 2 * np.mean(np.diff(crossings)) / RATE == pytest.approx(2 * math.pi / abs(np.angle(lam)) / RATE, rel=0.02)
    assert 2 * math.pi / abs(np.angle(lam)) / RATE == pytest.approx(zn.tu_s, rel=0.02)


def test_zn_table_is_the_classic_one(zn):
    ku, tu = zn.ku, zn.tu_s
    assert zn.table["P"].p == pytest.approx(0.5 * ku)
    assert (zn.table["PI"].p, zn.table["PI"].i) == pytest.approx((0.45 * ku, 0.45 * ku * 1.2 / tu))
    assert (zn.table["PID"].p, zn.table["PID"].i, zn.table["PID"].d) == \
        pytest.approx((0.6 * ku, 0.6 * ku * 2 / tu, 0.6 * ku * tu / 8))


def test_zn_says_when_there_is_no_finite_ultimate_gain():
    # a 100 Hz loop with P-only on the seat's velocity but a range that stops far too low
    model = load_model("quarter_car_2dof")
    base = build_controller(P_ONLY, model, RATE, check_stability=False)
    res = ziegler_nichols(model, base, k_range=(1e-3, 1e2))
    assert res.ku is None and "no finite ultimate gain" in res.note


def iso_c_road(seed):
    data, path = cfg.load("roads", "iso8608_C")
    data = dict(data, fade_in_m=20.0)   # as the tuner: no kick from the random initial elevation
    return build_road(data, source=str(path), seed=seed)


def aw(x):
    a = weight(x, RATE, "Wk")
    return float(np.sqrt(np.mean(a * a)))


def assert_never_clamped(model, controller, batch):
    """No force of ``batch`` (simulate_batch: the linear loop, which never clamps) exceeds its
    actuator's force limit or changes faster than its rate limit, from 0 at the start: the engine's
    actuator stage, which clamps a command beyond either, would have passed every command through
    (limited_samples 0), so the batch is the engine's run."""
    for a in model.actuators:
        if a.name not in controller.actuator_names:
            continue
        f = batch.output(f"actuator.{a.name}.force")
        assert np.abs(f).max() <= a.force_limit_n, a.name
        steps = np.abs(np.diff(f, axis=1, prepend=0.0)).max()
        assert steps <= a.rate_limit_n_s / RATE, (a.name, steps)


@pytest.mark.parametrize("model_name", ["quarter_car", "half_car"])
def test_shipped_tuned_pid_beats_passive_on_iso_c_within_its_limits(model_name):
    # The realisations run at once through the linear loop (simulate_batch, realisation i is the
    # road of seed i); the first is run again through the engine, which must agree and clamp nothing
    model = load_model(model_name)
    tuned = load_controller("pid_tuned", model, RATE)
    limits = Limits()
    force_limit = min(a.force_limit_n for a in model.actuators if a.name in tuned.actuator_names)
    susp = [f"{l.name}.deflection" for l in model.links if l.kind == "suspension"]
    tyres = [f"{l.name}.load_ratio" for l in model.links if l.kind == "tyre"]
    seeds = [0, 1, 2, 3]                # the realisations it was tuned on (its limits are active there)

    def batch(controller, first, n):
        return simulate_batch(model, iso_c_road(first), n, seed=first, duration_s=10.0, rate_hz=RATE,
                              controller=controller)

    passive = batch(None, seeds[0], len(seeds))
    runs = batch(tuned, seeds[0], len(seeds))
    assert runs.seeds == seeds
    assert_never_clamped(model, tuned, runs)
    engine = simulate(model, iso_c_road(seeds[0]), load_controller("pid_tuned", model, RATE), duration_s=10.0,
                      rate_hz=RATE)
    assert engine.meta["limited_samples"] == 0
    for name in ["head.z.acc", *susp, *tyres]:
        scale = np.abs(engine.output(name)).max()
        np.testing.assert_allclose(runs.output(name)[0], engine.output(name), rtol=0, atol=1e-9 * scale)

    def ms(result, name):  # mean square over the realisations
        return float(np.mean(result.output(name) ** 2))

    ms_p = np.mean([aw(x) ** 2 for x in passive.output("head.z.acc")])
    ms_t = np.mean([aw(x) ** 2 for x in runs.output("head.z.acc")])
    for n in susp:
        assert np.abs(runs.output(n)).max() <= limits.travel_peak_m
    for a in tuned.actuator_names:
        assert np.abs(runs.output(f"actuator.{a}.force")).max() <= force_limit
    assert math.sqrt(ms_t) < 0.75 * math.sqrt(ms_p)
    assert max(math.sqrt(ms(runs, n)) for n in susp) <= limits.travel_rms_m
    assert max(math.sqrt(ms(runs, n)) for n in tyres) <= limits.tyre_load_rms * (1 + 1e-6)
    # and on a realisation it never saw, it still beats passive
    fresh_p, fresh_t = batch(None, 17, 1), batch(tuned, 17, 1)
    assert_never_clamped(model, tuned, fresh_t)
    assert aw(fresh_t.output("head.z.acc")[0]) < aw(fresh_p.output("head.z.acc")[0])


def small_scenario(model, **kw):
    return make_scenario(model, n_realisations=2, duration_s=3.0, rate_hz=500.0, **kw)


def test_batched_linear_evaluation_equals_engine(tmp_path):
    model = load_model("half_car")
    sc = small_scenario(model)
    for name in ("pid_seed", "skyhook", "lqr"):
        ctl = load_controller(name, model, sc.rate_hz)
        lin, eng = evaluate_linear(sc, ctl), evaluate_engine(sc, ctl)
        for key in ("target_aw", "seat_aw", "travel_peak_m", "travel_rms_m", "tyre_load_rms", "force_peak_n"):
            assert getattr(lin, key) == pytest.approx(getattr(eng, key), rel=1e-9)
    unstable = p_controller(load_model("quarter_car"), 2e6)
    with pytest.raises(ConfigError, match="spectral radius"):
        evaluate_linear(small_scenario(load_model("quarter_car")), unstable)


def test_optimiser_improves_on_its_start_and_writes_a_loadable_file(tmp_path):
    model = load_model("quarter_car")
    sc = small_scenario(model, seed=5)
    base = load_controller("pid_seed", model, sc.rate_hz)
    res = optimise_pid(sc, base, max_evaluations=60, verify=True)
    start = evaluate_linear(sc, base)
    assert res.best.target_aw < start.target_aw and res.feasible
    assert res.engine.target_aw == pytest.approx(res.best.target_aw, rel=1e-9)
    path = tmp_path / "tuned.yaml"
    write_controller_block(path, "quarter_car", pid_yaml_block("quarter_car", res.controller, ["a comment"]),
                           name="t", description="d")
    write_controller_block(path, "half_car", pid_yaml_block("half_car", load_controller("pid_seed", load_model("half_car"),
                                                                                        500.0), ["other"]),
                           name="t", description="d")
    again = load_controller(str(path), model, sc.rate_hz)
    for a, b in zip(again.loops, res.controller.loops):
        assert a.gains == b.gains and dict(a.terms) == dict(b.terms)
    # rewriting one family keeps the other
    write_controller_block(path, "quarter_car", pid_yaml_block("quarter_car", base, ["rewritten"]), name="t",
                           description="d")
    assert load_controller(str(path), model, 500.0).loops[0].gains == base.loops[0].gains
    assert load_controller(str(path), load_model("half_car"), 500.0).loops[0].gains.p == 152.32


def test_passive_optimiser_uses_model_overrides():
    model = load_model("quarter_car")
    sc = small_scenario(model)
    res = optimise_passive(sc, "quarter_car", parameters={"links.seat.damping_n_s_m": (200.0, 4000.0)},
                           max_evaluations=25, verify=False)
    assert set(res.parameters) == {"links.seat.damping_n_s_m"}
    assert 200.0 <= res.parameters["links.seat.damping_n_s_m"] <= 4000.0
    assert res.best.target_aw <= res.passive.target_aw


def test_cli_subcommands_have_help_and_zn_runs(capsys):
    parser = argparse.ArgumentParser(prog="ride-sim")
    sub = parser.add_subparsers(dest="command")
    add_tune_commands(sub)
    for cmd in ("zn", "optimise", "passive"):
        with pytest.raises(SystemExit) as info:
            parser.parse_args(["tune", cmd, "--help"])
        assert info.value.code == 0
        assert "--model" in capsys.readouterr().out
    args = parser.parse_args(["tune", "zn", "--model", "quarter_car_2dof", "--rate", "500"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "Ku =" in out and "Tu =" in out and "PID" in out


def test_held_out_check_is_per_realisation_and_says_by_how_much_a_limit_fails():
    """Each held-out figure equals a plain engine run on that seed; the verdict follows the limit."""
    from ride_controller.optimise import held_out_check

    model = load_model("quarter_car")
    ctl = load_controller("pid_tuned", model, 1000.0)
    limits = Limits(tyre_load_rms=0.30)
    sc = make_scenario(model, n_realisations=2, seed=9, duration_s=4.0, limits=limits)
    check = held_out_check(sc, ctl)
    data, _ = cfg.load("roads", "iso8608_C")
    for i, seed in enumerate((9, 10)):
        road = build_road({**data, "seed": seed, "fade_in_m": 20.0})
        res = simulate(model, road, ctl, duration_s=4.0, rate_hz=1000.0)
        ratio = res.output("tyre.load_ratio")
        assert check.per_realisation[i].tyre_load_rms == pytest.approx(np.sqrt(np.mean(ratio ** 2)), rel=1e-9)
    worst = max(f.tyre_load_rms for f in check.per_realisation)
    assert check.excess()["tyre_load_rms"] == pytest.approx(worst / 0.30 - 1.0, rel=1e-12)
    assert check.met == (worst <= 0.30)
    text = "\n".join(check.lines())
    assert ("NOT met, worst" in text) == (worst > 0.30)
