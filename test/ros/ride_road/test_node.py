"""ride_road.node and ride_controller.node in-process (isolated domain): their writers' QoS and
what they publish after their summary."""

from __future__ import annotations

import threading

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture()
def make_node():
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ride_sim.ros.domains import isolate_this_process

    made = []
    domain = isolate_this_process()
    context = Context()
    rclpy.init(context=context, domain_id=domain)

    def make(cls, **values):
        params = [Parameter("model", value="quarter_car"), Parameter("controller", value="pid_seed"),
                  Parameter("duration_s", value=1.0), Parameter("expect_recorder", value=False)]
        params += [Parameter(k, value=v) for k, v in values.items()]
        node = cls(context=context, parameter_overrides=params)
        made.append(node)
        return node

    yield make
    for node in made:
        node.destroy_node()
    rclpy.shutdown(context=context)


@pytest.mark.parametrize("mode, history", [("lockstep", "KEEP_ALL"), ("realtime", "KEEP_LAST")])
def test_the_loop_nodes_writers_are_keep_all_in_lockstep_and_keep_last_in_realtime(make_node, mode, history):
    # realtime: a recorder starved on a loaded machine must not hold the commands or the road back
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy

    from ride_controller.node import ControllerNode
    from ride_road.node import RoadNode
    from ride_sim.ros.qos import PEER_STREAM_DEPTH

    for node in (make_node(RoadNode, mode=mode), make_node(ControllerNode, mode=mode)):
        qos = node.pub.qos_profile
        assert qos.history == getattr(HistoryPolicy, history)
        assert qos.reliability == ReliabilityPolicy.RELIABLE
        if history == "KEEP_LAST":
            assert qos.depth == PEER_STREAM_DEPTH


def test_a_road_publishes_nothing_after_its_summary_counts_are_taken(make_node):
    # a starved road spinning to deliver its last messages still receives late /clock messages:
    # answering them would put road messages in the bag that its summary does not count
    from ride_road.node import RoadNode
    from ride_sim.wire import cdr

    road = make_node(RoadNode, mode="realtime")
    road.on_clock(cdr.clock_cdr(0))
    published = road.messages
    assert published > 0
    road.summarised = True
    road.on_clock(cdr.clock_cdr(500_000_000))  # half the run later: more samples would be due
    assert road.messages == published
    assert road.clocks_received == 2


def test_a_road_starts_only_once_its_clock_reader_has_matched_the_plants_writer(make_node):
    # the road follows /clock: a /clock the plant sends before this reader has matched is lost,
    # and the road would then wait for good; its road readers alone are not enough
    import time

    import rclpy
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory

    from ride_road.node import RoadNode
    from ride_sim.wire import topics as itf
    from ride_sim.ros.qos import PEER_STREAM_QOS, STREAM_QOS

    road = make_node(RoadNode, mode="lockstep")
    stand_in = rclpy.create_node("plant_stand_in", context=road.context)
    reader = stand_in.create_subscription(JointTrajectory, itf.ROAD.name, lambda m: None, STREAM_QOS)

    def settle(done):
        end = time.monotonic() + 10.0
        while not done() and time.monotonic() < end:
            time.sleep(0.01)
        return done()

    assert settle(lambda: road.pub.get_subscription_count() >= 1)  # (expect_recorder false: the plant's alone)
    assert not road.peers_ready()
    assert any("/clock" in m and "plant" in m for m in road.missing_peers()), road.missing_peers()
    clock = stand_in.create_publisher(Clock, itf.CLOCK.name, PEER_STREAM_QOS)
    assert settle(road.peers_ready), road.missing_peers()
    stand_in.destroy_publisher(clock)
    stand_in.destroy_subscription(reader)
    stand_in.destroy_node()


# -- the plant's run configuration must be this node's --------------------------------------------

