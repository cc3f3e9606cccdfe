"""Node parameters as a ROS user meets them: declared as documented, typed, described, read-only,
typos refused (in-process nodes in a domain of their own)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import NODE_PARAMETERS, run_parameters

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def context():
    import rclpy
    from rclpy.context import Context

    from ride_sim.ros.domains import isolate_this_process

    domain = isolate_this_process()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    yield ctx
    rclpy.shutdown(context=ctx)


def make(node_name, context, **overrides):
    from rclpy.parameter import Parameter

    from ride_controller.node import ControllerNode
    from ride_road.node import RoadNode
    from ride_sim.ros.plant_node import PlantNode

    cls = {"plant": PlantNode, "road": RoadNode, "controller": ControllerNode}[node_name]
    overrides.setdefault("controller", "pid_seed")
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return cls(context=context, parameter_overrides=params)


@pytest.mark.parametrize("node_name", ["plant", "road", "controller"])
def test_each_node_declares_what_the_table_says_with_its_own_descriptor(context, node_name):
    from rcl_interfaces.msg import ParameterType

    node = make(node_name, context)
    try:
        declared = {name for name in node._parameters if name not in ("use_sim_time", "start_type_description_service")}
        expected = {p.name for p in run_parameters()} | {p.name for p in NODE_PARAMETERS[node_name]}
        assert declared == expected
        for p in [*run_parameters(), *NODE_PARAMETERS[node_name]]:
            d = node.describe_parameter(p.name)
            assert d.name == p.name  # its own descriptor: `ros2 param describe` shows the right name
            unit = f" [{p.unit}]" if p.unit else ""
            assert d.description == p.description + unit and d.read_only == p.read_only
            assert d.additional_constraints == (p.check.text if p.check is not None else "")
            kind = {"bool": "BOOL", "integer": "INTEGER", "double": "DOUBLE", "string": "STRING",
                    "string array": "STRING_ARRAY"}[p.type]
            assert d.type == getattr(ParameterType, f"PARAMETER_{kind}") and not d.dynamic_typing
    finally:
        node.destroy_node()


def test_the_table_checks_what_the_nodes_take():
    # the table's choices are the ones the nodes can do
    from ride_sim.bagio import STORAGES
    from ride_sim.core.parameters import RECORDER, run_parameter
    from ride_sim.ros import runtime
    from ride_sim.ros.recorder import STAMPS

    own = {p.name: p for p in RECORDER}
    assert own["storage"].check.text == f"one of {', '.join(STORAGES)}"
    assert own["stamp"].check.text == f"one of {', '.join(STAMPS)}"
    assert run_parameter("executor").check.text == f"one of {', '.join(runtime.EXECUTORS)}"


def test_a_nodes_own_parameter_out_of_its_range_is_refused_as_it_is_declared(context):
    with pytest.raises(ConfigError, match="startup_timeout_s: must be a positive number, got -1.0"):
        make("road", context, startup_timeout_s=-1.0)


def test_run_parameters_are_read_only(context):
    from rclpy.parameter import Parameter

    node = make("road", context)
    try:
        result = node.set_parameters([Parameter("rate_hz", value=10.0)])[0]
        assert not result.successful and "read-only" in result.reason.lower()
        assert node.get_parameter("rate_hz").value == 1000.0
    finally:
        node.destroy_node()


def test_an_integer_is_taken_for_a_double_and_a_wrong_type_refused(context):
    node = make("road", context, rate_hz=2000)
    try:
        assert node.config.rate_hz == 2000.0 and node.get_parameter("rate_hz").value == 2000.0
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match="rate_hz.*expected a double"):
        make("road", context, rate_hz="fast")


def test_a_typo_is_refused_naming_the_nearest_and_ros_own_parameters_pass(context):
    with pytest.raises(ConfigError, match=r"modle: unknown parameter \(did you mean 'model'\?\)"):
        make("road", context, modle="quarter_car")
    node = make("road", context, use_sim_time=False)
    node.destroy_node()


def test_a_typo_in_the_parameter_file_exits_2_with_one_line(tmp_path):
    from ride_sim.ros.domains import isolated_ros_env, reserve_domain

    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    modle: half_car\n")
    with reserve_domain() as lease:
        proc = subprocess.run([sys.executable, "-m", "ride_road.node", "--ros-args", "--params-file", str(params)],
                              capture_output=True, text=True, timeout=60,
                              env=isolated_ros_env(domain_id=lease.domain_id))
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "modle" in lines[0] and "'model'" in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize("module", ["ride_sim.ros.plant_node", "ride_road.node", "ride_controller.node"])
def test_help_prints_usage_and_starts_no_node(module):
    proc = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert proc.stdout.startswith("usage: ros2 run ride_sim") and "rate_hz" in proc.stdout


def test_command_line_parameters_are_the_rules_for_every_node():
    from ride_sim.ros.params import command_line_parameters

    argv = ["recorder", "-p", "x:=1", "--ros-args", "--params-file", "f.yaml", "-p", "bag:=/tmp/a",
            "-p", "recorder:stamp:=bag", "--param", "duration_s:=3.0", "-p", "bag:=/tmp/b", "--", "-p", "y:=2"]
    assert command_line_parameters(argv) == {"bag": "/tmp/b", "duration_s": "3.0"}


def test_a_command_line_parameter_that_a_file_overrides_is_named_with_the_rule_that_works():
    from rclpy.parameter import Parameter

    from ride_sim.ros.params import shadowed_command_line_parameters

    argv = ["x", "--ros-args", "--params-file", "f.yaml", "-p", "bag:=/tmp/a", "-p", "rate_hz:=1000",
            "-p", "topics:=[/clock]", "-p", "other:=1", "-p", "take_period_s:=5e-3"]
    declared = {"bag": "", "rate_hz": 1000.0, "topics": ["/clock"], "take_period_s": 0.005}
    lines = shadowed_command_line_parameters(
        "recorder", {"bag": Parameter("bag", value=""), "rate_hz": Parameter("rate_hz", value=1000.0),
                     "topics": Parameter("topics", value=["/clock"]),
                     "take_period_s": Parameter("take_period_s", value=0.005)}, declared, argv)
    assert len(lines) == 1 and lines[0].startswith("-p bag:=/tmp/a does not apply to node recorder")
    assert "-p recorder:bag:=/tmp/a after --params-file" in lines[0]
    assert shadowed_command_line_parameters("recorder", {"bag": Parameter("bag", value="/tmp/a")},
                                            declared, argv) == []


def test_the_recorder_warns_when_the_parameter_file_overrides_its_bag_from_the_command_line(tmp_path):
    """`-p bag:=DIR` after the default parameter file: ROS keeps the file's recorder section, so
    the recorder says so on its console, naming `-p recorder:bag:=DIR`."""
    from ride_sim.core.parameters import parameter_file_text
    from ride_sim.ros.domains import isolated_ros_env, reserve_domain

    params = tmp_path / "default.yaml"
    params.write_text(parameter_file_text())  # config/run/default.yaml
    wanted = tmp_path / "wanted_bag"
    with reserve_domain() as lease:
        proc = subprocess.run([sys.executable, "-m", "ride_sim.ros.recorder", "--ros-args", "--params-file",
                               str(params), "-p", f"bag:={wanted}",
                               "-p", "recorder:max_wall_time_s:=0.5"],
                              capture_output=True, text=True, timeout=60, cwd=tmp_path,
                              env=isolated_ros_env(domain_id=lease.domain_id))
    assert f"-p bag:={wanted} does not apply to node recorder" in proc.stderr, proc.stderr[-2000:]
    assert f"-p recorder:bag:={wanted} after --params-file" in proc.stderr
    assert not wanted.exists()


@pytest.mark.parametrize("text, value", [
    ("abc", "abc"), ("1000", 1000), ("-5", -5), ("0x10", 16), ("010", 8), ("2.5", 2.5),
    ("1e-3", 1e-3), (".5", 0.5), ("5.", 5.0), ("true", True), ("on", True), ("N", False),
    ("'true'", "true"), ('"12"', "12"), ("1e999", "1e999"), ("[/clock, '/a']", ["/clock", "/a"]),
    ("9223372036854775808", 9223372036854775808.0),  # past int64: strtod's
])
def test_a_command_line_value_is_typed_as_rcl_types_it(text, value):
    from ride_sim.ros.params import rcl_value

    got = rcl_value(text)
    assert got == value and type(got) is type(value)


def test_the_rules_that_reach_a_node_are_the_plain_ones_and_its_own_in_order():
    from ride_sim.ros.params import node_command_line_rules

    argv = ["road", "--ros-args", "-p", "rate_hz:=abc", "-p", "road:rate_hz:=2000.0", "-p",
            "plant:rate_hz:=1.0", "-p", "/road:mode:=realtime", "--", "-p", "mode:=x"]
    assert node_command_line_rules(("road", "/road"), argv) == {
        "rate_hz": ["abc", "2000.0"], "mode": ["realtime"]}


def _bad_value_run(module, rule, tmp_path):
    """``module`` started as ``ros2 run`` starts it, with the shipped parameter file and ``rule``."""
    from ride_sim.core.parameters import parameter_file_text
    from ride_sim.ros.domains import isolated_ros_env, reserve_domain

    params = tmp_path / "default.yaml"
    params.write_text(parameter_file_text())  # config/run/default.yaml
    with reserve_domain() as lease:
        return subprocess.run([sys.executable, "-m", module, "--ros-args", "--params-file", str(params),
                               "-p", rule], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                              env=isolated_ros_env(domain_id=lease.domain_id))


NODE_MODULES = {"plant": "ride_sim.ros.plant_node", "road": "ride_road.node",
                "controller": "ride_controller.node", "recorder": "ride_sim.ros.recorder",
                "player": "ride_sim.ros.player"}


@pytest.mark.parametrize("node, rule, words", [
    # a wrong type after a parameter file: rcl drops it without a word (the file's value stays)
    ("plant", "rate_hz:=abc", ["rate_hz", "'abc'", "expected a double"]),
    ("road", "duration_s:=fast", ["duration_s", "'fast'", "expected a double"]),
    ("controller", "sensor_seed:=1.5", ["sensor_seed", "1.5"]),
    ("recorder", "rate_hz:=abc", ["rate_hz", "'abc'"]),  # a run parameter it takes, unused
    ("player", "rate_factor:=fast", ["rate_factor", "'fast'"]),
    # out of range, and a choice that does not exist, as a node's own and a run parameter
    ("plant", "plant:startup_timeout_s:=-1.0", ["startup_timeout_s", "-1.0"]),
    ("road", "rate_hz:=-5", ["rate_hz", "-5"]),
    ("controller", "mode:=fast", ["mode", "'fast'", "lockstep, realtime"]),
    ("recorder", "recorder:storage:=zip", ["storage", "'zip'", "mcap, sqlite3"]),
    ("player", "player:wait_timeout_s:=-2.0", ["wait_timeout_s", "-2.0"]),
])
def test_a_bad_command_line_value_on_any_node_is_one_line_and_exit_2(node, rule, words, tmp_path):
    proc = _bad_value_run(NODE_MODULES[node], rule, tmp_path)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith(f"{node}: error: "), proc.stderr[-2000:]
    assert f"-p {rule.rpartition(':=')[0].rpartition(':')[2]}:=" in lines[0]
    assert all(w in lines[0] for w in words), lines[0]
    assert "Traceback" not in proc.stderr and list(tmp_path.iterdir()) == [tmp_path / "default.yaml"]


@pytest.mark.parametrize("node, params", [
    ("plant", {"plant:startup_timeout_s": 60.0}),
    ("road", {"road:startup_timeout_s": 60.0}),
    ("recorder", {"recorder:max_wall_time_s": 60.0}),
])
def test_use_sim_time_is_read_only_on_a_running_node(node, params, tmp_path):
    # what `ros2 param set /plant use_sim_time true` sends: a SetParameters request to the node's
    # service, here from rclpy's parameter client against the node spinning in its own process
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from ride_sim.ros.params import USE_SIM_TIME_FIXED
    from ride_sim.ros.processes import ProcessGroup

    if node == "recorder":
        params = {**params, "bag": str(tmp_path / "bag")}
    with ProcessGroup(log_dir=tmp_path / "logs") as group:
        group.start_module(node, NODE_MODULES[node], params)
        context = Context()
        rclpy.init(context=context, domain_id=group.domain_id)
        client_node = Node("param_client", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(client_node)
        try:
            client = AsyncParameterClient(client_node, f"/{node}")
            assert client.wait_for_services(timeout_sec=60.0), group[node].stderr_tail()

            def answer(future):
                executor.spin_until_future_complete(future, timeout_sec=30.0)
                assert future.done(), f"no answer from /{node}"
                return future.result()

            for value in (True, False):  # a change, and its present value: both refused
                result = answer(client.set_parameters([Parameter("use_sim_time", value=value)]))
                assert [r.successful for r in result.results] == [False]
                assert result.results[0].reason == USE_SIM_TIME_FIXED
            got = answer(client.get_parameters(["use_sim_time"]))
            assert [v.bool_value for v in got.values] == [False]
        finally:
            executor.shutdown()
            client_node.destroy_node()
            rclpy.shutdown(context=context)
