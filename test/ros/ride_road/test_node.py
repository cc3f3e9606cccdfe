"""ride_road.node and ride_controller.node in-process (isolated domain): their writers' QoS and
what they publish after their summary."""

from __future__ import annotations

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
