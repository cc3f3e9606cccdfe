"""Analysis that streams (issue 17): chunked reading and metrics equal the whole-record ones, and
what an analysis holds does not grow with the bag (no ROS needed: bags from the offline engine)."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from ride_sim.analysis import metrics as mt
from ride_sim.core.iso2631 import auto_method, weight
from ride_sim.analysis.report_run import ROTATIONS, analyse_bag, analyse_run, weighting_for
from ride_sim.analysis.rundata import load_run
from ride_sim.analysis.stream import RunningRms, SegmentStream, Settling, Trace, WelchStream
from ride_sim.bagio import BagReader
from ride_sim.app.offline_bag import write_offline_bag
from ride_sim.core.runconfig import RunConfig

REL = 1e-9


def offline_bag(path, **run):
    return write_offline_bag(RunConfig.from_mapping(run), path)


@pytest.fixture(scope="module")
def bump_bag(tmp_path_factory):
    """Quarter car with the seed's PID on the seed bump: transients that settle, tyre lift-off, an actuator."""
    return offline_bag(tmp_path_factory.mktemp("stream") / "bump", model="quarter_car", road="seed_sine_bump",
                       controller="pid_seed", duration_s=3.0, rate_hz=1000.0)


@pytest.fixture(scope="module")
def pitch_bag(tmp_path_factory):
    """Half car on a random road: pitch (We weighting, angular rows) and two tyres."""
    return offline_bag(tmp_path_factory.mktemp("stream") / "pitch", model="half_car", road="iso8608_C",
                       controller="passive", duration_s=2.5, rate_hz=1000.0)


def close(got, want, what):
    if isinstance(want, float) and (math.isnan(want) or math.isinf(want)):
        assert got == want or (math.isnan(want) and math.isnan(got)), what
    elif isinstance(want, (float, int)) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=REL, abs=1e-300), what
    else:
        assert got == want, what


def whole_record(run) -> dict:
    """Every metric of ride-sim analyse computed on the whole arrays with the metrics module."""
    model, fs, t = run.model(), run.rate_hz, run.t_s
    moving = np.zeros(t.size, dtype=bool)
    for name, values in run.signals.items():
        if name.startswith("road.") and name.endswith((".z", ".vz")):
            moving |= values != 0.0
    start = float(t[np.argmax(moving)]) if moving.any() else float(t[0])
    out = {"start": start, "segments": {}, "links": {}, "tyres": {}, "actuators": {}, "angular": {}}
    for body in model.bodies:
        for coord in body.coordinates:
            key = f"{body.name}.{coord}"
            x = run.output(f"{key}.acc")
            aw = weight(x, fs, weighting_for(coord))
            a_w = float(mt.rms(aw))
            peak = float(mt.peak_abs(x))
            out["segments"][key] = {
                "peak": peak, "rms": float(mt.rms(x)), "a_w": a_w, "vdv": float(mt.vdv(aw, fs, weighting=None)),
                "mtvv": float(mt.mtvv(aw, fs, weighting=None)), "crest": float(mt.peak_abs(aw)) / a_w,
                "overshoot": float(mt.max_overshoot(x)),
                "settling_s": float(mt.settling_time(t, x, rel_band=mt.SETTLING_REL_BAND,
                                                     abs_floor=mt.SETTLING_FLOOR_M_S2, t_start_s=start))
                if peak > 0 else 0.0}
            if coord in ROTATIONS:
                angle, rate = run.output(f"{key}.pos"), run.output(f"{key}.vel")
                out["angular"][key] = {"angle_peak": float(mt.peak_abs(angle)), "angle_rms": float(mt.rms(angle)),
                                       "rate_peak": float(mt.peak_abs(rate)), "rate_rms": float(mt.rms(rate))}
    for link in model.links:
        if link.kind in ("suspension", "seat"):
            d = run.output(f"{link.name}.deflection")
            out["links"][link.name] = {"peak": float(mt.peak_abs(d)), "rms": float(mt.rms(d)),
                                       "max_extension": max(float(d.max()), 0.0),
                                       "max_compression": max(float(-d.min()), 0.0)}
        if link.kind == "tyre":
            ratio = run.output(f"{link.name}.load_ratio")
            total = model.static_tyre_load_n(link.name) * (1 + ratio)
            lifted = total <= 0
            events = int(lifted[0]) + int(np.count_nonzero(np.diff(lifted.astype(int)) == 1))
            out["tyres"][link.name] = {"ratio_rms": float(mt.rms(ratio)), "ratio_peak": float(mt.peak_abs(ratio)),
                                       "min_total_n": float(total.min()), "liftoff_events": events,
                                       "liftoff_s": float(lifted.sum() / fs)}
    for act in model.actuators:
        f = run.output(f"actuator.{act.name}.force")
        if not np.any(f):
            continue
        p = f * run.output(f"actuator.{act.name}.stroke_rate")
        out["actuators"][act.name] = {
            "peak": float(mt.peak_abs(f)), "rms": float(mt.rms(f)),
            "at_limit_s": float(np.count_nonzero(np.abs(f) >= act.force_limit_n * (1 - 1e-9)) / fs),
            "p_mean": float(np.mean(p)), "p_pos_mean": float(np.mean(np.maximum(p, 0))), "p_peak": float(mt.peak_abs(p))}
    return out


