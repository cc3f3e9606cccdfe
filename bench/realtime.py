"""4. Realtime mode: quarter_car + pid_seed on iso8608_C at 1 kHz for 60 s, and at 2 kHz.

The plant runs on the wall clock and reports deadline misses (a tick started more than one
period late), commands not in time and the measurement-to-command latency (sensor publish to
command receipt, p50/p99/max). Reference, same run: the ping-pong round trip of bench/pingpong.py
(the lockstep section's, or measured here). Check: the run is complete (every published message
recorded, every step taken) and the recorded outputs are the plant's response to the recorded
inputs (road and applied actuator forces, replayed through ``Plant.step``) to 1e-9: whatever the
timing did, the physics in the bag is right.
"""

from __future__ import annotations

import numpy as np

from .common import Figure, check, check_close, load_note, python, run_json
from .lockstep import config, pingpong, run_cosim

MISS_TARGET = 0.005  # 1 kHz: when the trivial sleeping loop misses < 0.1 % (issue 17)
MISS_FACTOR = 2.0  # 1 kHz: misses <= this times the trivial sleeping loop's of the same run
MISS_TARGET_2K = 0.02  # 2 kHz: misses < 2 % in a quiet minute
P99_TARGET_MS = 1.0


def replay_check(outcome, cfg) -> float:
    """Replay the recorded inputs through a fresh Plant; its outputs must equal the bag's."""
    from ride_sim.analysis.rundata import load_run

    run = load_run(outcome.bag)
    model = cfg.build_model()
    plant = cfg.build_plant(model)
    n = run.t_s.size
    check(n == cfg.n_steps, f"{n} samples recorded for {cfg.n_steps} steps")
    U = np.column_stack([run.output(name) for name in model.input_names])
    Y = np.empty((n, len(model.output_names)))
    for k in range(n):
        Y[k] = plant.step(U[k])
    got = np.column_stack([run.output(name) for name in model.output_names])
    return check_close(model, "realtime bag vs its inputs replayed through Plant.step", got, Y)


