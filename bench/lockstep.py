"""3. Co-simulation lockstep throughput: road + plant + controller + recorder as processes.

``cosim.run`` of quarter_car under pid_seed on the ISO 8608 class C road, 10 s at 1 kHz
(10,000 lockstep steps), next to the practical ceiling measured in the same run: the bare
rclpy ping-pong of ``bench/pingpong.py`` (two processes, sensor_msgs/JointState, reliable
KEEP_ALL, the executor of the run) before and after the runs. The levers are measured one by
one, each a full run: the executor (``RunConfig.executor``: events, single), rmw_fastrtps'
publication mode (``RMW_FASTRTPS_PUBLICATION_MODE``) and the messages per step
(``road_block_samples``, ``clock_period_steps``). During every run the CPU time
and the voluntary context switches (wake-ups, all threads) of each node process are sampled from
/proc, giving the CPU and the wake-ups per step.
Every run is checked: complete (every published message recorded), no fail-safe step, no held
road sample, and the recorded outputs equal the offline engine's to 1e-9 (test suite's scale
rule). With py-spy installed, a separate run is profiled and the plant node's top frames are
listed (wall-clock samples of the running thread: time in ``Publisher.publish`` includes Fast
DDS writing to each reader and waking it, and being preempted by the woken reader).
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

from .common import CLK_TCK, REPO, Figure, check, check_close, fmt_rate, load_note, run_json
from ride_road import road_for_run
from ride_controller import controller_for_run

TARGET_STEPS = 2500.0
TARGET_FRACTION = 0.60
TARGET_CPU_US = 600.0  # CPU per step summed over the four processes (issue 17)
TRANSPORTS = {"default": None, "shm": "SHM", "udp": "UDPv4"}
NODES = {"ride_sim.ros.plant_node": "plant", "ride_controller.node": "controller", "ride_road.node": "road",
         "ride_sim.ros.recorder": "recorder"}


def pingpong(executors=("events", "single"), n: int = 5000, msg: str = "joint_state") -> dict[str, dict]:
    cmd = [sys.executable, str(REPO / "bench" / "pingpong.py"), "--msg", msg, "-n", str(n), "--executors", *executors,
           "--json"]
    results = run_json(cmd, timeout_s=300)
    for r in results:
        check(r["lost"] == 0 and r["round_trips"] == n, f"ping-pong lost messages: {r}")
    return {r["executor"]: r for r in results}


def config(duration_s: float, executor: str = "events", **kw):
    from ride_sim.core.runconfig import RunConfig

    values = dict(model="quarter_car", road="iso8608_C", controller="pid_seed", rate_hz=1000.0,
                  duration_s=duration_s, executor=executor)
    values.update(kw)
    return RunConfig(**values)


class environ:
    """Set (value) or unset (None) environment variables for the node processes started inside."""

    def __init__(self, **values: str | None):
        self.values = values

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in self.values}
        for k, v in self.values.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        return self

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_cosim(cfg, bag: Path, transport: str | None = None, publication_mode: str | None = None,
              recorder: dict | None = None):
    from ride_sim.app import cosim

    if bag.exists():
        shutil.rmtree(bag)
    with environ(FASTDDS_BUILTIN_TRANSPORTS=transport, RMW_FASTRTPS_PUBLICATION_MODE=publication_mode):
        t0 = time.perf_counter()
        outcome = cosim.run(cfg, bag, progress=False, log_dir=bag.parent / f"{bag.name}.logs",
                            recorder_parameters=recorder)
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
    from ride_sim.core.engine import simulate

    model = cfg.build_model()
    ref = simulate(model, road_for_run(cfg), controller_for_run(cfg, model), duration_s=cfg.duration_s,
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


class CpuSampler(threading.Thread):
    """Samples the CPU time (user + system) of this process's node children every ``period_s``."""

    def __init__(self, period_s: float = 0.2):
        super().__init__(daemon=True)
        self.period_s = period_s
        self.series: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
        self.wakeups: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
        self._halt = threading.Event()
        self._names: dict[int, str] = {}

    def run(self) -> None:
        while not self._halt.is_set():
            now = time.monotonic()
            for pid in _children_matching(""):
                name = self._names.get(pid)
                if name is None:
                    try:
                        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                    except OSError:
                        continue
                    name = next((v for k, v in NODES.items() if k in cmd), "")
                    self._names[pid] = name
                if not name:
                    continue
                try:
                    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                except (OSError, IndexError):
                    continue
                self.series[name].append((now, (int(fields[11]) + int(fields[12])) / CLK_TCK))
                self.wakeups[name].append((now, _voluntary_switches(pid)))
            self._halt.wait(self.period_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()

    def wakeups_per_step(self, stepping_s: float, steps: int) -> dict[str, float]:
        """Voluntary context switches (all threads) per step of each node, same window rule."""
        return {k: v / 1e6 for k, v in self.per_step_us(stepping_s, steps, self.wakeups).items()}

    def per_step_us(self, stepping_s: float, steps: int, series=None) -> dict[str, float]:
        """CPU per step of each node over the window of ``stepping_s`` in which the plant used the
        most CPU (the stepping phase, without start-up, discovery and shutdown)."""
        series_by_node = self.series if series is None else series
        plant = series_by_node.get("plant", [])
        if len(plant) < 3 or steps <= 0:
            return {}
        best = None
        for i, (t0, c0) in enumerate(plant):
            j = next((j for j in range(i + 1, len(plant)) if plant[j][0] - t0 >= stepping_s * 0.8), None)
            if j is None:
                break
            rate = (plant[j][1] - c0) / (plant[j][0] - t0)
            if best is None or rate > best[0]:
                best = (rate, t0, plant[j][0])
        if best is None:
            return {}
        _, start, end = best
        frac_steps = steps * (end - start) / stepping_s
        out = {}
        for name, series in series_by_node.items():
            inside = [(t, c) for t, c in series if start - 1e-3 <= t <= end + 1e-3]
            if len(inside) >= 2:
                out[name] = 1e6 * (inside[-1][1] - inside[0][1]) / frac_steps * ((end - start) / (inside[-1][0] - inside[0][0]))
        return out


def _voluntary_switches(pid: int) -> int:
    """How often the threads of process ``pid`` blocked (waited for a message, a timer, a lock)."""
    total = 0
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/status") as f:
                for line in f:
                    if line.startswith("voluntary_ctxt_switches"):
                        total += int(line.split()[1])
    except OSError:
        pass
    return total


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
        if not n.isdigit():  # not a "stack count" line (py-spy's own messages)
            continue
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
    names = [f for f, _ in own.most_common(top) if not f.startswith("__")]
    for f, _ in inclusive.most_common(3 * top):
        if f not in names and not f.startswith(("<module>", "_run_", "main ", "__")):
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
    # (executor, transport, publication mode, run-configuration changes; "recorder.NAME": a
    # recorder parameter); the defaults first, then one lever changed at a time (each row kept,
    # win or lose)
    levers = [("events", "default", None, {}), ("events", "default", None, {"recorder.take_period_s": 0.0}),
              ("events", "default", None, {"state_block_samples": 1}),
              ("events", "default", None, {"road_block_samples": 1}),
              ("events", "default", None, {"clock_period_steps": 1 if base_cfg.clock_period_steps != 1 else 10}),
              ("events", "default", None, {"road_block_samples": 50, "clock_period_steps": 50,
                                           "state_block_samples": 50}),
              # other block lengths with /clock kept at its default (a sim-time consumer's clock
              # rate): the old default of 10, and 100
              ("events", "default", None, {"road_block_samples": 10, "state_block_samples": 10}),
              ("events", "default", None, {"road_block_samples": 100, "state_block_samples": 100}),
              ("single", "default", None, {}), ("events", "default", "ASYNCHRONOUS", {})]
    # (no transport lever: under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which every run here
    # sets, rmw_fastrtps installs its own shared-memory + UDPv4 transports and
    # FASTDDS_BUILTIN_TRANSPORTS has no effect; bench/DESIGN_NOTES.md, "Lockstep: levers tried
    # and not kept")
    # the defaults twice more, in the middle and at the end: the host's speed drifts by a quarter
    # within minutes, so the target rows take the median of the three and give the range
    levers[8:8] = [levers[0]]
    levers.append(levers[0])
    if quick:
        levers = levers[:2]
    cpu = {}
    cpus: dict[str, dict[str, float]] = {}
    wakeups: dict[str, dict[str, float]] = {}
    meta = {}
    for executor, transport, mode, changes in levers:
        recorder = {k.split(".", 1)[1]: v for k, v in changes.items() if k.startswith("recorder.")}
        cfg = config(duration, executor=executor, **{k: v for k, v in changes.items() if not k.startswith("recorder.")})
        label = f"{executor}/{transport}" + (f"/{mode.lower()}" if mode else "") + "".join(
            f"/{k}={v}" for k, v in changes.items())
        repeat = sum(1 for known in meta if known.split("#")[0] == label)
        if repeat:
            label += f"#{repeat + 1}"
        meta[label] = (executor, transport, mode, changes)

        def one(cfg=cfg, transport=transport, label=label, mode=mode, recorder=recorder):
            sampler = CpuSampler()
            sampler.start()
            try:
                outcome, wall = run_cosim(cfg, ctx.work / f"lockstep_{label.replace('/', '_')}", TRANSPORTS[transport],
                                          mode, recorder)
            finally:
                sampler.stop()
            err = check_outcome(outcome, cfg, expected, model)
            stepping = float(outcome.plant["stepping_s"])
            per_step = sampler.per_step_us(stepping, cfg.n_steps)
            wakeups[label] = sampler.wakeups_per_step(stepping, cfg.n_steps)
            return outcome, wall, err, per_step

        (outcome, wall, err, per_step), probe, att = ctx.measure(f"cosim lockstep {label}", one, retries=1)
        runs[label] = (outcome, wall, err, probe, att)
        cpus[label] = per_step
        ctx.log(f"      {label}: {outcome.plant.get('steps_per_s')} steps/s")

    # the defaults' median run stands for them (its CPU and wake-ups too); the others give the range
    default_labels = [lb for lb in runs if lb.split("#")[0] == "events/default"]
    by_rate = sorted(default_labels, key=lambda lb: float(runs[lb][0].plant["steps_per_s"]))
    median_label = by_rate[len(by_rate) // 2]
    default_rates = [float(runs[lb][0].plant["steps_per_s"]) for lb in default_labels]
    default_cpus = [sum(cpus[lb].values()) for lb in default_labels if cpus.get(lb)]
    default_waits = [float(runs[lb][0].plant.get("first_answer_wait_s", 0.0)) for lb in default_labels]
    runs["events/default"], cpus["events/default"] = runs[median_label], cpus[median_label]
    wakeups["events/default"] = wakeups.get(median_label, {})
    for lb in default_labels:
        if lb != "events/default":
            del runs[lb]
    cpu = cpus["events/default"]
    spread = (f"; the defaults ran {len(default_rates)} times (start, middle, end): "
              + ", ".join(fmt_rate(r) for r in default_rates)
              + (" and " + ", ".join(f"{c:.0f}" for c in default_cpus) + " us of CPU a step" if default_cpus else "")
              + ", the median run is given; the first answer came "
              + ", ".join(f"{w:.2f}" for w in default_waits) + " s after the start (not in steps/s)"
              ) if len(default_rates) > 1 else ""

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
        f"engine to {err:.1e}{spread}"))
    if cpu:
        total = sum(cpu.values())
        figs.append(Figure(
            sec, "CPU per lockstep step, summed over the node processes (defaults, stepping phase)",
            ", ".join(f"{k} {v:.0f} us" for k, v in sorted(cpu.items(), key=lambda kv: -kv[1]))
            + f"; **total {total:.0f} us**",
            f"2 cores give at most {2e6 / total:,.0f} steps/s at this cost; wake-ups (voluntary context switches, "
            "all threads) per step: " + ", ".join(f"{k} {v:.1f}" for k, v in wakeups.get("events/default", {}).items()),
            f"<= {TARGET_CPU_US:.0f} us", total <= TARGET_CPU_US, load_note(probe, att),
            "from /proc/<pid>/stat sampled every 0.2 s; CPU time grows with the machine's load (other "
            "processes on the same cores), so compare rows of one run"))
    for label, (o, _wall, e, p, a) in runs.items():
        if label == "events/default":
            continue
        executor, transport, mode, changes = meta[label]
        r = float(o.plant["steps_per_s"])
        env = []
        if TRANSPORTS[transport]:
            env.append(f"FASTDDS_BUILTIN_TRANSPORTS={TRANSPORTS[transport]}")
        if mode:
            env.append(f"RMW_FASTRTPS_PUBLICATION_MODE={mode.upper()}")
        lever_cpu = sum(cpus.get(label, {}).values())
        figs.append(Figure(
            sec, f"lever: executor {executor}, transport {transport}" + (f", {mode.lower()} publication" if mode else "")
                 + (f" ({', '.join(env)})" if env else "")
                 + "".join(f", {k}: {v}" for k, v in changes.items()),
            f"{fmt_rate(r)} ({100 * r / ceiling[executor]:.0f} % of its ping-pong)"
            + (f"; CPU {lever_cpu:.0f} us/step" if lever_cpu else "")
            + (f"; {sum(wakeups[label].values()):.1f} wake-ups/step" if wakeups.get(label) else ""),
            f"ping-pong {executor}: {fmt_rate(ceiling[executor], 'trips/s')}; defaults: {fmt_rate(rate)}"
            + (f", CPU {sum(cpu.values()):.0f} us/step" if cpu else "")
            + (f", {sum(wakeups['events/default'].values()):.1f} wake-ups/step" if wakeups.get("events/default") else ""),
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
        try:  # an aid to reading the figures above, not a figure: its failure does not fail them
            text = profile_plant(ctx, duration_s=8.0, seconds=4)
        except Exception as exc:  # noqa: BLE001
            text = f"py-spy profile not made: {type(exc).__name__}: {exc}"
        if text:
            ctx.artifacts["lockstep:text"] = text
    return figs