def _plant_stand_in(context, run_config_text: str):
    """A stand-in plant: reads the road, publishes /clock and the latched run configuration."""
    import rclpy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory

    from ride_sim.ros.qos import LATCHED_QOS, PEER_STREAM_QOS, STREAM_QOS
    from ride_sim.wire import topics as itf

    node = rclpy.create_node("plant", context=context)
    node.create_subscription(JointTrajectory, itf.ROAD.name, lambda m: None, STREAM_QOS)
    node.create_publisher(Clock, itf.CLOCK.name, PEER_STREAM_QOS)
    config = node.create_publisher(String, itf.RUN_CONFIG.name, LATCHED_QOS)
    config.publish(String(data=run_config_text))
    return node


def _plants_config(**changes) -> str:
    from dataclasses import replace

    from ride_sim.core.runconfig import RunConfig, dump_document

    # the make_node fixture's run, with the plant's changes
    mine = RunConfig(model="quarter_car", controller="pid_seed", duration_s=1.0)
    return dump_document({"run": replace(mine, **changes).to_mapping()})


def _spin_until(executor, done, timeout_s=20.0):
    import time

    end = time.monotonic() + timeout_s
    while not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_a_road_refuses_a_plant_whose_run_configuration_differs(make_node):
    from ride_road.node import RoadNode, _run
    from ride_sim.core.errors import ConfigError
    from ride_sim.ros import runtime

    road = make_node(RoadNode, mode="lockstep")
    plant = _plant_stand_in(road.context, _plants_config(rate_hz=500.0, model_set=["parameters.x=1"]))
    executor = runtime.make_executor("single", road.context)
    executor.add_node(road)
    executor.add_node(plant)
    stop = runtime.StopFlag()
    give_up = threading.Timer(60.0, stop.set, args=("the test's time limit",))  # a broken check: fail, not hang
    give_up.start()
    try:
        with pytest.raises(ConfigError) as err:
            _run(road, executor, stop)
    finally:
        give_up.cancel()
        stop.restore()
        executor.shutdown()
        plant.destroy_node()
    message = str(err.value)
    assert message.startswith("road: ") and "\n" not in message
    assert "in model_set, rate_hz" in message and "plant 500.0, this node 1000.0" in message
    # and a /clock after that publishes nothing more
    from ride_sim.wire import cdr

    published = road.messages
    road.on_clock(cdr.clock_cdr(500_000_000))
    assert road.messages == published


def test_a_road_runs_with_a_plant_whose_configuration_differs_only_in_what_is_not_physics(make_node):
    from ride_road.node import RoadNode
    from ride_sim.ros import runtime

    road = make_node(RoadNode, mode="lockstep")
    plant = _plant_stand_in(road.context, _plants_config(run_id="another name", mode="lockstep",
                                                         state_block_samples=10))
    executor = runtime.make_executor("single", road.context)
    executor.add_node(road)
    executor.add_node(plant)
    try:
        assert _spin_until(executor, lambda: road.plant_config.received)
    finally:
        executor.shutdown()
        plant.destroy_node()
    assert road.plant_config.problem is None


def test_a_controller_refuses_a_plant_whose_run_configuration_differs(make_node):
    from ride_controller.node import ControllerNode, _run
    from ride_sim.ros import runtime

    controller = make_node(ControllerNode, mode="lockstep")
    plant = _plant_stand_in(controller.context, _plants_config(actuator_delay_steps=2))
    executor = runtime.make_executor("single", controller.context)
    executor.add_node(controller)
    executor.add_node(plant)
    stop = runtime.StopFlag()
    give_up = threading.Timer(60.0, stop.set, args=("the test's time limit",))  # a broken check: fail, not hang
    give_up.start()
    try:
        code = _run(controller, executor, stop)
    finally:
        give_up.cancel()
        stop.restore()
        executor.shutdown()
        plant.destroy_node()
    assert code == 2
    assert "in actuator_delay_steps (actuator_delay_steps: plant 2, this node 1)" in controller.error
