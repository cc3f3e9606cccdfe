"""ride_sim.app.limits: the estimates (steps, memory, disk, bag size) and the refusals, no ROS."""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
import pytest

from ride_sim.app import limits
from ride_sim.core.errors import ConfigError

DiskUsage = namedtuple("DiskUsage", "total used free")


def test_human_bytes_and_counts():
    assert limits.human_bytes(512) == "512 bytes"
    assert limits.human_bytes(2.07e3) == "2.07 kB"
    assert limits.human_bytes(41.4e9) == "41.4 GB"
    assert limits.human_bytes(2.07e15) == "2.07 PB"
    assert limits.human_bytes(math.inf) == "inf bytes"


def test_steps_are_counted_without_building_them():
    assert limits.check_steps(5.0, 1000.0) == 5000
    with pytest.raises(ConfigError) as err:
        limits.check_steps(1e9, 1000.0)
    text = str(err.value)
    assert "--duration 1e+09 s at --rate 1000 Hz" in text and "1e+12 steps" in text and "--allow-large" in text
    assert limits.check_steps(1e5, 1000.0, limits.Budget(allow_large=True)) == 100_000_000
    with pytest.raises(ConfigError, match="cannot be counted") as err:  # no flag lifts that
        limits.check_steps(1e300, 1e300, limits.Budget(allow_large=True))
    assert "--allow-large" not in str(err.value)


def test_budget_defaults_follow_the_module_constants(monkeypatch):
    monkeypatch.setattr(limits, "MAX_STEPS", 10)
    assert limits.Budget().max_steps == 10
    with pytest.raises(ConfigError, match="more than the limit of 10 steps"):
        limits.check_steps(1.0, 100.0)


def test_simulate_memory_estimate_matches_the_engine_arrays():
    # quarter car: 4 inputs, 49 outputs, one contact; U and Y dominate
    est = limits.simulate_memory_bytes(1_000_000, 4, 49, 1)
    assert 8 * 1_000_000 * (4 + 49) < est < 2 * 8 * 1_000_000 * (4 + 49)


def test_memory_beyond_what_the_machine_has_is_refused_even_when_allowed(monkeypatch):
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 1_000_000_000)
    with pytest.raises(ConfigError) as err:
        limits.check_memory(5e9, limits.Budget(allow_large=True), key="--duration 1 s", what="the run")
    assert "5 GB" in str(err.value) and "1 GB available" in str(err.value) and "--allow-large" not in str(err.value)
    with pytest.raises(ConfigError, match="limit of 100 MB; --allow-large lifts the limit"):
        limits.check_memory(0.5e9, limits.Budget(max_memory_bytes=1e8), key="k", what="the run")
    limits.check_memory(0.5e9, limits.Budget(allow_large=True, max_memory_bytes=1e8), key="k", what="the run")


def test_simulate_checks_the_out_file_against_the_free_disk(monkeypatch, tmp_path):
    monkeypatch.setattr(limits.shutil, "disk_usage", lambda p: DiskUsage(10**12, 10**12 - 10**8, 10**8))
    with pytest.raises(ConfigError) as err:
        limits.check_simulate(1000.0, 1000.0, n_inputs=4, n_outputs=49, n_contacts=1,
                              out=tmp_path / "sub" / "x.npz", budget=limits.Budget(allow_large=True))
    text = str(err.value)
    assert "--out" in text and ".npz" in text and str(tmp_path) in text and "free" in text
    # small enough: passes
    assert limits.check_simulate(1.0, 1000.0, n_inputs=4, n_outputs=49, n_contacts=1, out=tmp_path / "x.npz") == 1000


def test_actuator_delay_longer_than_the_run_or_too_large_a_loop():
    with pytest.raises(ConfigError, match=r"--actuator-delay 1000000: longer than the run \(5,000 steps\)"):
        limits.check_delay(1_000_000, 5000, None)
    order = limits.loop_order(14, 2, 1, 100_000)
    assert order == 100_016
    with pytest.raises(ConfigError) as err:
        limits.check_delay(100_000, 1e7, order)
    assert "100,016 states" in str(err.value)
    limits.check_delay(1, 5000, limits.loop_order(14, 2, 1, 1))  # the usual case passes
    # passive: no loop is built, only the run's length counts
    assert limits.loop_order(14, 0, 0, 10**6) == 14


def test_delay_check_for_a_model_before_its_controller_is_built():
    model = type("M", (), {"n_dof": 7, "actuators": [object()]})()
    limits.check_delay_for_model(model, "passive", 4000, 5000)  # passive: no loop built
    with pytest.raises(ConfigError, match="closed loop has 4,014 states"):
        limits.check_delay_for_model(model, "pid_seed", 4000, 5000)
    limits.check_delay_for_model(model, "pid_seed", 4000, 5000, limits.Budget(allow_large=True))