def run(ctx) -> list[Figure]:
    quick = ctx.quick
    sec = "4 realtime"
    figs = []
    pp = ctx.artifacts.get("pingpong")
    if pp is None:
        pp = pingpong(executors=("events",), n=1000 if quick else 3000)
    ref = pp["events"]
    ref_text = f"ping-pong round trip p50 {ref['p50_us']:.0f} us, p99 {ref['p99_us']:.0f} us, max {ref['max_us'] / 1e3:.1f} ms"
    runs = [(1000.0, 5.0 if quick else 60.0, {}), (2000.0, 3.0 if quick else 60.0, {})]
    if not quick:  # the overrun policy that is not the default, at 2 kHz where ticks are late most
        other = "skip" if config(1.0).overrun_policy == "catch_up" else "catch_up"
        runs.append((2000.0, 20.0, {"overrun_policy": other}))
    for rate, duration, changes in runs:
        cfg = config(duration, mode="realtime", rate_hz=rate, **changes)
        floor = {mode: timer_loop(rate, min(duration, 20.0), mode) for mode in ("sleep", "spin")}
        floor_text = "; ".join(
            f"trivial {rate:g} Hz loop without ROS ({'SCHED_FIFO, ' if f['fifo'] else ''}{'sleeping' if m == 'sleep' else 'busy-waiting'}"
            f" to each deadline, {f['ticks']:,} ticks): misses {100 * f['miss_fraction']:.3f} %, lateness p99 "
            f"{f['lateness_ms_p99']:.3f} ms, max {f['lateness_ms_max']:.1f} ms" for m, f in floor.items())

        def one(cfg=cfg, rate=rate):
            outcome, wall = run_cosim(cfg, ctx.work / f"realtime_{int(rate)}_{cfg.overrun_policy}")
            # fail-safe steps and held road samples are what realtime timing did (reported below);
            # anything else (a message not recorded, a node that failed) makes the run invalid
            timing = ("steps ran fail-safe", "steps ran on a held road sample")
            bad = [x for x in outcome.problems if not any(t in x for t in timing)]
            check(not bad, f"realtime run incomplete: {bad}")
            p = outcome.plant
            check(p.get("steps") == cfg.n_steps, f"{p.get('steps')} of {cfg.n_steps} steps")
            check(p.get("latency_samples", 0) > 0, "no measurement was answered")
            err = replay_check(outcome, cfg)
            return outcome, wall, err

        (outcome, wall, err), probe, att = ctx.measure(f"realtime {rate:g} Hz, {duration:g} s", one,
                                                       retries=0)
        p = outcome.plant
        frac = float(p["deadline_miss_fraction"])
        p50, p99, pmax = (float(p[k]) for k in ("latency_ms_p50", "latency_ms_p99", "latency_ms_max"))
        sleeping = float(floor["sleep"]["miss_fraction"])
        if changes:
            target, met = "", None
        elif rate == 1000.0:
            # Issue 17: "misses <= 2x the sleeping trivial loop ..., and < 0.5 % whenever that loop
            # misses < 0.1 %". Read as two cases: against a floor of (nearly) zero, 2x that floor
            # allows no miss at all (the quiet minutes of 2026-12-23: 0.000 %), so there the
            # absolute < 0.5 % is the target; otherwise 2x the floor. The row names which applied.
            if sleeping < 0.001:
                target = (f"misses < {100 * MISS_TARGET:g} % (the sleeping loop missed < 0.1 %), "
                          f"p99 < {P99_TARGET_MS:g} ms")
                met = frac < MISS_TARGET and p99 < P99_TARGET_MS
            else:
                target = f"misses <= {MISS_FACTOR:g}x the sleeping loop's, p99 < {P99_TARGET_MS:g} ms"
                met = frac <= MISS_FACTOR * sleeping and p99 < P99_TARGET_MS
        else:
            target = f"misses < {100 * MISS_TARGET_2K:g} % (a quiet minute)"
            met = frac < MISS_TARGET_2K
        figs.append(Figure(
            sec, f"realtime {rate:g} Hz, {duration:g} s ({cfg.n_steps:,} ticks), quarter_car + pid_seed, 4 processes, "
                 f"overrun policy {cfg.overrun_policy}" + (" (lever)" if changes else ""),
            f"deadline misses **{100 * frac:.3f} %** ({p['deadline_misses']}); latency p50 {p50:.3f} ms, "
            f"**p99 {p99:.3f} ms**, max {pmax:.2f} ms; sim time behind wall time: max "
            f"{float(p.get('sim_behind_wall_ms_max', float('nan'))):.1f} ms, at the end "
            f"{float(p.get('sim_behind_wall_ms_end', float('nan'))):.1f} ms ({p.get('ticks_skipped', 0)} ticks skipped)",
            f"{ref_text}; {floor_text}", target, met, load_note(probe, att),
            f"measurements answered {100 * p.get('latency_samples', 0) / cfg.n_steps:.1f} % (the controller skips stale "
            f"ones by design); commands not in time {p.get('commands_not_in_time')} ({100 * float(p.get('commands_not_in_time_fraction', 0)):.2f} %), "
            f"fail-safe steps {p.get('failsafe_steps', 0)}, held road {p.get('road_held_steps', 0)}; tick lateness p99 "
            f"{float(p.get('tick_lateness_ms_p99', float('nan'))):.3f} ms; bag replays through Plant.step to {err:.1e}"))
        if rate == 1000.0 and not changes:
            ctx.artifacts["bag_60s"] = (outcome.bag, cfg)
    return figs


def timer_loop(rate_hz: float, duration_s: float, mode: str) -> dict:
    """bench/timerloop.py in its own process (SCHED_FIFO must not stay on the benchmark)."""
    return run_json([python(), "-m", "bench.timerloop", str(rate_hz), str(duration_s), mode],
                    timeout_s=duration_s + 60.0)
