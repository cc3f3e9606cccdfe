"""3. Co-simulation lockstep throughput: road + plant + controller + recorder as processes.

``cosim.run`` of quarter_car under pid_seed on the ISO 8608 class C road, 10 s at 1 kHz
(10,000 lockstep steps), next to the practical ceiling measured in the same run: the bare
rclpy ping-pong of ``bench/pingpong.py`` (two processes, sensor_msgs/JointState, reliable
KEEP_ALL, the executor of the run) before and after the runs. The levers are measured one by
one, each a full run: the executor (``RunConfig.executor``: events, single) and the Fast DDS
transport (``FASTDDS_BUILTIN_TRANSPORTS``: the default UDPv4 + shared memory, shared memory
only, UDPv4 only). Every run is checked: complete (every published message recorded), no
fail-safe step, no held road sample, and the recorded outputs equal the offline engine's to
1e-9 (test suite's scale rule). With py-spy installed, a separate run is profiled and the
plant node's top frames are listed.
"""

from __future__ import annotations

import collections
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .common import REPO, Figure, check, check_close, fmt_rate, load_note, run_json

TARGET_STEPS = 3000.0
TARGET_FRACTION = 0.60
TRANSPORTS = {"default": None, "shm": "SHM", "udp": "UDPv4"}


def pingpong(executors=("events", "single"), n: int = 5000, msg: str = "joint_state") -> dict[str, dict]:
    cmd = [sys.executable, str(REPO / "bench" / "pingpong.py"), "--msg", msg, "-n", str(n), "--executors", *executors,
           "--json"]
    results = run_json(cmd, timeout_s=300)
    for r in results:
        check(r["lost"] == 0 and r["round_trips"] == n, f"ping-pong lost messages: {r}")
    return {r["executor"]: r for r in results}


def config(duration_s: float, executor: str = "events", **kw):
    from ride_sim.runconfig import RunConfig

    values = dict(model="quarter_car", road="iso8608_C", controller="pid_seed", rate_hz=1000.0,
                  duration_s=duration_s, executor=executor)
    values.update(kw)
    return RunConfig(**values)


class transport_env:
    """Set FASTDDS_BUILTIN_TRANSPORTS for the node processes started inside (None: Fast DDS's default)."""

    def __init__(self, value: str | None):
        self.value = value

    def __enter__(self):
        self.saved = os.environ.get("FASTDDS_BUILTIN_TRANSPORTS")
        if self.value is None:
            os.environ.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
        else:
            os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = self.value
        return self

    def __exit__(self, *exc):
        if self.saved is None:
            os.environ.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
        else:
            os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = self.saved


def run_cosim(cfg, bag: Path, transport: str | None = None):
    from ride_sim import cosim

    if bag.exists():
        shutil.rmtree(bag)
    with transport_env(transport):
        t0 = time.perf_counter()
        outcome = cosim.run(cfg, bag, progress=False, log_dir=bag.parent / f"{bag.name}.logs")
        wall = time.perf_counter() - t0
    return outcome, wall


def check_outcome(outcome, cfg, expected=None, model=None) -> float | None:
    """The run is complete and (lockstep) equals the offline engine; returns the relative error."""
    from ride_sim.analysis.rundata import load_run

    p = outcome.plant
    check(outcome.complete, f"run incomplete: {outcome.problems}")
    check(p.get("steps") == cfg.n_steps, f"{p.get('steps')} of {cfg.n_steps} steps")
    check(p.get("failsafe_steps", 0) == 0, f"{p.get('failsafe_steps')} fail-safe steps")
    check(p.get("road_held_steps", 0) == 0, f"{p.get('road_held_steps')} steps on a held road sample")
    if expected is None:
        return None
    run = load_run(outcome.bag)
    check(not run.problems, f"bag problems: {run.problems}")
    check(run.t_s.size == cfg.n_steps, f"{run.t_s.size} samples in the bag for {cfg.n_steps} steps")
    got = np.column_stack([run.output(n) for n in model.output_names])
    return check_close(model, f"lockstep bag ({cfg.executor}) vs offline engine", got, expected.outputs)


