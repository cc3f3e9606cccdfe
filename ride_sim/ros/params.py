"""Run parameters on a node: declared from :class:`~ride_sim.runconfig.RunConfig`, read back checked.

Every node of a run declares the same parameters, so one ROS 2 parameter file (``/**:``
section, see ``config/run/default.yaml``) configures them all.
"""

from __future__ import annotations

from typing import Any, Mapping

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ..errors import ConfigError
from ..runconfig import RunConfig


def declare_run_parameters(node: Node, extra: Mapping[str, Any] | None = None) -> tuple[RunConfig, dict[str, Any]]:
    """Declare the run parameters (and ``extra`` node-specific ones); return their values."""
    defaults = RunConfig().ros_parameters()
    # dynamic typing: `rate_hz:=1000` (an int) is as good as 1000.0; RunConfig checks the values
    loose = ParameterDescriptor(dynamic_typing=True)
    for name, default in {**defaults, **(extra or {})}.items():
        node.declare_parameter(name, default, loose)
    values = {name: node.get_parameter(name).value for name in defaults}
    source = f"parameters of node {node.get_name()}"
    try:
        config = RunConfig.from_mapping(values, source=source)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc), source=source) from None
    extras = {name: node.get_parameter(name).value for name in (extra or {})}
    return config, extras
