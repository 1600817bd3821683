"""The ROS 2 transport of the `ros2` backend: an `rclpy` node on its own executor thread.

Importable only where ROS 2 (`rclpy`, `geometry_msgs`, `sensor_msgs`, `nav_msgs`,
`std_msgs`) is installed: `dolly agent --backend ros2` imports it and says so when it
is not. The logic it serves (`robot.agent.ros2`) is tested without ROS.
"""

from __future__ import annotations

import threading
from typing import Any

import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64

from robot.agent.ros2 import ImageFields, Odometry, Ros2Topics, TwistFields, yaw_from_quaternion


class RclpyTransport:
    def __init__(self, topics: Ros2Topics | None = None, node_name: str = "dolly_agent") -> None:
        self.topics = topics or Ros2Topics()
        if not rclpy.ok():
            rclpy.init()
        self.node: Any = Node(node_name)
        topics = self.topics
        self._cmd_vel = self.node.create_publisher(Twist, topics.cmd_vel, 10)
        self._pan = self.node.create_publisher(Float64, topics.pan_command, 10)
        self._tilt = self.node.create_publisher(Float64, topics.tilt_command, 10)
        self._image: ImageFields | None = None
        self._odometry: Odometry | None = None
        self._joints: dict[str, float] = {}
        self.node.create_subscription(Image, topics.image, self._on_image, 2)
        self.node.create_subscription(OdometryMsg, topics.odom, self._on_odometry, 10)
        self.node.create_subscription(JointState, topics.joint_states, self._on_joints, 10)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._executor.spin, name="rclpy", daemon=True)
        self._thread.start()

    def now_s(self) -> float:
        return float(self.node.get_clock().now().nanoseconds) * 1e-9

    def _on_image(self, msg: Any) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self._image = ImageFields(msg.height, msg.width, msg.encoding, msg.step, bytes(msg.data), stamp)

    def _on_odometry(self, msg: Any) -> None:
        q = msg.pose.pose.orientation
        self._odometry = Odometry(
            msg.twist.twist.linear.x,
            msg.twist.twist.angular.z,
            msg.pose.pose.position.x,
            msg.pose.pose.position.y,
            yaw_from_quaternion(q.x, q.y, q.z, q.w),
        )

    def _on_joints(self, msg: Any) -> None:
        names = {self.topics.pan_joint: "pan", self.topics.tilt_joint: "tilt"}
        joints = dict(self._joints)
        for name, position in zip(msg.name, msg.position, strict=False):
            if name in names:
                joints[names[name]] = float(position)
        self._joints = joints

    def publish_twist(self, twist: TwistFields) -> None:
        msg = Twist()
        msg.linear.x = twist.linear_x
        msg.angular.z = twist.angular_z
        self._cmd_vel.publish(msg)

    def publish_turret(self, pan_rad: float, tilt_rad: float) -> None:
        self._pan.publish(Float64(data=pan_rad))
        self._tilt.publish(Float64(data=tilt_rad))

    def latest_image(self) -> ImageFields | None:
        return self._image

    def latest_odometry(self) -> Odometry | None:
        return self._odometry

    def latest_joints(self) -> dict[str, float]:
        return self._joints

    def close(self) -> None:
        self._executor.shutdown()
        self.node.destroy_node()
