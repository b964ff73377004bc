# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Your own controller on the actuator contract (docs/topic_contract.md), in plain rclpy.

A proportional position loop to ``--target`` rad: it answers every ``encoder`` sample with a
``valve/command`` stamped like it (the sample grid), streams for ``--settle`` s so that the
actuator sees a live controller, arms the valve (``valve/arm``), runs ``--duration`` s, then
disarms and exits 0 (1 if arming was refused). Run it beside the simulated plant in real
time, or the valve driver on a rig (with a low ``valve_limit`` first):

    plant_node --ros-args -r __ns:=/ehs -p mode:=realtime &
    python examples/own_controller.py --target 0.2 --ros-args -r __ns:=/ehs
"""

import argparse
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool


class OwnController(Node):
    def __init__(self, target: float, gain: float, limit: float) -> None:
        super().__init__('own_controller')
        self.target, self.gain, self.limit = target, gain, limit
        self.samples, self.theta = 0, float('nan')
        self.command = self.create_publisher(JointState, 'valve/command', 10000)
        self.create_subscription(JointState, 'encoder', self.on_encoder, 10000)
        self.arm = self.create_client(SetBool, 'valve/arm')

    def on_encoder(self, sample: JointState) -> None:
        self.theta, self.samples = sample.position[0], self.samples + 1
        u = max(-self.limit, min(self.limit, self.gain * (self.target - self.theta)))
        self.command.publish(JointState(header=sample.header, name=['servo_valve'], effort=[u]))

    def set_armed(self, on: bool) -> bool:
        self.arm.wait_for_service(timeout_sec=10.0)
        future = self.arm.call_async(SetBool.Request(data=on))
        rclpy.spin_until_future_complete(self, future, timeout_sec=10.0)
        reply = future.result()
        ok = reply is not None and reply.success
        self.get_logger().info(f'valve/arm {on}: {"accepted" if ok else "refused"}')
        return ok


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    for name, default in (('target', 0.2), ('gain', 20.0), ('limit', 2.0)):  # rad, V/rad, V
        parser.add_argument(f'--{name}', type=float, default=default)
    for name, default in (('settle', 1.0), ('duration', 3.0)):  # s
        parser.add_argument(f'--{name}', type=float, default=default)
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=['own_controller', *ros_args])
    node = OwnController(args.target, args.gain, args.limit)
    end = time.monotonic() + args.settle
    while time.monotonic() < end or node.samples == 0:  # stream first: the actuator wants it
        rclpy.spin_once(node, timeout_sec=0.1)
    armed = node.set_armed(True)
    end = time.monotonic() + args.duration
    while armed and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.set_armed(False)
    node.get_logger().info(f'theta = {node.theta:.4f} rad after {node.samples} samples')
    node.destroy_node()
    rclpy.shutdown()
    return 0 if armed else 1


if __name__ == '__main__':
    raise SystemExit(main())