def test_topic_sizes_are_the_exact_cdr_sizes():
    from ride_sim.wire.cdr import JointStateEncoder

    names = ["wheel.z", "body.z", "seat.z"]
    encoder = JointStateEncoder(names, ("position", "velocity", "effort"))
    raw = encoder.encode(123, *(np.zeros(3),) * 3)
    assert limits.joint_state_bytes(names, ("position", "velocity", "effort")) == len(raw)


def _quarter_car_topics():
    from ride_sim.core.model import load_model
    from ride_sim.core.runconfig import default_sensors
    from ride_sim.wire.topics import outputs_topic_names

    model = load_model("quarter_car")
    return model, limits.stream_topics(
        dof_names=list(model.dof_names), outputs_names=outputs_topic_names(model), sensor_names=default_sensors(model),
        contact_names=[c.name for c in model.contacts], actuator_names=["suspension"])


def test_bag_estimate_is_close_to_a_written_bag(tmp_path):
    """The estimate against a real mcap bag written with messages of those sizes."""
    from ride_sim.bagio import BagWriter

    _, topics = _quarter_car_topics()
    steps = 2000
    types = {"/clock": "rosgraph_msgs/msg/Clock"}
    with BagWriter(tmp_path / "bag", "mcap") as bag:
        for k in range(steps):
            for t in topics:
                msgtype = types.get(t.name, "sensor_msgs/msg/JointState")
                if t.name == "/clock":
                    raw = b"\x00\x01\x00\x00" + k.to_bytes(4, "little") + bytes(4)
                else:
                    raw = bytes(t.message_bytes)  # exact size (content does not matter to the storage)
                bag.write(t.name, msgtype, k * 1_000_000, raw)
    size = sum(p.stat().st_size for p in (tmp_path / "bag").iterdir() if p.suffix == ".mcap")
    estimate = limits.bag_bytes(steps, topics, "mcap") - 1e6  # without the fixed part
    assert 0.8 * size < estimate < 1.5 * size, (size, estimate)


def test_bag_beyond_the_free_disk_is_refused_with_the_estimate(monkeypatch, tmp_path):
    _, topics = _quarter_car_topics()
    monkeypatch.setattr(limits.shutil, "disk_usage", lambda p: DiskUsage(10**12, 10**12 - 5 * 10**9, 5 * 10**9))
    with pytest.raises(ConfigError) as err:
        limits.check_bag(5_000_000, topics, tmp_path / "new" / "bag", budget=limits.Budget(allow_large=True))
    text = str(err.value)
    assert "--bag" in text and "5,000,000 steps" in text and "GB" in text and "free in" in text
    assert "--allow-large" not in text  # the disk is what it is
    with pytest.raises(ConfigError, match="after .* for the runs before it"):
        limits.check_bag(100_000, topics, tmp_path / "b2", reserved=4.9e9)
    assert limits.check_bag(1000, topics, tmp_path / "b3") > 1e6


def test_bag_over_the_budget_names_the_flag(tmp_path):
    _, topics = _quarter_car_topics()
    with pytest.raises(ConfigError, match="limit of 1 MB; --allow-large lifts the limit"):
        limits.check_bag(10_000, topics, tmp_path / "bag", budget=limits.Budget(max_bag_bytes=1e6))


def test_existing_ancestor_and_free_disk(tmp_path):
    assert limits.existing_ancestor(tmp_path / "a" / "b" / "c") == tmp_path
    free, where = limits.free_disk_bytes(tmp_path / "a" / "b")
    assert where == tmp_path and free > 0


def test_the_disk_reserve_scales_with_a_small_file_system_and_the_refusal_states_it(monkeypatch, tmp_path):
    """issue 30, item 7: an empty 8 MiB tmpfs was '0 bytes free' (a hidden 64 MiB reserve)."""
    _, topics = _quarter_car_topics()
    mib = 1024**2
    monkeypatch.setattr(limits.shutil, "disk_usage", lambda p: DiskUsage(8 * mib, 0, 8 * mib))
    assert limits.disk_reserve_bytes(8 * mib) == int(0.8 * mib)
    assert limits.check_bag(500, topics, tmp_path / "small") < 3e6  # fits: 8 MiB less 0.8 MiB
    with pytest.raises(ConfigError) as err:
        limits.check_bag(30_000, topics, tmp_path / "big")
    text = str(err.value)
    assert f"8.39 MB free in {tmp_path}, less a reserve of 839 kB kept free" in text and "a tenth" in text
    monkeypatch.setattr(limits.shutil, "disk_usage", lambda p: DiskUsage(10**12, 10**12 - 50 * mib, 50 * mib))
    assert limits.disk_reserve_bytes(10**12) == limits.DISK_RESERVE_BYTES
    with pytest.raises(ConfigError, match=r"52.4 MB free in .*, less a reserve of 64 MiB kept free"):
        limits.check_bag(500, topics, tmp_path / "small")  # 50 MiB free, all of it in the reserve
