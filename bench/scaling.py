"""6. Scaling: steps/s and offline time against model size and against the loop rate.

Models quarter_car_2dof (2 DOF), quarter_car (7), half_car (9), full_car (12), all under
skyhook (the one linear controller every model has), on iso8608_C. Per model at 1 kHz: the
offline fast path (closed loop built and simulated, every output, 10 s), the per-step engine
(``engine.simulate``) and the co-simulation in lockstep (``cosim.run``, every topic recorded).
Per rate (quarter_car, 500 Hz to 5 kHz): the same three. Each fast-path result is checked against
the per-step engine (1e-9, test suite's scale rule); each co-simulation run for completeness.
The exponents are least-squares slopes of log(time) on log(size).
"""

from __future__ import annotations

import numpy as np

from .common import Figure, check_close, fmt_rate, fmt_time, load_note, timeit
from .lockstep import check_outcome, config, run_cosim

MODELS = ("quarter_car_2dof", "quarter_car", "half_car", "full_car")
RATES = (500.0, 1000.0, 2000.0, 5000.0)
CONTROLLER = "skyhook"


def offline_case(model_name: str, rate: float, duration: float, per_step_duration: float, reps: int):
    from ride_controller import load_controller
    from ride_road import load_road
    from ride_sim import engine, lti
    from ride_sim.model import load_model

    model = load_model(model_name)
    road = load_road("iso8608_C", seed=1)
    ctl = load_controller(CONTROLLER, model, rate)
    t = engine.time_vector(duration, rate)
    u = engine.road_inputs(model, road, t)
    ss = engine.linear_controller_ss(ctl, rate)
    sens, act = engine.sensor_columns(model, ctl), engine.actuator_columns(model, ctl)

    def fast():
        return lti.closed_loop(model, rate, controller_ss=ss, sensor_cols=sens, actuator_cols=act).simulate(u)

    fast_min, _, y = timeit(fast, reps)
    n_ps = int(round(per_step_duration * rate))

    def per_step():
        ctl.reset()
        return engine.simulate(model, road, ctl, duration_s=duration, rate_hz=rate)

    ps_min, _, ref = timeit(per_step, 1)
    err = check_close(model, f"{model_name} at {rate:g} Hz: fast path vs per-step", y, ref.outputs)
    states = lti.closed_loop(model, rate, controller_ss=ss, sensor_cols=sens, actuator_cols=act).A.shape[0]
    return {"fast_s": fast_min, "per_step_steps_s": t.size / ps_min, "n": t.size, "states": states,
            "outputs": len(model.output_names), "err": err, "n_ps": n_ps}


def cosim_case(ctx, model_name: str, rate: float, steps: int):
    cfg = config(steps / rate, model=model_name, controller=CONTROLLER, rate_hz=rate)

    def one():
        outcome, wall = run_cosim(cfg, ctx.work / f"scale_{model_name}_{int(rate)}")
        check_outcome(outcome, cfg)
        return float(outcome.plant["steps_per_s"])

    return ctx.measure(f"cosim {model_name} {rate:g} Hz", one, retries=1)


def slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def run(ctx) -> list[Figure]:
    quick = ctx.quick
    sec = "6 scaling"
    duration = 2.0 if quick else 10.0
    steps = 1000 if quick else 3000
    reps = 3 if quick else 7
    figs = []
    by_model = {}
    for name in MODELS:
        res, probe, att = ctx.measure(f"offline {name}", lambda name=name: offline_case(name, 1000.0, duration, duration, reps))
        rate, probe_c, att_c = cosim_case(ctx, name, 1000.0, steps)
        by_model[name] = (res, probe, att, rate, probe_c, att_c)
    by_rate = {}
    for rate in RATES:
        if rate == 1000.0:
            res, probe, att, c_rate, probe_c, att_c = by_model["quarter_car"]
        else:
            res, probe, att = ctx.measure(f"offline quarter_car {rate:g} Hz",
                                          lambda rate=rate: offline_case("quarter_car", rate, duration, duration, reps))
            c_rate, probe_c, att_c = cosim_case(ctx, "quarter_car", rate, steps)
        by_rate[rate] = (res, probe, att, c_rate, probe_c, att_c)

    for name, (res, probe, att, c_rate, probe_c, att_c) in by_model.items():
        figs.append(Figure(
            sec, f"{name} + {CONTROLLER} at 1 kHz ({res['states']} closed-loop states, {res['outputs']} outputs)",
            f"offline fast path {fmt_time(res['fast_s'])} for {duration:g} s; cosim {fmt_rate(c_rate)}",
            f"per-step engine {fmt_rate(res['per_step_steps_s'])}", "", None,
            f"offline: {load_note(probe, att)}; cosim: {load_note(probe_c, att_c)}",
            f"fast path = per-step to {res['err']:.1e}"))
    for rate, (res, probe, att, c_rate, probe_c, att_c) in by_rate.items():
        figs.append(Figure(
            sec, f"quarter_car + {CONTROLLER} at {rate:g} Hz ({res['n']:,} samples in {duration:g} s)",
            f"offline fast path {fmt_time(res['fast_s'])}; cosim {fmt_rate(c_rate)}",
            f"per-step engine {fmt_rate(res['per_step_steps_s'])}", "", None,
            f"offline: {load_note(probe, att)}; cosim: {load_note(probe_c, att_c)}",
            f"fast path = per-step to {res['err']:.1e}"))

    states = [by_model[m][0]["states"] for m in MODELS]
    outputs = [by_model[m][0]["outputs"] for m in MODELS]
    fast_m = [by_model[m][0]["fast_s"] for m in MODELS]
    ps_m = [by_model[m][0]["per_step_steps_s"] for m in MODELS]
    co_m = [by_model[m][3] for m in MODELS]
    ns = [by_rate[r][0]["n"] for r in RATES]
    fast_r = [by_rate[r][0]["fast_s"] for r in RATES]
    ps_r = [by_rate[r][0]["per_step_steps_s"] for r in RATES]
    co_r = [by_rate[r][3] for r in RATES]
    work = [s * (s + o) for s, o in zip(states, outputs)]
    text = [
        "Observed complexity (log-log least-squares slopes over the rows above):", "",
        f"- offline fast path against samples N (rate): time ~ N^{slope(ns, fast_r):.2f}, i.e. linear in the "
        f"number of samples (one first-order recursion per mode and one product per output, per sample);",
        f"- offline fast path against model size: time ~ n^{slope(states, fast_m):.2f} in closed-loop states n "
        f"({states[0]}..{states[-1]}); against n (n + outputs), the modal work per sample, "
        f"~ ^{slope(work, fast_m):.2f}: small models are dominated by the fixed cost per mode "
        f"(an lfilter call), large ones by the output product;",
        f"- per-step engine: {ps_m[0]:,.0f} steps/s ({MODELS[0]}) to {ps_m[-1]:,.0f} ({MODELS[-1]}), "
        f"slope {slope(states, ps_m):.2f} in n: a constant Python cost per step (Plant.step, "
        f"Controller.update) dominates the matrix-vector products; independent of the rate "
        f"({min(ps_r):,.0f}-{max(ps_r):,.0f} steps/s from 500 Hz to 5 kHz), so time ~ N;",
        f"- co-simulation: {co_m[0]:,.0f} steps/s ({MODELS[0]}) to {co_m[-1]:,.0f} ({MODELS[-1]}) and "
        f"{min(co_r):,.0f}-{max(co_r):,.0f} steps/s from 500 Hz to 5 kHz: the cost is per message, "
        "not per state or per unit of simulated time, so wall time ~ N steps; a larger model costs only "
        "through longer messages (more names and values on the outputs and state topics).",
    ]
    ctx.artifacts["scaling:text"] = "\n".join(text)
    return figs
