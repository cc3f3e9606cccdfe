#!/usr/bin/env python3
"""A minimal external controller for ride_sim, written from docs/CONTROLLER_INTERFACE.md alone.

Skyhook damping on one actuator: force = -gain * (vertical velocity of the sprung body), so the
actuator pushes against the body's motion as a damper hooked to the sky would. Plain rclpy and
standard messages; nothing from ride_sim is imported.

    export ROS_DOMAIN_ID=<the run's> ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    python examples/external_controller.py --ros-args -p gain_n_s_m:=2500.0 -p mode:=lockstep

Parameters: ``gain_n_s_m`` (2500.0), ``actuator`` (suspension), ``velocity_sensor``
(body.z.vel), ``mode`` (lockstep or realtime: keep every measurement, or only the newest). It
exits once the plant's sensor topic has no publisher any more, or on Ctrl-C.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

# relative: in the node's namespace (/ride_sim/... in the root; /car1/ride_sim/... with
# --ros-args -r __ns:=/car1, the namespace of a run started with ride-sim run --namespace car1)
SENSORS = "ride_sim/sensors"
COMMANDS = "ride_sim/actuator/commands"


def skyhook_force(body_velocity_m_s: float, gain_n_s_m: float) -> float:
    """The control law: force (N, positive extending the actuator) from the body's velocity (m/s, up)."""
    return -gain_n_s_m * body_velocity_m_s


class SkyhookController(Node):
    def __init__(self):
        super().__init__("external_skyhook")
        self.gain = self.declare_parameter("gain_n_s_m", 2500.0).value
        self.actuator = self.declare_parameter("actuator", "suspension").value
        self.sensor = self.declare_parameter("velocity_sensor", "body.z.vel").value
        realtime = self.declare_parameter("mode", "lockstep").value == "realtime"
        # best effort in: this controller can never hold the plant back; reliable out, keep-last
        # in realtime so that a starved recorder cannot hold the commands back either
        sensors_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if realtime else 1000,
                                 reliability=ReliabilityPolicy.BEST_EFFORT)
        commands_qos = (QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
                        if realtime else QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
        self.pub = self.create_publisher(JointState, COMMANDS, commands_qos)
        self.sub = self.create_subscription(JointState, SENSORS, self.on_sensors, sensors_qos)
        self.answered = 0
        self.get_logger().info(f"skyhook {self.gain:g} N s/m on '{self.actuator}' from '{self.sensor}'")

    def on_sensors(self, msg: JointState) -> None:
        if self.sensor not in msg.name:
            self.get_logger().error(f"'{self.sensor}' is not among the sensors: {', '.join(msg.name)}")
            return
        velocity = msg.position[msg.name.index(self.sensor)]
        command = JointState()
        command.header = msg.header  # the stamp and the run's token (frame_id) of the measurement answered
        command.name = [self.actuator]
        command.effort = [skyhook_force(velocity, self.gain)]
        self.pub.publish(command)
        self.answered += 1

    def plant_gone(self) -> bool:
        return self.answered > 0 and self.count_publishers(SENSORS) == 0


def main() -> int:
    rclpy.init(args=sys.argv)
    node = SkyhookController()
    try:
        while rclpy.ok() and not node.plant_gone():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.get_logger().info(f"answered {node.answered} measurements")
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