def offline_reference(cfg):
    from ride_sim.engine import simulate

    model = cfg.build_model()
    ref = simulate(model, cfg.build_road(), cfg.build_controller(model), duration_s=cfg.duration_s,
                   rate_hz=cfg.rate_hz, actuator_delay_steps=cfg.actuator_delay_steps)
    return model, ref


# --------------------------------------------------------------------------------------------
# py-spy
# --------------------------------------------------------------------------------------------

def _children_matching(text: str) -> list[int]:
    """PIDs of this process's direct children whose command line contains ``text``."""
    me = os.getpid()
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid != me:
                continue
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
        if text in cmd:
            out.append(int(entry.name))
    return out


def py_spy_path() -> str | None:
    exe = Path(sys.executable).parent / "py-spy"
    return str(exe) if exe.exists() else shutil.which("py-spy")


def profile_plant(ctx, duration_s: float, seconds: float) -> str | None:
    """Profile the plant node of one run with py-spy; the top frames as Markdown."""
    spy = py_spy_path()
    if spy is None:
        return None
    cfg = config(duration_s)
    bag = ctx.work / "lockstep_profiled"
    result: dict = {}

    def target():
        try:
            result["outcome"], _ = run_cosim(cfg, bag)
        except Exception as exc:  # noqa: BLE001 - reported below
            result["error"] = exc

    th = threading.Thread(target=target, daemon=True)
    th.start()
    raw = ctx.work / "plant.pyspy.txt"
    pid = None
    end = time.monotonic() + 60
    while pid is None and time.monotonic() < end and th.is_alive():
        found = _children_matching("ride_sim.ros.plant_node")
        pid = found[0] if found else None
        time.sleep(0.05)
    if pid is None:
        th.join()
        return None
    time.sleep(2.0)  # past start-up and discovery, into the stepping
    proc = subprocess.run([spy, "record", "--pid", str(pid), "--duration", str(int(seconds)), "--rate", "250",
                           "--format", "raw", "--nonblocking", "--output", str(raw)], capture_output=True, text=True)
    th.join()
    if proc.returncode != 0 or not raw.exists():
        return f"py-spy failed: {proc.stderr.strip()[-300:]}"
    return summarise_profile(raw.read_text(), title="plant node")


def summarise_profile(text: str, title: str, top: int = 12) -> str:
    total = 0
    own = collections.Counter()
    inclusive = collections.Counter()
    for line in text.splitlines():
        if not line.strip():
            continue
        stack, _, n = line.rpartition(" ")
        n = int(n)
        total += n
        frames = [f.split(" (")[0] + " (" + f.split(" (")[1].split(":")[0] + ")" if " (" in f else f
                  for f in stack.split(";")]
        own[frames[-1]] += n
        for f in set(frames):
            inclusive[f] += n
    if not total:
        return ""
    rows = [f"py-spy profile of the {title} during a lockstep run ({total} samples; functions, "
            "self time and time including callees):", "", "| function | self | inclusive |", "|---|---|---|"]
    names = [f for f, _ in own.most_common(top)]
    for f, _ in inclusive.most_common(3 * top):
        if f not in names and not f.startswith(("<module>", "_run_", "main ")):
            names.append(f)
        if len(names) >= 2 * top:
            break
    for f in sorted(names, key=lambda f: -inclusive[f])[:2 * top]:
        rows.append(f"| `{f}` | {100 * own[f] / total:.1f} % | {100 * inclusive[f] / total:.1f} % |")
    return "\n".join(rows)


# --------------------------------------------------------------------------------------------

