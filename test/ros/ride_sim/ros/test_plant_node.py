"""ride_sim.ros.plant_node in-process (isolated domain): what reaches the diagnostics topic."""

from __future__ import annotations

import pytest

from ride_sim.ros import runtime

pytestmark = pytest.mark.ros


@pytest.fixture()
def plant():
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ride_sim.ros.domains import isolate_this_process
    from ride_sim.ros.plant_node import PlantNode

    domain = isolate_this_process()
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    params = [Parameter("model", value="quarter_car"), Parameter("controller", value="pid_seed"),
              Parameter("duration_s", value=1.0), Parameter("expect_recorder", value=False)]
    node = PlantNode(context=context, parameter_overrides=params)
    node.started = True
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def diagnostics_published(node, monkeypatch) -> list:
    sent = []
    publish = runtime.publish

    def recording_publish(pub, msg, **kwargs):
        if pub is node.streams.diag:
            sent.append(msg)
        return publish(pub, msg, **kwargs)

    monkeypatch.setattr(runtime, "publish", recording_publish)
    return sent


def test_a_command_rejected_after_the_last_step_is_in_the_diagnostics_before_the_summary(plant, monkeypatch):
    # a command taken after the last published step (the realtime loop's last drain, a rogue
    # that matched late) is counted in the summary, so its fault record must go out too
    from sensor_msgs.msg import JointState
    from rclpy.serialization import serialize_message

    sent = diagnostics_published(plant, monkeypatch)
    forged = JointState(name=["suspension"], effort=[500.0])
    forged.header.stamp.sec = 10 ** 6  # the stamp of no measurement sent
    plant.on_command(serialize_message(forged))
    assert plant.loop.counters.commands_rejected == 1
    plant.finish()
    statuses = [s for msg in sent for s in msg.status]
    assert [s.message for s in statuses] == ["command_rejected", "finished"]
    assert statuses[-1].name == "ride_sim/plant/summary"


def test_steps_per_s_is_the_rate_after_the_first_answer_and_the_wait_for_it_is_reported(plant):
    # lockstep: a controller may answer its first measurement seconds after the start (it holds
    # that answer until it has matched the plant and the recorder); the loop's speed is the
    # rate of the steps after it, and the wait is reported on its own
    import time

    import numpy as np

    from ride_sim.wire.cdr import JointStateEncoder
    from ride_sim.core.simtime import stamp_ns

    loop = plant.loop
    for k in range(loop.n_steps):
        loop.put_road(k, np.zeros(2 * len(loop.roads.contact_names)))
    plant.summary.wall_start = time.perf_counter() - 3.0  # started 3 s ago: the first answer waited that long
    plant.try_step()  # step 0 needs no command (actuator delay 1)
    encoder = JointStateEncoder(["suspension"], ("effort",), frame_id=plant.token)
    answers = 200
    for k in range(answers):
        plant.on_command(encoder.encode(stamp_ns(k, plant.rate), np.array([10.0])))
    plant.finish()
    s = plant.summary.final
    assert s["steps"] == answers + 1 and s["failsafe_steps"] == 0
    assert 3.0 <= s["first_answer_wait_s"] < 3.5
    assert s["wall_s"] >= s["first_answer_wait_s"] + s["stepping_s"] - 1e-6
    # the stepping time excludes the wait (not a wall-clock bound: the machine may be loaded)
    assert 0 < s["stepping_s"] <= s["wall_s"] - s["first_answer_wait_s"] + 1e-6
    # (steps_per_s is rounded to 0.1 from the unrounded stepping time, stepping_s to 1 us: equal
    # within those two roundings, not to the last digit: bench/DESIGN_NOTES.md, "Timings and
    # incidents behind the tests' margins")
    rate = answers / s["stepping_s"]
    assert abs(s["steps_per_s"] - rate) <= 0.05 + rate * 0.5e-6 / s["stepping_s"] + 1e-9


def _plant_on_its_own(tmp_path, controller: str) -> tuple[int, list[int], dict]:
    """The plant and road started as ``ros2 run`` starts them (no recorder, no controller node),
    0.2 s of lockstep; the plant's exit code, the levels of its summary statuses as a subscriber
    of the diagnostics topic got them, and its final JSON line."""
    import json
    import time

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ride_sim.ros.processes import ProcessGroup
    from ride_sim.ros.qos import STREAM_QOS
    from ride_sim.wire import topics as itf

    run = {"model": "quarter_car", "road": "seed_sine_bump", "controller": controller,
           "duration_s": 0.2}
    levels: list[int] = []
    with ProcessGroup(log_dir=tmp_path) as group:
        context = Context()
        rclpy.init(context=context, domain_id=group.domain_id)
        node = Node("summary_watch", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        node.create_subscription(DiagnosticArray, itf.DIAGNOSTICS.name, lambda msg: levels.extend(
            s.level[0] for s in msg.status if s.name == "ride_sim/plant/summary"), STREAM_QOS)
        try:
            group.start_module("road", "ride_road.node", {**run, "road:expect_recorder": False})
            # the road up first: the plant's startup_timeout_s, short here, also bounds its
            # wait for its peers (a busy machine can take longer to start a node than that)
            up = time.monotonic() + 120
            while node.count_publishers(itf.ROAD.name) == 0 and time.monotonic() < up:
                executor.spin_once(timeout_sec=0.05)
            # no controller answers: after the first command's timeout every step is fail-safe
            plant = group.start_module("plant", "ride_sim.ros.plant_node", {
                **run, "plant:expect_recorder": False, "plant:expect_controller": False,
                "plant:startup_timeout_s": 5.0})
            end = time.monotonic() + 180
            while plant.returncode is None and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            code = plant.wait(timeout_s=30).returncode
            final = json.loads(plant.stdout_tail().strip().splitlines()[-1])
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)
    return code, levels, final


def test_a_plant_on_its_own_whose_run_went_fail_safe_exits_1_with_a_warn_summary(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    code, levels, final = _plant_on_its_own(tmp_path, "pid_seed")
    assert final["steps"] == final["n_steps"] and final["failsafe_steps"] > 0, final
    assert code == 1, final
    assert levels == [DiagnosticStatus.WARN[0]]


def test_a_clean_run_of_a_plant_on_its_own_exits_0_with_an_ok_summary(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    code, levels, final = _plant_on_its_own(tmp_path, "passive")
    assert final["steps"] == final["n_steps"] and final["failsafe_steps"] == 0, final
    assert final["all_delivered"] is True and code == 0, final
    assert levels == [DiagnosticStatus.OK[0]]
