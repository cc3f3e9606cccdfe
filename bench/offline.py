"""1. Offline engine: 10 s at 1 kHz of quarter_car, passive and under pid_seed.

Same system, same input for every simulator: the ISO 8608 class C road (seed 1) sampled once at
t_k = k / 1 kHz, z and dz/dt of the wheel's contact; every one of the 49 outputs is compared.

Passive: the fast path ``lti.closed_loop(model, rate).simulate(u)`` (exact ZOH discretisation,
diagonalised, one first-order recursion per mode), timed from the model to all outputs, against
``scipy.signal.lsim`` on the continuous (A, B, C, D) with ``interp=False``, which is scipy's
zero-order hold (the default ``interp=True`` is a first-order hold, another system), and
against python-control's ``forced_response`` of ``c2d(ss, dt, 'zoh')`` (its continuous-time path
also interpolates the input linearly, so the discretised system is what matches).

pid_seed: lsim cannot hold a discrete controller, so the references are discrete systems:
scipy's ``dlsim`` on the closed loop's (A, B, C, D) from ``lti.closed_loop`` (same matrices,
another simulator), and python-control's ``forced_response`` on a loop built independently with
``control.interconnect`` from the plant ``c2d(ss(A, B, C, D), dt, 'zoh')`` with every input, the
controller's (Ac, Bc, Cc, Dc) from ``PIDController.linear_state_space(dt)`` and a one-sample
delay z^-1 from command to actuator force, connected by signal name. The per-step
``engine.simulate`` (Plant.step + PIDController.update, the calls the nodes make) is checked too.

Equality: every output within 1e-9 of each reference on its own scale, link deflections on the
scale of their ends' motion: the rule of ride_sim/core/comparison.py, which the tests use too.
Timings are the minimum over interleaved repetitions (fast, lsim, control, fast, ...).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from .common import Figure, check, check_close, fmt_rate, fmt_time, load_note, python, race, run_json, single_blas_env, timeit

RATE = 1000.0
DURATION = 10.0
SPEEDUP_TARGET = 20.0


def _setup(duration: float):
    from ride_road import load_road
    from ride_sim.core import engine
    from ride_sim.core.model import load_model

    model = load_model("quarter_car")
    road = load_road("iso8608_C", seed=1)
    t = engine.time_vector(duration, RATE)
    u = engine.road_inputs(model, road, t)
    return model, road, t, u


def _sanitise(names):
    return [n.replace(".", "_") for n in names]


def control_closed_loop(model, controller, rate_hz: float):
    """The PID closed loop built by python-control from the plant, the controller and a delay."""
    import control as ct

    dt = 1.0 / rate_hz
    A, B, C, D = model.state_space()
    # distinct names for inputs and outputs: the plant also outputs the actuator forces
    ins = ["in_" + n for n in _sanitise(model.input_names)]
    outs = ["out_" + n for n in _sanitise(model.output_names)]
    plant = ct.c2d(ct.ss(A, B, C, D, inputs=ins, outputs=outs, name="plant"), dt, method="zoh")
    plant = ct.ss(plant.A, plant.B, plant.C, plant.D, dt, inputs=ins, outputs=outs, name="plant_d")
    Ac, Bc, Cc, Dc = controller.linear_state_space(dt)
    sensors = ["out_" + n for n in _sanitise(controller.sensor_names)]
    commands = [f"command_{a}" for a in controller.actuator_names]
    pid = ct.ss(Ac, Bc, Cc, Dc, dt, inputs=sensors, outputs=commands, name="pid")
    na = len(commands)
    forces = ["in_" + n for n in _sanitise([f"actuator.{a}.force" for a in controller.actuator_names])]
    delay = ct.ss(np.zeros((na, na)), np.eye(na), np.eye(na), np.zeros((na, na)), dt,
                  inputs=commands, outputs=forces, name="delay")
    road = [n for n in ins if n.startswith("in_road_")]
    others = [n for n in ins if n not in road and n not in forces]  # e.g. the seat actuator: held at 0
    loop = ct.interconnect([plant, pid, delay], inplist=road + others, outlist=outs, dt=dt)
    return loop, len(others)


def run(ctx) -> list[Figure]:
    import control as ct
    import scipy.signal

    from ride_controller import load_controller
    from ride_sim.core import engine, lti

    quick = ctx.quick
    duration = 2.0 if quick else DURATION
    model, road, t, u = _setup(duration)
    n = t.size
    dt = 1.0 / RATE
    A, B, C, D = model.state_space()
    nc2 = 2 * len(model.contacts)
    Br, Dr = B[:, :nc2], D[:, :nc2]
    reps = 3 if quick else 15
    figures: list[Figure] = []
    sec = "1 offline"
    case = f"quarter_car, iso8608_C, {duration:g} s at 1 kHz ({n} samples, {len(model.output_names)} outputs)"

    # ---- passive --------------------------------------------------------------------------
    def fast_passive():
        return lti.closed_loop(model, RATE).simulate(u)

    def lsim_passive():
        return scipy.signal.lsim((A, Br, C, Dr), u, t, interp=False)[1]

    def control_passive():
        sysd = ct.c2d(ct.ss(A, Br, C, Dr), dt, method="zoh")
        return ct.forced_response(sysd, T=t, U=u.T).outputs.T

    def run_passive():
        return race({"fast": fast_passive, "lsim": lsim_passive, "control": control_passive}, reps)

    res, probe, attempts = ctx.measure("passive: fast path vs lsim vs python-control", run_passive)
    (per_step_min, _, ref), probe_ps, att_ps = ctx.measure(
        "passive per-step", lambda: timeit(lambda: engine.simulate(model, road, duration_s=duration, rate_hz=RATE),
                                           1 if quick else 3))
    y_fast, y_lsim, y_ctl = res["fast"][2], res["lsim"][2], res["control"][2]
    e_lsim = check_close(model, "passive fast path vs scipy lsim (ZOH)", y_fast, y_lsim)
    e_ctl = check_close(model, "passive fast path vs python-control forced_response", y_fast, y_ctl)
    e_step = check_close(model, "passive fast path vs per-step engine.simulate", y_fast, ref.outputs)
    sim_only = lti.closed_loop(model, RATE)
    so_min, _, _ = timeit(lambda: sim_only.simulate(u), reps)
    speed_lsim = res["lsim"][0] / res["fast"][0]
    speed_ctl = res["control"][0] / res["fast"][0]
    figures.append(Figure(
        sec, f"passive {case}: fast LTI path (model to outputs)",
        f"{fmt_time(res['fast'][0])} = **{speed_lsim:.1f}x lsim** (median {fmt_time(res['fast'][1])}); simulate "
        f"alone {fmt_time(so_min)}",
        f"scipy.signal.lsim(interp=False) {fmt_time(res['lsim'][0])}: **{speed_lsim:.1f}x**; "
        f"python-control forced_response(c2d zoh) {fmt_time(res['control'][0])}: {speed_ctl:.1f}x",
        f">= {SPEEDUP_TARGET:g}x lsim, equal to 1e-9", speed_lsim >= SPEEDUP_TARGET, load_note(probe, attempts),
        f"max relative error vs lsim {e_lsim:.1e}, vs python-control {e_ctl:.1e}, vs per-step {e_step:.1e}",
        {"fast_s": res["fast"][0], "lsim_s": res["lsim"][0], "control_s": res["control"][0], "speedup_lsim": speed_lsim}))

    # ---- pid_seed ---------------------------------------------------------------------------
    ctl = load_controller("pid_seed", model, RATE)
    sens, act = engine.sensor_columns(model, ctl), engine.actuator_columns(model, ctl)

    def build_pid():
        return lti.closed_loop(model, RATE, controller_ss=engine.linear_controller_ss(ctl, RATE),
                               sensor_cols=sens, actuator_cols=act, delay_steps=1)

    def fast_pid():
        return build_pid().simulate(u)

    system = build_pid()

    def dlsim_pid():
        return scipy.signal.dlsim((system.A, system.B, system.C, system.D, dt), u, t=t)[1]

    def control_pid():
        loop, n_zero = control_closed_loop(model, ctl, RATE)
        U = np.vstack([u.T, np.zeros((n_zero, n))])
        return ct.forced_response(loop, T=t, U=U).outputs.T

    u_all = np.zeros((n, B.shape[1]))
    u_all[:, :nc2] = u

    def lsim_plant():  # the open-loop plant with every input: what lsim costs on this model's size
        return scipy.signal.lsim((A, B, C, D), u_all, t, interp=False)[1]

    def run_pid():
        return race({"fast": fast_pid, "dlsim": dlsim_pid, "control": control_pid, "lsim": lsim_plant}, reps)

    res, probe, attempts = ctx.measure("pid_seed: fast path vs dlsim vs python-control", run_pid)

    def per_step_pid():
        ctl.reset()
        return engine.simulate(model, road, ctl, duration_s=duration, rate_hz=RATE)

    (per_step_pid_min, _, ref_pid), probe_pp, att_pp = ctx.measure(
        "pid_seed per-step", lambda: timeit(per_step_pid, 1 if quick else 3))
    check(ref_pid.meta["limited_samples"] == 0, "pid_seed reached an actuator limit: the loop is not linear")
    force = ref_pid.output("actuator.suspension.force")
    check(np.abs(force).max() > 1.0, "pid_seed did not act (a passive run in disguise)")
    y_fast = res["fast"][2]
    e_dlsim = check_close(model, "pid fast path vs scipy dlsim (closed-loop matrices)", y_fast, res["dlsim"][2])
    e_ctl = check_close(model, "pid fast path vs python-control interconnect + forced_response", y_fast, res["control"][2])
    e_step = check_close(model, "pid fast path vs per-step engine.simulate", y_fast, ref_pid.outputs)
    speed_dlsim = res["dlsim"][0] / res["fast"][0]
    speed_lsim = res["lsim"][0] / res["fast"][0]
    figures.append(Figure(
        sec, f"pid_seed {case}: fast LTI path (model + controller to outputs, 17 states)",
        f"{fmt_time(res['fast'][0])} = **{speed_dlsim:.1f}x dlsim** (median {fmt_time(res['fast'][1])})",
        f"scipy.signal.dlsim on the closed loop {fmt_time(res['dlsim'][0])}: **{speed_dlsim:.1f}x**; "
        f"python-control interconnect + forced_response {fmt_time(res['control'][0])}: "
        f"{res['control'][0] / res['fast'][0]:.1f}x; lsim of the open-loop plant {fmt_time(res['lsim'][0])}: {speed_lsim:.1f}x",
        f">= {SPEEDUP_TARGET:g}x, equal to 1e-9", speed_dlsim >= SPEEDUP_TARGET, load_note(probe, attempts),
        f"max relative error vs dlsim {e_dlsim:.1e}, vs python-control's own loop {e_ctl:.1e}, vs per-step {e_step:.1e}",
        {"fast_s": res["fast"][0], "dlsim_s": res["dlsim"][0], "control_s": res["control"][0], "speedup_dlsim": speed_dlsim}))

    # ---- the same with single-threaded BLAS (a fresh process) -------------------------------------
    one, probe_1, att_1 = ctx.measure("single-threaded BLAS", lambda: single_blas_race(duration, reps))
    figures.append(Figure(
        sec, "lever: the same two races in a process with single-threaded BLAS (OPENBLAS_NUM_THREADS=1)",
        f"passive {fmt_time(one['fast'])}, pid_seed {fmt_time(one['fast_pid'])}; warm (each called again and "
        f"again): passive {fmt_time(one['fast_warm'])}, pid_seed {fmt_time(one['fast_pid_warm'])}",
        f"lsim {fmt_time(one['lsim'])}: **{one['lsim'] / one['fast']:.1f}x**; dlsim {fmt_time(one['dlsim'])}: "
        f"**{one['dlsim'] / one['fast_pid']:.1f}x**; warm: lsim {fmt_time(one['lsim_warm'])}: "
        f"**{one['lsim_warm'] / one['fast_warm']:.1f}x**, dlsim {fmt_time(one['dlsim_warm'])}: "
        f"**{one['dlsim_warm'] / one['fast_pid_warm']:.1f}x**", "", None, load_note(probe_1, att_1),
        "whether OpenBLAS's second thread (used for the one large product per call) helps or hurts when "
        "calls come one at a time; equality checked as above"))

    # ---- the vectorised entry point, road generation included ----------------------------------
    def batch_one():
        return engine.simulate_batch(model, road, 1, seed=1, duration_s=duration, rate_hz=RATE, controller=ctl)

    (b_min, _, batch), probe_b, att_b = ctx.measure(
        "simulate_batch(n=1)", lambda: timeit(batch_one, 1 if quick else 3))
    e_b = check_close(model, "simulate_batch(n=1) vs per-step", batch.outputs[0], ref_pid.outputs, tol=1e-9)
    road_min, _, _ = timeit(lambda: road.sample_batch(t, model.contacts, 1, 1), 1 if quick else 3)
    figures.append(Figure(
        sec, "pid_seed, engine.simulate_batch(n=1) end to end (road generation included)",
        f"{fmt_time(b_min)}", f"of which ISO 8608 road sample_batch {fmt_time(road_min)} "
        f"(2000 harmonics x {n} samples)", "", None, load_note(probe_b, att_b),
        f"max relative error vs per-step {e_b:.1e}"))

    # ---- per-step path -------------------------------------------------------------------------
    figures.append(Figure(
        sec, "per-step engine.simulate, passive (Plant.step in a Python loop)",
        fmt_rate(n / per_step_min), f"fast path: {fmt_rate(n / res_fast_passive(figures))}", "", None,
        load_note(probe_ps, att_ps), f"{fmt_time(per_step_min)} for {n} steps"))
    figures.append(Figure(
        sec, "per-step engine.simulate, pid_seed (Plant.step + PIDController.update)",
        fmt_rate(n / per_step_pid_min), f"fast path: {fmt_rate(n / res['fast'][0])}", "", None,
        load_note(probe_pp, att_pp), f"{fmt_time(per_step_pid_min)} for {n} steps"))

    def nonlinear(road_x):
        ctl.reset()
        return engine.simulate(model, road_x, ctl, duration_s=duration, rate_hz=RATE, tyre_lift_off=True, bump_stops=True)

    (nl_min, _, nl), probe_nl, att_nl = ctx.measure("per-step nonlinear", lambda: timeit(lambda: nonlinear(road), 1 if quick else 2))
    _check_nonlinear(model, nl, ref_pid)
    from ride_road import load_road

    rough = load_road("iso8608_E", seed=1)
    rough_min, _, rough_run = timeit(lambda: nonlinear(rough), 1)
    ctl.reset()
    rough_lin = engine.simulate(model, rough, ctl, duration_s=duration, rate_hz=RATE)
    _check_nonlinear(model, rough_run, rough_lin)
    figures.append(Figure(
        sec, "per-step engine.simulate, pid_seed, tyre_lift_off + bump_stops",
        f"{fmt_rate(n / nl_min)} on iso8608_C ({nl.meta['mode_changes']} mode changes); "
        f"{fmt_rate(n / rough_min)} on iso8608_E ({rough_run.meta['mode_changes']} mode changes)",
        f"linear per-step {fmt_rate(n / per_step_pid_min)}", "", None, load_note(probe_nl, att_nl),
        "checked: bit-identical to the linear run up to the sample where the linear run first violates a "
        "nonlinearity, different from there on, the tyre never pulls (load ratio >= -1)"))
    return figures


def single_blas_race(duration: float, reps: int) -> dict:
    """The passive and pid_seed races again in a fresh process whose BLAS is single-threaded."""
    return run_json([python(), "-m", "bench.offline", "--race", str(duration), str(reps)], timeout_s=600,
                    env=single_blas_env())


def _race_main(duration: float, reps: int) -> dict:
    import scipy.signal

    from ride_controller import load_controller
    from ride_sim.core import engine, lti

    model, _road, t, u = _setup(duration)
    A, B, C, D = model.state_space()
    nc2 = 2 * len(model.contacts)
    ctl = load_controller("pid_seed", model, RATE)
    sens, act = engine.sensor_columns(model, ctl), engine.actuator_columns(model, ctl)

    def fast_pid():
        return lti.closed_loop(model, RATE, controller_ss=engine.linear_controller_ss(ctl, RATE), sensor_cols=sens,
                               actuator_cols=act, delay_steps=1).simulate(u)

    system = lti.closed_loop(model, RATE, controller_ss=engine.linear_controller_ss(ctl, RATE), sensor_cols=sens,
                             actuator_cols=act, delay_steps=1)
    res = race({"fast": lambda: lti.closed_loop(model, RATE).simulate(u),
                "lsim": lambda: scipy.signal.lsim((A, B[:, :nc2], C, D[:, :nc2]), u, t, interp=False)[1],
                "fast_pid": fast_pid,
                "dlsim": lambda: scipy.signal.dlsim((system.A, system.B, system.C, system.D, 1.0 / RATE), u, t=t)[1]},
               reps)
    check_close(model, "single-BLAS fast path vs lsim", res["fast"][2], res["lsim"][2])
    check_close(model, "single-BLAS pid fast path vs dlsim", res["fast_pid"][2], res["dlsim"][2])
    out = {k: v[0] for k, v in res.items()}
    # warm: each called again and again (timeit style), as in a parameter sweep
    for name in ("fast", "lsim", "fast_pid", "dlsim"):
        fn = {"fast": lambda: lti.closed_loop(model, RATE).simulate(u),
              "lsim": lambda: scipy.signal.lsim((A, B[:, :nc2], C, D[:, :nc2]), u, t, interp=False)[1],
              "fast_pid": fast_pid,
              "dlsim": lambda: scipy.signal.dlsim((system.A, system.B, system.C, system.D, 1.0 / RATE), u, t=t)[1]}[name]
        out[f"{name}_warm"] = timeit(fn, max(3, reps // 3) if name in ("lsim", "dlsim") else 3 * reps)[0]
    return out


def res_fast_passive(figures) -> float:
    return figures[0].data["fast_s"]


def _first_event(model, lin) -> int:
    """The first sample at which the *linear* run violates a nonlinearity: a tyre pulling on the
    road (load ratio < -1) or a link beyond its bump-stop clearance."""
    bad = lin.output("tyre.load_ratio") < -1.0 if "tyre.load_ratio" in lin.output_names else np.zeros(lin.t_s.size, bool)
    for link in model.links:
        stop = getattr(link, "bump_stop", None)
        if stop is None:
            continue
        x = lin.output(f"{link.name}.deflection")
        bad |= (x < -stop.compression_clearance_m) | (x > stop.rebound_clearance_m)
    return int(np.argmax(bad)) if bad.any() else lin.t_s.size


def _check_nonlinear(model, nl, lin) -> None:
    """With lift-off and stops on: bit-identical to the linear run until the linear run first
    violates a nonlinearity, different from that sample on, the tyre never pulling."""
    n = nl.outputs.shape[0]
    changes = nl.meta["mode_changes"]
    diff = np.abs(nl.outputs - lin.outputs).max(axis=1)
    first_diff = int(np.argmax(diff > 0)) if np.any(diff > 0) else n
    first_event = _first_event(model, lin)
    check(first_diff == first_event, f"the nonlinear run departs from the linear one at sample {first_diff}, "
                                     f"the linear run first violates a nonlinearity at {first_event}")
    check((changes == 0) == (first_event == n), f"{changes} mode changes, first event at sample {first_event}")
    lr = nl.output("tyre.load_ratio")
    check(lr.min() >= -1.0 - 1e-9, f"the tyre pulled on the road with lift-off on (load ratio {lr.min():.6f})")
    check(np.all(np.isfinite(nl.outputs)), "non-finite output with the nonlinear options")


if __name__ == "__main__":  # python -m bench.offline --race DURATION REPS (see single_blas_race)
    if len(sys.argv) == 4 and sys.argv[1] == "--race":
        print(json.dumps(_race_main(float(sys.argv[2]), int(sys.argv[3]))))
    else:
        sys.exit("usage: python -m bench.offline --race DURATION REPS")
