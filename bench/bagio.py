"""5. Bags: BagWriter raw throughput, BagReader.read_joint_states, analysing a 60 s, 1 kHz bag.

Write: the exact CDR bytes of sensor_msgs/JointState messages like the co-simulation's (the
outputs topic, 45 names, and the state topic, 7 names x 3 arrays; a 60 s, 1 kHz run's worth),
written raw through ``BagWriter`` (mcap and sqlite3), next to rosbags' own ``Writer`` on the same
bytes (the library underneath) and to the rate the recorder needs in lockstep (six messages per
step at the measured lockstep rate). Read: ``BagReader.read_joint_states`` next to rosbags'
``Reader`` + ``deserialize_cdr`` per message (the generic way). Checks: every value and stamp
read back equals what was written.

Analysis: ``ride-sim analyse BAG --out DIR`` as a user runs it (a new process: imports, tables,
CSV, Markdown, HTML and figures), and ``--no-figures``, on the 60 s, 1 kHz bag of the realtime
section (or one recorded here), next to the in-process parts (``load_run``, ``segment_report``).
Check: the a_w that ``analyse`` writes equals ``segment_report`` on the same bag.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .common import Figure, check, fmt_rate, fmt_time, load_note, race

OUTPUTS_NAMES = 45
STATE_NAMES = 7


def make_messages(n: int):
    """(topic, stamps_ns, raw bytes, arrays) for two JointState topics of ``n`` messages each."""
    from ride_sim.bagio import default_typestore

    ts = default_typestore()
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(7)
    out = []
    for topic, k, fields in (("/ride_sim/outputs", OUTPUTS_NAMES, ("position",)),
                             ("/ride_sim/state", STATE_NAMES, ("position", "velocity", "effort"))):
        names = [f"signal_{i}.deflection" for i in range(k)]
        values = {f: rng.standard_normal((n, k)) for f in fields}
        stamps = np.arange(n, dtype=np.int64) * 1_000_000
        raws = []
        empty = np.zeros(0)
        for i in range(n):
            sec, nsec = divmod(int(stamps[i]), 1_000_000_000)
            msg = JointState(header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=""), name=names,
                             position=values["position"][i] if "position" in values else empty,
                             velocity=values["velocity"][i] if "velocity" in values else empty,
                             effort=values["effort"][i] if "effort" in values else empty)
            raws.append(bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
        out.append((topic, stamps, raws, values, names))
    return out


def write_bagwriter(path: Path, storage: str, messages) -> int:
    from ride_sim.bagio import BagWriter

    if path.exists():
        shutil.rmtree(path)
    n = 0
    with BagWriter(path, storage) as bag:
        for topic, *_ in messages:
            bag.add_topic(topic, "sensor_msgs/msg/JointState")
        # interleaved as the recorder receives them
        for i in range(len(messages[0][2])):
            for topic, stamps, raws, _v, _n in messages:
                bag.write(topic, "sensor_msgs/msg/JointState", int(stamps[i]), raws[i])
                n += 1
    return n


def write_rosbags(path: Path, storage: str, messages) -> int:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ride_sim.bagio import default_typestore

    if path.exists():
        shutil.rmtree(path)
    ts = default_typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    n = 0
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = [w.add_connection(topic, "sensor_msgs/msg/JointState", typestore=ts) for topic, *_ in messages]
        for i in range(len(messages[0][2])):
            for conn, (_topic, stamps, raws, _v, _n) in zip(conns, messages):
                w.write(conn, int(stamps[i]), raws[i])
                n += 1
    return n


def read_ours(path: Path, topic: str):
    from ride_sim.bagio import BagReader

    with BagReader(path) as bag:
        return bag.read_joint_states(topic)


def read_rosbags(path: Path, topic: str):
    from rosbags.rosbag2 import Reader

    from ride_sim.bagio import default_typestore

    ts = default_typestore()
    rows = []
    stamps = []
    with Reader(path) as r:
        conns = [c for c in r.connections if c.topic == topic]
        for conn, _t, raw in r.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            rows.append(np.asarray(msg.position))
    return np.array(stamps), np.array(rows)


def _analyse_cli(bag: Path, out: Path, figures: bool) -> float:
    if out.exists():
        shutil.rmtree(out)
    cmd = [str(Path(sys.executable).parent / "ride-sim"), "analyse", str(bag), "--out", str(out)]
    if not figures:
        cmd.append("--no-figures")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    check(proc.returncode == 0, f"ride-sim analyse exited {proc.returncode}: {proc.stderr.strip()[-500:]}")
    check((out / "analysis.md").exists() and (out / "segments.csv").exists(), "ride-sim analyse wrote no analysis")
    return wall


def _check_analysis(out: Path, report: dict) -> None:
    rows = list(csv.DictReader((out / "segments.csv").open()))
    for seg in ("seat", "head"):
        row = next((r for r in rows if r["segment"] == seg), None)
        check(row is not None, f"segments.csv has no {seg} row")
        got, want = float(row["a_w"]), report[seg]["weighted_rms_m_s2"]
        check(abs(got - want) <= 1e-7 * abs(want), f"analyse a_w of {seg} {got} != segment_report {want}")


def run(ctx) -> list[Figure]:
    from ride_sim.bagio import BagReader  # noqa: F401 - import cost outside the timings

    quick = ctx.quick
    n = 5000 if quick else 60000
    sec = "5 bags"
    figs = []
    messages = make_messages(n)
    total = 2 * n
    size_mb = sum(len(r) for _t, _s, raws, _v, _n in messages for r in raws) / 2**20
    need = 6 * float(ctx.artifacts.get("lockstep_steps_per_s", 3000.0))
    for storage in ("mcap", "sqlite3"):
        def writes(storage=storage):
            return race({"ours": lambda: write_bagwriter(ctx.work / f"w_{storage}", storage, messages),
                         "rosbags": lambda: write_rosbags(ctx.work / f"r_{storage}", storage, messages)},
                        1 if quick else 2)

        res, probe, att = ctx.measure(f"write {storage}", writes)
        check(res["ours"][2] == total, "BagWriter wrote a wrong count")
        ours, ref = res["ours"][0], res["rosbags"][0]
        figs.append(Figure(
            sec, f"BagWriter.write raw JointState, {storage} ({total:,} messages, {size_mb:.0f} MB)",
            f"**{fmt_rate(total / ours, 'msgs/s')}** ({size_mb / ours:.0f} MB/s)",
            f"rosbags Writer directly {fmt_rate(total / ref, 'msgs/s')}; the recorder needs "
            f"{fmt_rate(need, 'msgs/s')} (6 per lockstep step)", "", None, load_note(probe, att),
            "bag finalised (index, metadata) inside the timing"))
        # read back (mcap and sqlite3) and check
        topic, stamps, _raws, values, names = messages[0]

        def reads(storage=storage, topic=topic):
            return race({"ours": lambda: read_ours(ctx.work / f"w_{storage}", topic),
                         "rosbags": lambda: read_rosbags(ctx.work / f"w_{storage}", topic)}, 1 if quick else 2)

        res, probe, att = ctx.measure(f"read {storage}", reads)
        js = res["ours"][2]
        check(js.names == names, "read_joint_states: names differ")
        check(np.array_equal(js.position, values["position"]), "read_joint_states: positions differ from what was written")
        check(np.array_equal(np.round(js.stamps_s * 1e9).astype(np.int64), stamps), "read_joint_states: stamps differ")
        rs, rp = res["rosbags"][2]
        check(np.array_equal(rp, values["position"]) and np.array_equal(rs, stamps), "rosbags read differs")
        figs.append(Figure(
            sec, f"BagReader.read_joint_states, {storage} ({n:,} messages x {OUTPUTS_NAMES} joints)",
            f"**{fmt_rate(n / res['ours'][0], 'msgs/s')}** ({fmt_time(res['ours'][0])})",
            f"rosbags Reader + deserialize_cdr per message {fmt_rate(n / res['rosbags'][0], 'msgs/s')}: "
            f"{res['rosbags'][0] / res['ours'][0]:.0f}x slower", "", None, load_note(probe, att),
            "values and stamps equal what was written"))

    # ---- analysing a 60 s, 1 kHz bag --------------------------------------------------------
    bag_info = ctx.artifacts.get("bag_60s")
    if bag_info is None or not Path(bag_info[0]).exists():
        from .lockstep import config, run_cosim

        cfg = config(5.0 if quick else 60.0)
        outcome, _ = run_cosim(cfg, ctx.work / "bag_for_analysis")
        check(outcome.complete, f"run for the analysis incomplete: {outcome.problems}")
        bag_info = (outcome.bag, cfg)
    bag, cfg = bag_info

    def analyse_all():
        from ride_sim.analysis.metrics import segment_report
        from ride_sim.analysis.rundata import load_run

        t0 = time.perf_counter()
        run_data = load_run(bag)
        t1 = time.perf_counter()
        segs = ("body", "seat", "pelvis", "torso", "viscera", "head")
        report = segment_report({s: run_data.output(f"{s}.z.acc") for s in segs}, run_data.rate_hz)
        t2 = time.perf_counter()
        tables = _analyse_cli(bag, ctx.work / "analysis_tables", figures=False)
        full = _analyse_cli(bag, ctx.work / "analysis_full", figures=True)
        return run_data, report, t1 - t0, t2 - t1, tables, full

    (run_data, report, t_load, t_seg, t_tables, t_full), probe, att = ctx.measure("analyse 60 s bag", analyse_all)
    check(not run_data.problems, f"load_run problems: {run_data.problems}")
    _check_analysis(ctx.work / "analysis_full", report)
    dur = run_data.t_s.size / run_data.rate_hz
    figs.append(Figure(
        sec, f"`ride-sim analyse BAG --out DIR` of a {dur:g} s, {run_data.rate_hz:g} Hz bag ({cfg.mode} run)",
        f"**{t_full:.2f} s** with figures, {t_tables:.2f} s with --no-figures",
        f"in-process: load_run {fmt_time(t_load)}, segment_report of 6 segments {fmt_time(t_seg)}; "
        f"the run itself simulates {dur:g} s", "", None, load_note(probe, att),
        "a new process each time (imports included); a_w in segments.csv equals segment_report on the same bag"))
    return figs