def check_against_whole_record(analysis, want):
    assert analysis.excitation_start_s == want["start"]
    for kind in ("segments", "links", "tyres", "actuators", "angular"):
        rows = {row["key"]: row for row in getattr(analysis, kind)}
        assert set(rows) == set(want[kind]), kind
        for key, metrics in want[kind].items():
            for metric, value in metrics.items():
                close(rows[key][metric], value, f"{kind} {key} {metric}")


@pytest.mark.parametrize("bag_name", ["bump_bag", "pitch_bag"])
def test_streamed_analysis_equals_the_whole_record_metrics(bag_name, request):
    bag = request.getfixturevalue(bag_name)
    run = load_run(bag)
    assert not run.problems
    want = whole_record(run)
    streamed = analyse_bag(bag, chunk_steps=97)  # 26-31 chunks, each shorter than the 1 s MTVV window
    assert streamed.samples == run.t_s.size and streamed.run.t_end_s == run.t_s[-1]
    assert streamed.problems == ["no run summary on the diagnostics topic (the run did not finish, or the bag "
                                 "is cut)"] or streamed.problems == []
    check_against_whole_record(streamed, want)
    check_against_whole_record(analyse_run(run), want)  # the same arrays in memory


def test_the_bump_bag_exercises_what_it_checks(bump_bag):
    a = analyse_bag(bump_bag, chunk_steps=97)
    settled = [s for s in a.segments if 0 < s["settling_s"] < math.inf]
    assert settled and any(s["settling_s"] == math.inf for s in a.segments)  # both branches of settling
    assert a.tyres[0]["liftoff_events"] > 0 and a.actuators  # lift-off runs and actuator power
    assert a.summary["steps"] == 3000 and not a.problems


def test_a_cut_bag_streams_like_the_whole_record_reader(bump_bag, tmp_path):
    import shutil

    cut = tmp_path / "cut"
    shutil.copytree(bump_bag, cut)
    (mcap,) = cut.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    (cut / "metadata.yaml").unlink()
    run = load_run(cut)
    assert run.problems and 0 < run.t_s.size < 3000
    streamed = analyse_bag(cut, chunk_steps=97)
    assert streamed.samples == run.t_s.size
    assert [p for p in streamed.problems if "summary" not in p] == [p for p in run.problems]
    check_against_whole_record(streamed, whole_record(run))


