"""Property-based: random and malformed messages never crash a node callback.

In-process plant and controller nodes in an isolated domain get random JointStates and random
bytes: a callback never raises, the plant state stays finite, and the controller answers only
measurements its gate accepts, each with one finite force per actuator, stamped like the
measurement. The parser properties are in test/ride_sim/core/test_properties.py.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ride_controller.measurements import MeasurementGate
from ride_sim.core.simtime import stamp_ns

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def nodes():
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ride_controller.node import ControllerNode
    from ride_sim.ros.domains import isolate_this_process
    from ride_sim.ros.plant_node import PlantNode

    domain = isolate_this_process()
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    params = [Parameter("model", value="quarter_car_2dof"), Parameter("controller", value="pid_seed"),
              Parameter("duration_s", value=1000.0), Parameter("expect_recorder", value=False)]
    plant = PlantNode(context=context, parameter_overrides=params)
    controller = ControllerNode(context=context, parameter_overrides=params)
    plant.started = True
    # no timeouts here: a lost road or controller would (rightly) make the plant run every
    # remaining step at once; this test is about what single messages do
    plant.loop.started_wall_s = time.perf_counter()
    plant.loop.roads.timeout_s = plant.loop.commands.watchdog_timeout_s = plant.loop.commands.first_command_timeout_s = 1e9
    controller._ready = True  # no plant subscriber to wait for here
    yield plant, controller
    plant.destroy_node()
    controller.destroy_node()
    rclpy.shutdown(context=context)


names = st.lists(st.sampled_from(["wheel", "suspension", "seat", "body.z.vel", "", "x" * 20]), max_size=3)
floats = st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), max_size=3)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 999_999_999))


def joint_state(name, position, velocity, effort, stamp) -> bytes:
    """The CDR bytes a raw subscription receives (the nodes subscribe raw)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState(name=list(name), position=list(position), velocity=list(velocity), effort=list(effort))
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    return serialize_message(msg)


@SETTINGS
@given(st.lists(st.tuples(st.booleans(), names, floats, floats, floats, stamps), min_size=1, max_size=20))
def test_plant_callbacks_never_raise_and_state_stays_finite(nodes, messages):
    plant, _ = nodes
    for is_road, name, pos, vel, eff, stamp in messages:
        msg = joint_state(name, pos, vel, eff, stamp)
        if is_road:
            plant.on_road(msg)
        else:
            plant.on_command(msg)
        assert np.all(np.isfinite(plant.plant.state))


class _Wire:
    """Stands in for the controller's command publisher: keeps the bytes the node hands it."""

    def __init__(self, topic_name: str):
        self.topic_name = topic_name
        self.sent: list[bytes] = []

    def publish(self, msg: bytes) -> None:
        self.sent.append(bytes(msg))


def _measurements(controller):
    """Random measurements, about half of them well formed for the controller's gate: its
    signals (each once, the needed ones among them) with finite values of any magnitude, stamped
    on the run's step grid; the rest random names, values (NaN and infinities too) and stamps."""
    gate = controller.gate
    signals = sorted(gate.signals)
    extra = st.lists(st.sampled_from(signals), unique=True, max_size=len(signals))
    layout = extra.map(lambda more: list(dict.fromkeys([*gate.needed, *more]))).flatmap(st.permutations)
    finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
    valid = layout.flatmap(lambda layout: st.tuples(
        st.just(layout), st.lists(finite, min_size=len(layout), max_size=len(layout)),
        st.integers(0, gate.n_steps - 1).map(lambda step: divmod(stamp_ns(step, gate.rate_hz), 10**9))))
    return st.lists(st.one_of(valid, st.tuples(names, floats, stamps)), min_size=1, max_size=20)


def test_controller_callback_never_raises_and_answers_only_with_finite_forces(nodes):
    """Every measurement is either rejected (counted by reason) or answered with exactly one
    command: a JointState of the controller's actuators, one finite effort each, stamped with the
    measurement's stamp and carrying its frame_id (the run's token). Each example starts a new
    run (a fresh gate and control law), so that well-formed measurements are answered."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    _, controller = nodes
    law = controller.controller
    actuators = list(law.actuator_names)
    answered = []

    @SETTINGS
    @given(_measurements(controller))
    def check(messages):
        old = controller.gate
        controller.gate = MeasurementGate(signals=old.signals, needed=old.needed, rate_hz=old.rate_hz,
                                          n_steps=old.n_steps)
        law.reset()
        controller.error, controller.tally = None, type(controller.tally)()  # a fresh count
        wire = controller.pub = _Wire(old_pub.topic_name)
        for name, pos, stamp in messages:
            raw = joint_state(name, pos, [], [], stamp)
            rejected, sent = controller.gate.rejected, len(wire.sent)
            controller.on_sensors(raw)
            assert controller.error is None
            if controller.gate.rejected > rejected:
                assert len(wire.sent) == sent  # a rejected measurement is not answered
                continue
            assert len(wire.sent) == sent + 1, "an accepted measurement is answered exactly once"
            command = deserialize_message(wire.sent[-1], JointState)
            assert list(command.name) == actuators
            assert len(command.effort) == len(actuators) and np.all(np.isfinite(command.effort)), command.effort
            assert (command.header.stamp.sec, command.header.stamp.nanosec) == stamp
            assert command.header.frame_id == ""  # the measurement's (this test's run token)
        assert controller.tally.answered == len(wire.sent)
        answered.append(len(wire.sent))

    old_pub = controller.pub
    try:
        check()
    finally:
        controller.pub = old_pub
    assert sum(answered) > 0, "no measurement was ever answered: the property was not exercised"


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(["road", "command", "sensors"]), st.binary(max_size=200)),
                min_size=1, max_size=20))
def test_malformed_bytes_never_crash_a_node_callback(nodes, messages):
    plant, controller = nodes
    for kind, raw in messages:
        controller.error = None
        {"road": plant.on_road, "command": plant.on_command, "sensors": controller.on_sensors}[kind](raw)
        assert np.all(np.isfinite(plant.plant.state))
