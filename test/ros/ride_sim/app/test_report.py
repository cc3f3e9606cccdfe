"""``ride-sim analyse`` on real bags from short co-simulation runs, checked against computations
made here from the bag signals (not through the analysis code), plus bad and damaged input.

ISO 2631-1 weighting accuracy is covered by analysis/test_iso2631.py; here the weighting is only
used as a known-good function.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from ride_sim import cli
from ride_sim.app import cosim
from ride_sim.wire import topics
from ride_sim.analysis import report_transfer as rt
from ride_sim.core.iso2631 import weight
from ride_sim.analysis.report_run import analyse_run
from ride_sim.analysis.rundata import load_run
from ride_sim.cli.inspection import rigid_seat_response
from ride_sim.core.model import GRAVITY_M_S2
from ride_sim.app.report import analyse_bags, comparison_table
from ride_sim.core.runconfig import RunConfig

pytestmark = pytest.mark.ros

SWEEP_ROAD = """\
type: sine_sweep
speed_m_s: 20.0
start_frequency_hz: 1.0
end_frequency_hz: 20.0
duration_s: 4.0
sweep: logarithmic
velocity_amplitude_m_s: 0.05
taper_s: 0.5
start_m: 10.0
side: both
"""
# The sweep estimate is compared with the transfer function between the end of the fade-in and the
# start of the fade-out (1.45-13.8 Hz here), on bins where |T| >= 5 % of its largest value there.
# A 4 s sweep in a 5.5 s record, 80 log bins: the tolerances keep a margin over the worst bins
# measured (bench/DESIGN_NOTES.md, "Timings and incidents behind the tests' margins").
ROAD_TOLERANCE = 0.05
SEAT_TOLERANCE = 0.10


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    (root / "sweep.yaml").write_text(SWEEP_ROAD)
    common = {"rate_hz": 1000.0, "watchdog_timeout_s": 30.0}
    configs = {
        "passive": RunConfig(model="quarter_car", road="seed_sine_bump", controller="passive", duration_s=2.0, **common),
        "pid": RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=2.0, **common),
        "sweep": RunConfig(model="quarter_car", road=str(root / "sweep.yaml"), controller="passive", duration_s=5.5,
                           **common),
        # realtime, for the deadline and latency diagnostics; on a busy machine some steps may run
        # fail-safe, which the analysis must then report (checked below)
        # (SCHED_FIFO off under pytest-xdist, as in test_cosim's realtime test: tests run beside it)
        "half": RunConfig(model="half_car", road="seed_sine_bump", controller="skyhook", duration_s=1.0,
                          mode="realtime", rate_hz=1000.0, watchdog_timeout_s=0.05,
                          realtime_priority=0 if "PYTEST_XDIST_WORKER" in os.environ else 50),
    }
    out = {}
    for name, config in configs.items():
        outcome = cosim.run(config, root / name, progress=False)
        assert outcome.complete or name == "half", outcome.problems
        out[name] = outcome.bag
    return out


@pytest.fixture(scope="module")
def pair_report(bags, tmp_path_factory):
    out = tmp_path_factory.mktemp("pair")
    return analyse_bags([bags["passive"], bags["pid"]], out), out


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def peak(x):
    return float(np.max(np.abs(x)))


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


# ----------------------------------------------------------------------------------------------
# tables against the bag signals


def test_percent_decrease_column_equals_the_bag_signals(bags, pair_report):
    result, out = pair_report
    a, b = load_run(bags["passive"]), load_run(bags["pid"])
    model = a.model()
    rows = {r["segment"]: r for r in read_csv(out / "compare_peak.csv")}
    rows_aw = {r["segment"]: r for r in read_csv(out / "compare_a_w.csv")}
    assert set(rows) == {body.label for body in model.bodies}
    for body in model.bodies:
        pa, pb = peak(a.output(f"{body.name}.z.acc")), peak(b.output(f"{body.name}.z.acc"))
        row = rows[body.label]
        assert float(row["passive (without)"]) == pytest.approx(pa, rel=1e-8)
        assert float(row["pid_seed (with)"]) == pytest.approx(pb, rel=1e-8)
        assert float(row["% decrease pid_seed"]) == pytest.approx(100 * (pa - pb) / pa, rel=1e-7, abs=1e-9)
        wa = rms(weight(a.output(f"{body.name}.z.acc"), a.rate_hz, "Wk"))
        wb = rms(weight(b.output(f"{body.name}.z.acc"), b.rate_hz, "Wk"))
        assert float(rows_aw[body.label]["% decrease pid_seed"]) == pytest.approx(100 * (wa - wb) / wa, rel=1e-7)
    # the seed's controller does act, a little: the body peak drops, by less than 20 %
    assert 0 < float(rows["vehicle body"]["% decrease pid_seed"]) < 20
    # the printed Markdown carries the same table, in the seed's layout
    assert "| segment | passive (without) | pid_seed (with) | % decrease pid_seed |" in result.markdown
    assert "% decrease" in comparison_table([bags["passive"], bags["pid"]])


def test_segment_metrics_settling_and_overshoot(bags):
    run = load_run(bags["passive"])
    a = analyse_run(run)
    t = run.t_s
    moving = (run.output("road.wheel.z") != 0) | (run.output("road.wheel.vz") != 0)
    start = t[np.flatnonzero(moving)[0]]
    assert a.excitation_start_s == pytest.approx(start)
    assert 0.49 < start < 0.51  # 10 m of flat road at 20 m/s
    for body in a.model.bodies:
        x = run.output(f"{body.name}.z.acc")
        s = a.segment(f"{body.name}.z")
        assert s["peak"] == pytest.approx(peak(x)) and s["overshoot"] == pytest.approx(peak(x))
        assert s["rms"] == pytest.approx(rms(x))
        band = max(0.02 * peak(x), 1e-3)
        last = np.flatnonzero(np.abs(x) > band)[-1]
        if last == x.size - 1:
            assert s["settling_s"] == np.inf
        else:  # between the last sample outside the band and the next one
            assert t[last] - start <= s["settling_s"] <= t[last + 1] - start
    # the wheel hop (10 Hz) dies out first, then the body; the lightly damped human modes outlast the record
    assert 0 < a.segment("wheel.z")["settling_s"] < a.segment("body.z")["settling_s"] < 1.5
    assert a.segment("head.z")["settling_s"] == np.inf


def test_tyre_lift_off_travel_and_actuator_power(bags):
    run = load_run(bags["pid"])
    a = analyse_run(run)
    masses = sum(b.mass_kg for b in a.model.bodies)  # everything rests on the one tyre
    (tyre,) = a.tyres
    assert tyre["static_n"] == pytest.approx(masses * GRAVITY_M_S2, rel=1e-9)
    total = masses * GRAVITY_M_S2 * (1 + run.output("tyre.load_ratio"))
    lifted = total <= 0
    events = sum(1 for i in range(lifted.size) if lifted[i] and (i == 0 or not lifted[i - 1]))
    assert tyre["liftoff_events"] == events > 0  # a 50 mm bump at 20 m/s unloads the linear tyre
    assert tyre["liftoff_s"] == pytest.approx(lifted.sum() / run.rate_hz)
    assert tyre["ratio_rms"] == pytest.approx(rms(run.output("tyre.load_ratio")))
    travel = run.output("body.z.pos") - run.output("wheel.z.pos")  # upper minus lower end
    susp = next(x for x in a.links if x["key"] == "suspension")
    assert susp["peak"] == pytest.approx(peak(travel), rel=1e-6) and susp["rms"] == pytest.approx(rms(travel), rel=1e-6)
    (act,) = a.actuators
    force = run.output("actuator.suspension.force")
    stroke_rate = run.output("body.z.vel") - run.output("wheel.z.vel")
    power = force * stroke_rate
    assert act["key"] == "suspension" and act["rms"] == pytest.approx(rms(force))
    assert act["p_mean"] == pytest.approx(float(np.mean(power)), rel=1e-6, abs=1e-9)
    assert act["p_pos_mean"] == pytest.approx(float(np.mean(np.clip(power, 0, None))), rel=1e-6)
    assert not analyse_run(load_run(bags["passive"])).actuators  # passive: no actuator driven


def test_half_car_pitch_table_and_realtime_diagnostics(bags, tmp_path):
    run = load_run(bags["half"])
    result = analyse_bags([bags["half"]], tmp_path, figures=False)
    (a,) = result.analyses
    (pitch,) = a.angular
    assert pitch["angle_peak"] == pytest.approx(peak(run.output("body.pitch.pos")))
    assert pitch["rate_rms"] == pytest.approx(rms(run.output("body.pitch.vel")))
    assert pitch["acc_we"] == pytest.approx(rms(weight(run.output("body.pitch.acc"), run.rate_hz, "We")))
    assert a.segment("body.pitch")["weighting"] == "We" and a.segment("head.z")["weighting"] == "Wk"
    rows = read_csv(tmp_path / "angular.csv")
    assert [r["axis"] for r in rows] == ["vehicle body pitch"]
    diag = {r["item"]: r["value"] for r in read_csv(tmp_path / "diagnostics.csv")}
    summary = run.summary
    assert diag["mode"] == "realtime" and int(diag["deadline misses"]) == summary["deadline_misses"]
    assert float(diag["latency p99 ms"]) == pytest.approx(summary["latency_ms_p99"], rel=1e-6, nan_ok=True)  # NaN: none answered
    assert diag["watchdog trips"] == str(sum(f.startswith("watchdog_tripped") for f in summary["faults"]))
    assert {x["key"] for x in a.actuators} == {"front", "rear"}
    if summary["failsafe_steps"]:
        assert any("did not act in" in p for p in a.problems)
        assert int(diag["fail-safe (passive) steps"]) == summary["failsafe_steps"]
    assert {x["key"] for x in a.tyres} == {"front_tyre", "rear_tyre"}


# ----------------------------------------------------------------------------------------------
# figures and HTML


def test_html_embeds_every_figure(pair_report):
    result, out = pair_report
    html = (out / "analysis.html").read_text()
    referenced = set(re.findall(r'<img src="([^"]+)"', html))
    pngs = {f"figures/{p.name}" for p in (out / "figures").glob("*.png")}
    assert referenced == pngs
    names = {Path(p).name for p in pngs}
    assert {"psd.png", "road.png", "comfort.png", "transmissibility_road.png", "transmissibility_seat.png",
            "time_head_z_acc.png", "time_wheel_z_acc.png"} <= names
    for p in pngs:
        assert (out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not result.problems
    for name in ("segments", "travel", "tyres", "actuators", "diagnostics", "compare_peak", "runs"):
        assert (out / f"{name}.csv").exists()
    assert (out / "analysis.md").read_text() == result.markdown


# ----------------------------------------------------------------------------------------------
# transmissibility


def test_sweep_transmissibility_agrees_with_the_transfer_function(bags, tmp_path):
    run = load_run(bags["sweep"])
    model = run.model()
    measured = rt.sweep_transmissibility(run, model)
    lo, hi = measured.band_hz
    assert lo == pytest.approx(20 ** (0.5 / 4), rel=1e-6) and hi == pytest.approx(20 ** (3.5 / 4), rel=1e-6)
    tf = rt.run_model_transmissibility(run, model, measured.f_hz)
    assert tf.source.startswith("model transfer function (continuous, passive)")
    for kind, tolerance in (("road", ROAD_TOLERANCE), ("seat", SEAT_TOLERANCE)):
        for name, h in getattr(measured, kind).items():
            ref = np.abs(getattr(tf, kind)[name])
            mask = ref >= 0.05 * ref.max()
            assert mask.sum() >= 15
            err = np.abs(np.abs(h[mask]) - ref[mask]) / ref[mask]
            assert err.max() < tolerance, (kind, name, err.max())
    # the model's seat-referenced transmissibility is the human on a rigid seat (humans hang on the seat only)
    rigid = rigid_seat_response(model, measured.f_hz)
    for name, row in zip(rigid.segments, rigid.transmissibility):
        np.testing.assert_allclose(tf.seat[name], row, rtol=1e-8)
    result = analyse_bags([bags["sweep"]], tmp_path, figures=False)
    table = next(t for t in result.tables if t.name == "transmissibility")
    assert {r[2] for r in table.rows} == {"body", "seat", "pelvis", "torso", "viscera", "head"}
    assert max(r[7] for r in table.rows) < SEAT_TOLERANCE


# ----------------------------------------------------------------------------------------------
# bad and damaged input


def one_line_error(capsys, argv) -> str:
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ride-sim: error: "), err
    return lines[0]


def test_not_a_bag_and_a_foreign_bag_exit_2_with_one_line(tmp_path, capsys):
    from rosbags.typesys import Stores, get_typestore

    from ride_sim.bagio import BagWriter

    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "notes.txt").write_text("hello")
    assert "not a rosbag2 bag" in one_line_error(capsys, ["analyse", str(folder)])
    assert "no such bag" in one_line_error(capsys, ["analyse", str(tmp_path / "missing")])
    store = get_typestore(Stores.ROS2_JAZZY)
    msg = store.types["std_msgs/msg/String"](data="hi")
    with BagWriter(tmp_path / "foreign", "mcap") as bag:
        for i in range(3):
            bag.write("/chatter", "std_msgs/msg/String", i, bytes(store.serialize_cdr(msg, "std_msgs/msg/String")))
    line = one_line_error(capsys, ["analyse", str(tmp_path / "foreign")])
    assert "missing /ride_sim/run_config, /ride_sim/state, /ride_sim/outputs" in line and "/chatter" in line


def test_truncated_bag_is_reported_not_crashed_on(bags, tmp_path, capsys):
    cut = tmp_path / "cut"
    shutil.copytree(bags["pid"], cut)
    (mcap,) = cut.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "out"
    assert cli.main(["analyse", str(cut), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    run = load_run(cut)
    assert 0 < run.t_s.size < 2000 and run.problems
    assert len(run.problems) == len(set(run.problems))
    assert "of 2000 steps recorded" in captured.out and "cut off" in captured.out
    assert "warning" in captured.err
    assert (out / "analysis.html").exists()
    rows = read_csv(out / "segments.csv")
    x = run.output("head.z.acc")
    assert float(next(r for r in rows if r["segment"] == "head")["peak |a|"]) == pytest.approx(peak(x))
    # cut inside the first chunk: nothing readable, one line saying so
    mcap.write_bytes(data[:5000])
    line = one_line_error(capsys, ["analyse", str(cut)])
    assert "the bag is damaged" in line and "cut off" in line


def middle_state_record(data: bytes, topic: str = topics.STATE.name) -> int:
    """Byte offset of the middle Message record on ``topic`` inside the Chunk records of an mcap
    file (the mcap spec: 8-byte magic, then records of opcode u8, length u64; a Channel, opcode
    0x04, starts id u16, schema id u16, topic string (u32 length); a Message, opcode 0x05, starts
    channel id u16; a Chunk, opcode 0x06, is start and end time u64, uncompressed size u64, CRC u32,
    compression string (u32 length), records length u64, records).

    Which chunk holds which messages depends on when the recorder flushed (a wall-clock period),
    so the damage is aimed at a record of the topic the run's length is read from."""
    import struct

    channels: dict[int, str] = {}
    messages: list[tuple[int, int]] = []  # (offset, channel id) of the Message records in chunks

    def walk(i: int, end: int, in_chunk: bool) -> None:
        while i + 9 <= end:
            opcode, length = data[i], struct.unpack_from("<Q", data, i + 1)[0]
            body = i + 9
            if opcode == 0x04:
                name_len = struct.unpack_from("<I", data, body + 4)[0]
                channels[struct.unpack_from("<H", data, body)[0]] = data[body + 8:body + 8 + name_len].decode()
            elif opcode == 0x05 and in_chunk:
                messages.append((i, struct.unpack_from("<H", data, body)[0]))
            elif opcode == 0x06:
                name_len = struct.unpack_from("<I", data, body + 28)[0]
                assert name_len == 0, "the test expects uncompressed chunks"
                records = body + 32 + name_len + 8
                walk(records, records + struct.unpack_from("<Q", data, records - 8)[0], True)
            elif opcode == 0x02:  # footer
                return
            i = body + length

    walk(8, len(data), False)
    ours = [offset for offset, channel in messages if channels.get(channel) == topic]
    assert len(ours) >= 3, f"{len(ours)} messages on {topic} in the bag's chunks"
    return ours[len(ours) // 2]


def test_corrupt_bag_is_read_as_far_as_it_is_sound(bags, tmp_path, capsys):
    bad = tmp_path / "corrupt"
    shutil.copytree(bags["pid"], bad)
    (mcap,) = bad.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    # garbage over the head of the middle state record: its length is then nonsense, so that
    # record and the rest of its chunk cannot be read, while the chunks before it can
    at = middle_state_record(data)
    data[at:at + 64] = b"\xab" * 64
    mcap.write_bytes(bytes(data))
    assert cli.main(["analyse", str(bad), "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    run = load_run(bad)
    assert run.problems and 0 < run.t_s.size < 2000
    assert "warning" in captured.err and (tmp_path / "out" / "analysis.html").exists()