def test_iter_joint_states_yields_bounded_chunks_equal_to_the_whole_topic(bump_bag):
    with BagReader(bump_bag) as bag:
        whole = bag.read_joint_states("/ride_sim/outputs")
        stream = bag.iter_joint_states(["/ride_sim/state", "/ride_sim/outputs"], chunk_messages=16)
        chunks = list(stream)
    outputs = [c for topic, c in chunks if topic == "/ride_sim/outputs"]
    per_message = RunConfig().state_block_samples  # the bag's blocks: the default's steps each
    blocks = math.ceil(3000 / per_message)
    assert blocks > 2 * 16  # several chunks per topic
    assert all(1 <= c.stamps_s.size <= 16 * per_message for _t, c in chunks)
    assert len(outputs) == math.ceil(blocks / 16) and {t for t, _c in chunks} == {"/ride_sim/state",
                                                                                   "/ride_sim/outputs"}
    np.testing.assert_array_equal(np.concatenate([c.position for c in outputs]), whole.position)
    np.testing.assert_array_equal(np.concatenate([c.stamps_s for c in outputs]), whole.stamps_s)
    assert stream.messages == {"/ride_sim/state": blocks, "/ride_sim/outputs": blocks}
    assert stream.left_out == {"/ride_sim/state": 0, "/ride_sim/outputs": 0}


