"""6. Scaling: steps/s and offline time against model size and against the loop rate.

Models quarter_car_2dof (2 DOF), quarter_car (7), half_car (9), full_car (12), all under
skyhook (the one linear controller every model has), on iso8608_C. Per model at 1 kHz: the
offline fast path (closed loop built and simulated, every output, 10 s), the per-step engine
(``engine.simulate``) and the co-simulation in lockstep (``cosim.run``, every topic recorded).
Per rate (quarter_car, 500 Hz to 5 kHz): the same three. Each fast-path result is checked against
the per-step engine (1e-9, test suite's scale rule); each co-simulation run for completeness.
The exponents are least-squares slopes of log(time) on log(size). The offline cases run in a
fresh process with single-threaded BLAS (see ``offline_child``).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from .common import Figure, check_close, fmt_rate, fmt_time, load_note, python, run_json, single_blas_env, timeit
from .lockstep import check_outcome, config, run_cosim

MODELS = ("quarter_car_2dof", "quarter_car", "half_car", "full_car")
RATES = (500.0, 1000.0, 2000.0, 5000.0)
CONTROLLER = "skyhook"


def offline_case(model_name: str, rate: float, duration: float, per_step_duration: float, reps: int):
    from ride_controller import load_controller
    from ride_road import load_road
    from ride_sim.core import engine, lti
    from ride_sim.core.model import load_model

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
    return {"fast_s": fast_min, "per_step_steps_s": t.size / ps_min, "n": int(t.size), "states": int(states),
            "outputs": len(model.output_names), "err": err, "n_ps": n_ps}


def offline_all(duration: float, reps: int) -> dict:
    """Every offline case, in this process (see :func:`offline_child`)."""
    out = {"models": {}, "rates": {}}
    for name in MODELS:
        out["models"][name] = offline_case(name, 1000.0, duration, duration, reps)
    for rate in RATES:
        out["rates"][str(rate)] = (out["models"]["quarter_car"] if rate == 1000.0
                                   else offline_case("quarter_car", rate, duration, duration, reps))
    return out


def offline_child(duration: float, reps: int) -> dict:
    """The offline cases in a fresh process with single-threaded BLAS: OpenBLAS's worker thread,
    woken and spinning around the calls, made the same case vary 3x from call to call here, which
    hides the complexity (section 1 measures both ways)."""
    return run_json([python(), "-m", "bench.scaling", "--offline", str(duration), str(reps)], timeout_s=900,
                    env=single_blas_env())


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
    offline, probe, att = ctx.measure("offline cases (single-threaded BLAS)", lambda: offline_child(duration, reps))
    by_model = {}
    for name in MODELS:
        rate, probe_c, att_c = cosim_case(ctx, name, 1000.0, steps)
        by_model[name] = (offline["models"][name], probe, att, rate, probe_c, att_c)
    by_rate = {}
    for rate in RATES:
        if rate == 1000.0:
            res, probe_r, att_r, c_rate, probe_c, att_c = by_model["quarter_car"]
        else:
            c_rate, probe_c, att_c = cosim_case(ctx, "quarter_car", rate, steps)
        by_rate[rate] = (offline["rates"][str(rate)], probe, att, c_rate, probe_c, att_c)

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
    a_n = slope(ns, fast_r)
    a_s = slope(states, fast_m)
    a_w = slope(work, fast_m)
    per_sample = [f / n for f, n in zip(fast_r, ns)]

    def reading(a: float) -> str:
        if 0.85 <= a <= 1.15:
            return "about linear"
        return "sub-linear over this range (fixed costs still weigh)" if a < 0.85 else "super-linear over this range"

    text = [
        "Observed complexity (log-log least-squares slopes over the rows above; the offline cases in a "
        "process with single-threaded BLAS, see offline_child):", "",
        f"- offline fast path against the number of samples N (quarter_car, 500 Hz to 5 kHz for 10 s): time ~ "
        f"N^{a_n:.2f}, {reading(a_n)}; {1e6 * per_sample[0]:.2f} us per sample at 500 Hz, "
        f"{1e6 * per_sample[-1]:.2f} us at 5 kHz. The work is one first-order recursion per mode from block to "
        "block (N / L steps, L = 4 samples per block) and one product of each block's features (n modal states "
        "and L inputs per input channel) by the block's L x outputs weights, so O(N (n / L + (n + L m) outputs)); "
        "the fixed part (exact discretisation, diagonalisation, the weights) is O(n^3 + L n outputs);",
        f"- offline fast path against model size at 1 kHz: time ~ n^{a_s:.2f} in closed-loop states n "
        f"({states[0]}..{states[-1]}), ~ (n (n + outputs))^{a_w:.2f} in the per-sample modal work;",
        f"- per-step engine: {ps_m[0]:,.0f} steps/s ({MODELS[0]}) to {ps_m[-1]:,.0f} ({MODELS[-1]}), slope "
        f"{slope(states, ps_m):.2f} in n: the Python cost per step (Plant.step, Controller.update) dominates the "
        f"matrix-vector products, and it does not depend on the rate ({min(ps_r):,.0f}-{max(ps_r):,.0f} steps/s "
        "from 500 Hz to 5 kHz), so time ~ N steps;",
        f"- co-simulation: {co_m[0]:,.0f} steps/s ({MODELS[0]}) to {co_m[-1]:,.0f} ({MODELS[-1]}), "
        f"{min(co_r):,.0f}-{max(co_r):,.0f} steps/s from 500 Hz to 5 kHz: the cost is per message, not per "
        "state or per unit of simulated time, so wall time ~ N steps whatever the model and the rate (a larger "
        "model only makes the messages longer).",
    ]
    ctx.artifacts["scaling:text"] = "\n".join(text)
    return figs


if __name__ == "__main__":  # python -m bench.scaling --offline DURATION REPS (see offline_child)
    if len(sys.argv) == 4 and sys.argv[1] == "--offline":
        print(json.dumps(offline_all(float(sys.argv[2]), int(sys.argv[3]))))
    else:
        sys.exit("usage: python -m bench.scaling --offline DURATION REPS")
