"""One co-simulation run as ROS 2 nodes: ``ros2 launch ride_sim ride_sim.launch.py``.

Starts the four nodes of a run (recorder, controller, road, plant), each with
``--params-file`` the installed parameter file (share/ride_sim/config/run/default.yaml, found
through the ament index) or ``params_file:=FILE`` of the same shape, and the launch arguments
over it:

    ros2 launch ride_sim ride_sim.launch.py controller:=pid_seed duration:=2 bag:=out/bags/run1

model, road, controller, mode and duration (``duration_s``, s) are run parameters (every node
reads them); bag is the recorder's folder; namespace puts every node in that namespace, with
``/clock`` remapped to ``/NAMESPACE/clock`` (every topic but ``/clock`` is relative, so several
vehicles can share one ROS domain, each launched with a namespace of its own; the bag holds its
vehicle's topics under their root-namespace names). An argument left empty keeps the parameter
file's value. Values are read as YAML, as ``-p
name:=value`` reads them (``duration:=2`` is a number). Every node exits by itself once the
run is over, and the launch with them; a node that exits with an error (a bad value: one line,
exit code 2) ends the launch, so the others do not wait for it until their start-up timeout.
Needs only launch, launch_ros, ament_index_python and PyYAML: it runs in ros2launch's Python.
"""

from __future__ import annotations

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "ride_sim"
#: the nodes of a run, in the order they start (any order works: each waits for its peers)
NODES = ("recorder", "controller", "road", "plant")
#: launch argument -> (run parameter, what it is)
RUN_ARGUMENTS = {
    "model": ("model", "shipped model name (config/models) or path to a model YAML"),
    "road": ("road", "shipped road name (config/roads) or path to a road YAML"),
    "controller": ("controller", "passive, pid_seed, pid_tuned, skyhook, groundhook, lqr, a "
                                 "controller YAML path, or external (start your own)"),
    "mode": ("mode", "lockstep (deterministic) or realtime (wall-clock rate)"),
    "duration": ("duration_s", "simulated time of the run, s"),
}
KEEP = " ('': the parameter file's)"


def installed_parameter_file() -> str:
    """The parameter file shipped with the package (share/ride_sim/config/run/default.yaml)."""
    return os.path.join(get_package_share_directory(PACKAGE), "config", "run", "default.yaml")


def _value(text: str):
    """A launch argument's text as ``-p name:=value`` reads it (YAML: ``2`` is a number)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _argument(context, name: str) -> str:
    return LaunchConfiguration(name).perform(context).strip()


def _nodes(context):
    """The run's Node actions, from the launch arguments as given (evaluated at launch time)."""
    given = {name: _argument(context, name) for name in (*RUN_ARGUMENTS, "bag")}
    params_file = _argument(context, "params_file") or installed_parameter_file()
    namespace = "/" + _argument(context, "namespace").strip("/")
    # rclpy's time source reads the absolute /clock: each vehicle's clock is its own
    remappings = [("/clock", namespace + "/clock")] if namespace != "/" else []
    run = {param: _value(given[arg]) for arg, (param, _) in RUN_ARGUMENTS.items() if given[arg]}
    actions = []
    for name in NODES:
        own = dict(run)
        if name == "recorder" and given["bag"]:
            own["bag"] = given["bag"]  # as written: a folder named 2024 stays a folder name
        parameters = [params_file] + ([own] if own else [])
        # (a namespace always given, "/" for none: launch_ros then writes the node's own values
        # under its fully qualified name, which wins over the file's sections; under '/**',
        # where it writes them otherwise, the file's node sections would win)
        node = Node(package=PACKAGE, executable=name, name=name, namespace=namespace,
                    output="screen", parameters=parameters, remappings=remappings)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(target_action=node,
                                                          on_exit=_end_on_error)))
    return actions


def _end_on_error(event, context):
    """A node that exits with an error ends the launch (its own line says why)."""
    if event.returncode == 0:
        return None
    what = f"{event.action.name} exited with code {event.returncode}"
    return [LogInfo(msg=f"ride_sim: {what}: ending the run"),
            EmitEvent(event=Shutdown(reason=what))]


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument(
        "params_file", default_value="",
        description="ROS 2 parameter file of the shape of config/run/default.yaml ('': the "
                    "installed one)")]
    arguments += [DeclareLaunchArgument(name, default_value="", description=what + KEEP)
                  for name, (_, what) in RUN_ARGUMENTS.items()]
    arguments += [
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of every node of the run ('': none); "
                                          "/clock is remapped into it"),
        DeclareLaunchArgument("bag", default_value="",
                              description="bag folder the recorder creates ('': the parameter "
                                          "file's; its default is a new "
                                          "ride_sim_YYYY_MM_DD-HH_MM_SS folder in the working "
                                          "directory)"),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_nodes)])