def _peak_bytes(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow  # 100 s of offline runs written and analysed under tracemalloc
def test_what_an_analysis_holds_does_not_grow_with_the_bag(tmp_path):
    """Peak Python allocation of analyse_bag for a bag 4x longer: the extra samples' arrays are not held.

    Allocation, not time, so a busy machine does not change it. The whole-record reader on the
    same bags shows that the measurement sees what arrays of the record cost.
    """
    run = dict(model="quarter_car_2dof", road="iso8608_C", controller="passive", rate_hz=500.0)
    # (the short bag is longer than one of the storage's 1 MiB chunks, which the reader holds: a
    # 10 s bag of state blocks fits in less)
    short = offline_bag(tmp_path / "short", duration_s=20.0, **run)
    long = offline_bag(tmp_path / "long", duration_s=80.0, **run)
    # plots of at most 1,000 points: both records are decimated to as many (the full default,
    # 10,000 points, would keep every sample of the short one)
    analyse_bag(short, chunk_steps=500)  # imports and caches (filter designs) outside the measurement
    peak_short = _peak_bytes(lambda: analyse_bag(short, chunk_steps=500, trace_buckets=500))
    peak_long = _peak_bytes(lambda: analyse_bag(long, chunk_steps=500, trace_buckets=500))
    whole_short = _peak_bytes(lambda: load_run(short))
    whole_long = _peak_bytes(lambda: load_run(long))
    record = load_run(short)
    arrays = (40_000 - 10_000) * (len(record.signals) + 1) * 8  # the extra samples of every signal, float64
    assert whole_long - whole_short > 0.9 * arrays, (whole_short, whole_long, arrays)
    # what varies between runs is where a storage chunk of the bag (1 MiB) falls against the analysis chunks
    assert peak_long - peak_short < 0.25 * arrays, (peak_short, peak_long, arrays)


# ---------------------------------------------------------------------------- the accumulators


def chunks_of(n, rng):
    edges = np.unique(np.concatenate([[0, n], rng.integers(1, n, size=max(1, n // 150))]))
    return list(zip(edges[:-1], edges[1:]))


@pytest.mark.parametrize("fs", [1000.0, 200.0])  # sos, and the FFT weighting kept whole (auto below 500 Hz)
def test_segment_stream_equals_the_metrics_module(fs):
    rng = np.random.default_rng(3)
    n = int(12 * fs)
    x = rng.standard_normal(n) * np.exp(-np.arange(n) / (3 * fs)) + 0.3 * np.sin(np.arange(n) / fs * 9)
    t = np.arange(n) / fs
    seg = SegmentStream(fs, "Wk")
    assert seg.method == auto_method("Wk", fs) == ("sos" if fs >= 500 else "fft")
    for a, b in chunks_of(n, rng):
        seg.add(t[a:b], x[a:b])
    seg.finish()
    aw = weight(x, fs, "Wk")
    assert seg.a_w == pytest.approx(float(mt.rms(aw)), rel=REL)
    assert seg.vdv == pytest.approx(float(mt.vdv(aw, fs, weighting=None)), rel=REL)
    assert seg.mtvv == pytest.approx(float(mt.mtvv(aw, fs, weighting=None)), rel=REL)
    assert seg.w_peak == pytest.approx(float(mt.peak_abs(aw)), rel=REL)
    assert seg.raw.rms == pytest.approx(float(mt.rms(x)), rel=REL) and seg.raw.peak == float(mt.peak_abs(x))


def test_running_rms_is_the_whole_record_cumsum_bit_for_bit():
    rng = np.random.default_rng(5)
    sq = rng.standard_normal(20_000) ** 2
    running = RunningRms(1000)
    for a, b in chunks_of(sq.size, rng):
        running.add(sq[a:b])
    assert running.max == float(mt.mtvv(np.sqrt(sq), 1000.0, weighting=None))


@pytest.mark.parametrize("case", ["decay", "ends_outside", "zero", "below_floor"])
def test_settling_equals_the_whole_record_settling_time(case):
    rng = np.random.default_rng(11)
    n, fs = 6000, 1000.0
    t = np.arange(n) / fs + 0.25
    k = np.arange(n)
    x = {"decay": np.sin(k / 9.0) * np.exp(-k / 700.0) * (k > 300),
         "ends_outside": np.sin(k / 9.0) * (1 + k / 1000.0),
         "zero": np.zeros(n),
         "below_floor": 1e-4 * np.sin(k / 9.0)}[case]
    settling = Settling(mt.SETTLING_REL_BAND, mt.SETTLING_FLOOR_M_S2)
    for a, b in chunks_of(n, rng):
        settling.add(t[a:b], x[a:b])
    want = float(mt.settling_time(t, x, abs_floor=mt.SETTLING_FLOOR_M_S2, t_start_s=0.5)) if np.any(x) else 0.0
    assert settling.value(0.5) == pytest.approx(want, rel=1e-12)
    assert settling.held < n // 10  # the staircase of the decay, not the record
    if case == "decay":
        assert 0 < want < math.inf
    if case == "ends_outside":
        assert want == math.inf


def test_trace_keeps_every_bucket_minimum_and_maximum():
    rng = np.random.default_rng(2)
    n, bucket = 10_007, 8
    t, y = np.arange(n) * 1e-3, rng.standard_normal(n)
    trace = Trace(bucket)
    for a, b in chunks_of(n, rng):
        trace.add(t[a:b], y[a:b])
    tp, yp = trace.points()
    assert tp.size == 2 * math.ceil(n / bucket) and np.all(np.diff(tp) >= 0)
    full = (n // bucket) * bucket
    blocks = y[:full].reshape(-1, bucket)
    pairs = yp[: 2 * blocks.shape[0]].reshape(-1, 2)
    np.testing.assert_array_equal(np.sort(pairs, axis=1), np.column_stack([blocks.min(1), blocks.max(1)]))
    assert yp.max() == y.max() and yp.min() == y.min()


@pytest.mark.parametrize("seconds", [7.0, 43.0])  # shorter than one 10 s segment, and several
def test_welch_stream_equals_acceleration_psd(seconds):
    rng = np.random.default_rng(4)
    fs = 100.0
    x = rng.standard_normal(int(seconds * fs))
    welch = WelchStream(fs)
    for a, b in chunks_of(x.size, rng):
        welch.add(x[a:b])
    f, p = welch.psd()
    f_want, p_want = mt.acceleration_psd(x, fs, segment_s=min(10.0, x.size / fs))
    np.testing.assert_array_equal(f, f_want)
    np.testing.assert_allclose(p, p_want, rtol=1e-9, atol=0)
