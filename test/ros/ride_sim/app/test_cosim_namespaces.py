"""Several vehicles in one ROS domain: two namespaced runs at once, each isolated.

Two ``cosim.run`` in the same domain at the same time (threads), in the namespaces ``car1`` and
``car2`` with different controllers, so that a message of one car in the other's bag would show
(in the counts, the run configuration and the physics). A third node in the same domain sees
both cars' topics in the graph, as ``ros2 topic list`` would.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import yaml

from ride_sim.analysis.rundata import load_run
from ride_sim.app import cosim
from ride_sim.bagio import BagReader
from ride_sim.bagio.layout import NAMESPACE_KEY
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.core.runconfig import RunConfig
from ride_sim.wire import topics as itf
from ride_controller import controller_for_run
from ride_road import road_for_run
from timing import LOCKSTEP_WATCHDOG_S

pytestmark = pytest.mark.ros

CARS = {
    # different controllers and roads: the two cars' messages differ in every stream
    "car1": RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed",
                      duration_s=1.0, watchdog_timeout_s=LOCKSTEP_WATCHDOG_S),
    "car2": RunConfig(model="quarter_car", road="iso8608_C", controller="skyhook",
                      duration_s=1.2, watchdog_timeout_s=LOCKSTEP_WATCHDOG_S),
}


def offline_outputs(config: RunConfig):
    model = config.build_model()
    result = simulate(model, road_for_run(config), controller_for_run(config, model),
                      duration_s=config.duration_s, rate_hz=config.rate_hz,
                      actuator_delay_steps=config.actuator_delay_steps,
                      tyre_lift_off=config.tyre_lift_off, bump_stops=config.bump_stops)
    return model, result


def car_topics(namespace: str) -> set[str]:
    """Every topic of the table as a node in ``/namespace`` of a namespaced run names it."""
    return {f"/{namespace}{t.name}" for t in itf.TOPICS}


@pytest.fixture(scope="module")
def two_cars(tmp_path_factory):
    """Both runs, started together in one domain; and the topic names a third node saw."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from ride_sim.ros.domains import isolate_this_process

    domain = isolate_this_process()
    root = tmp_path_factory.mktemp("namespaces")
    outcomes: dict[str, object] = {}

    def run(name: str) -> None:
        try:
            outcomes[name] = cosim.run(CARS[name], root / name, progress=False,
                                       domain_id=domain, namespace=name,
                                       log_dir=root / f"{name}_logs")
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            outcomes[name] = exc

    threads = [threading.Thread(target=run, args=(name,), daemon=True) for name in CARS]
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    seen: set[str] = set()
    both_at_once = False
    try:
        node = Node("topic_list", context=context)
        for thread in threads:
            thread.start()
        wanted = car_topics("car1") | car_topics("car2")
        # a snapshot of the graph, as `ros2 topic list` takes one, until both cars are in it
        while any(t.is_alive() for t in threads):
            names = {name for name, _types in node.get_topic_names_and_types()}
            seen |= names
            if wanted <= names:
                both_at_once = True
                break
            time.sleep(0.05)
        for thread in threads:
            thread.join(timeout=600)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return outcomes, seen, both_at_once


def test_a_third_node_sees_both_cars_topics_at_once(two_cars):
    _outcomes, seen, both_at_once = two_cars
    assert both_at_once, sorted(seen)
    # nothing of either run in the root namespace: not the table's names, not /clock
    assert not {t.name for t in itf.TOPICS} & seen, sorted(seen)


@pytest.mark.parametrize("name", sorted(CARS))
def test_each_bag_holds_only_its_own_car_and_equals_its_offline_run(two_cars, name):
    outcomes, _seen, _both = two_cars
    outcome = outcomes[name]
    assert not isinstance(outcome, BaseException), outcome
    config = CARS[name]
    assert outcome.complete, outcome.problems
    # the plant took commands and road samples from its own namespace's nodes only, and
    # rejected none: the other car's controller and road never reached it
    plant = outcome.plant
    assert plant["command_source"] == f"/{name}/controller"
    assert plant["commands_rejected"] == 0 and plant["road_rejected"] == 0
    assert plant["failsafe_steps"] == 0
    with BagReader(outcome.bag) as reader:
        # stored under the root-namespace names, with the namespace in the metadata
        assert set(reader.topics) == {t.name for t in itf.TOPICS}
    metadata = yaml.safe_load((outcome.bag / "metadata.yaml").read_text())
    assert metadata["rosbag2_bagfile_information"]["custom_data"][NAMESPACE_KEY] == f"/{name}"
    # one measurement, one command a step: the other car's would double them
    assert outcome.recorded[itf.SENSORS.name] == config.n_steps
    assert outcome.recorded[itf.COMMANDS.name] == config.n_steps
    assert not outcome.extra and not outcome.short
    run = load_run(outcome.bag)
    assert not run.problems, run.problems
    assert run.document["run"]["controller"] == config.controller
    assert run.document["namespace"] == f"/{name}"
    np.testing.assert_array_equal(np.round(run.t_s * config.rate_hz), np.arange(config.n_steps))
    model, expected = offline_outputs(config)
    np.testing.assert_allclose(run.t_s, expected.t_s, rtol=0, atol=1e-12)
    got = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, got, expected.outputs) < 1e-9
    force = run.output("actuator.suspension.force")  # the controller acted
    assert np.abs(force).max() > 1.0


def test_a_namespaced_runs_parameter_file_reaches_each_nodes_own_section(tmp_path):
    # rcl matches a section `plant:` to /plant only: a namespaced run's file names /car1/plant
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from ride_sim.ros.domains import isolate_this_process

    params = cosim.write_params_file(CARS["car1"], tmp_path / "params.yaml",
                                     {"plant": {"startup_timeout_s": 7.0}}, namespace="/car1")
    domain = isolate_this_process()
    context = Context()
    rclpy.init(args=["plant", "--ros-args", "--params-file", str(params),
                     *itf.namespace_ros_args("/car1")], context=context, domain_id=domain)
    try:
        node = Node("plant", context=context, automatically_declare_parameters_from_overrides=True)
        try:
            assert node.get_fully_qualified_name() == "/car1/plant"
            assert node.get_parameter("startup_timeout_s").value == 7.0  # its own section
            assert node.get_parameter("controller").value == "pid_seed"  # the run's, /**
            assert node.resolve_topic_name(itf.CLOCK.relative) == "/car1/clock"
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_an_external_controller_is_told_the_namespaced_names_and_remaps(tmp_path):
    config = RunConfig(controller="external", duration_s=0.5)
    lines = cosim.attach_lines(config, 42, tmp_path / "params.yaml", namespace="/car1")
    assert lines[0].startswith("read  /car1/ride_sim/sensors ")
    assert lines[1].startswith("write /car1/ride_sim/actuator/commands ")
    assert lines[-1].endswith("-r __ns:=/car1 -r /clock:=/car1/clock")
    root = cosim.attach_lines(config, 42, tmp_path / "params.yaml")
    assert root[0].startswith("read  /ride_sim/sensors ") and "__ns" not in root[-1]