def run(ctx) -> list[Figure]:
    quick = ctx.quick
    duration = 2.0 if quick else 10.0
    n_pp = 1000 if quick else 5000
    sec = "3 lockstep"
    figs: list[Figure] = []

    pp_before, probe_pp, att_pp = ctx.measure("ping-pong (before)", lambda: pingpong(n=n_pp))
    base_cfg = config(duration)
    model, expected = offline_reference(base_cfg)

    runs = {}
    levers = [("events", "default"), ("single", "default"), ("events", "shm"), ("events", "udp")]
    if quick:
        levers = levers[:2]
    for executor, transport in levers:
        cfg = config(duration, executor=executor)
        label = f"{executor}/{transport}"

        def one(cfg=cfg, transport=transport, label=label):
            outcome, wall = run_cosim(cfg, ctx.work / f"lockstep_{label.replace('/', '_')}", TRANSPORTS[transport])
            err = check_outcome(outcome, cfg, expected, model)
            return outcome, wall, err

        (outcome, wall, err), probe, att = ctx.measure(f"cosim lockstep {label}", one, retries=1)
        runs[label] = (outcome, wall, err, probe, att)
        ctx.log(f"      {label}: {outcome.plant.get('steps_per_s')} steps/s")

    pp_after, probe_pp2, _ = ctx.measure("ping-pong (after)", lambda: pingpong(n=n_pp), retries=0)
    ceiling = {ex: max(pp_before[ex]["round_trips_per_s"], pp_after[ex]["round_trips_per_s"]) for ex in pp_before}

    outcome, wall, err, probe, att = runs["events/default"]
    rate = float(outcome.plant["steps_per_s"])
    frac = rate / ceiling["events"]
    figs.append(Figure(
        sec, f"cosim.run lockstep, quarter_car + pid_seed, iso8608_C, {duration:g} s at 1 kHz, EventsExecutor, "
             "4 processes, everything recorded",
        f"**{fmt_rate(rate)}** ({100 * frac:.0f} % of ping-pong)",
        f"bare rclpy ping-pong (JointState, EventsExecutor): {fmt_rate(pp_before['events']['round_trips_per_s'], 'trips/s')} "
        f"before, {fmt_rate(pp_after['events']['round_trips_per_s'], 'trips/s')} after",
        f">= {TARGET_STEPS:,.0f} steps/s and >= {100 * TARGET_FRACTION:.0f} % of ping-pong",
        rate >= TARGET_STEPS and frac >= TARGET_FRACTION, load_note(probe, att),
        f"whole run {wall:.1f} s wall (start-up, discovery, shutdown, bag finalised); bag equals the offline "
        f"engine to {err:.1e}"))
    for label, (o, _wall, e, p, a) in runs.items():
        if label == "events/default":
            continue
        executor = label.split("/")[0]
        r = float(o.plant["steps_per_s"])
        figs.append(Figure(
            sec, f"lever: executor {executor}, transport {label.split('/')[1]}"
                 + (f" (FASTDDS_BUILTIN_TRANSPORTS={TRANSPORTS[label.split('/')[1]]})" if TRANSPORTS[label.split('/')[1]] else ""),
            f"{fmt_rate(r)} ({100 * r / ceiling[executor]:.0f} % of its ping-pong)",
            f"ping-pong {executor}: {fmt_rate(ceiling[executor], 'trips/s')}; events/default run: {fmt_rate(rate)}",
            "", None, load_note(p, a), f"bag equals the offline engine to {e:.1e}"))
    figs.append(Figure(
        sec, "ping-pong round trip (JointState), the practical ceiling",
        "; ".join(f"{ex}: {fmt_rate(pp_before[ex]['round_trips_per_s'], 'trips/s')}, p50 {pp_before[ex]['p50_us']:.0f} us, "
                  f"p99 {pp_before[ex]['p99_us']:.0f} us" for ex in pp_before),
        "; ".join(f"after the runs {ex}: {fmt_rate(pp_after[ex]['round_trips_per_s'], 'trips/s')}" for ex in pp_after),
        "", None, load_note(probe_pp, att_pp), f"{n_pp} round trips each, reliable KEEP_ALL"))
    ctx.artifacts["lockstep_steps_per_s"] = rate
    ctx.artifacts["pingpong"] = pp_before

    if not quick:
        text = profile_plant(ctx, duration_s=8.0, seconds=4)
        if text:
            ctx.artifacts["lockstep:text"] = text
    return figs
