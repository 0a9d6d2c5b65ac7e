import contextlib
import sys

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from rths_msgs_py.contract import TOPIC_COMMAND, TOPIC_MEASURED, LoopSample
from rths_msgs_py.runtime.ros import LOOP_QOS, ReadinessAnnouncer, from_joint_state, to_joint_state

FAIL_AT = int(sys.argv[1])


class Fake(Node):
    # an actuator whose force sensor reads nan from one step on (the run must stop there)
    def __init__(self):
        super().__init__('actuator_sim')
        self.pub = self.create_publisher(JointState, TOPIC_MEASURED, LOOP_QOS)
        self.sub = self.create_subscription(JointState, TOPIC_COMMAND, self.on_command, LOOP_QOS)
        self.ready = ReadinessAnnouncer(
            self, publishers=[(self.pub, 2)], subscriptions=[(self.sub, 1)]
        )

    def on_command(self, msg):
        s = from_joint_state(msg, 1024.0)
        force = 1.403e6 * s.position if s.step < FAIL_AT else float('nan')
        self.pub.publish(
            to_joint_state(
                LoopSample(step=s.step, position=s.position, velocity=0.0, effort=force), 1024.0
            )
        )


rclpy.init()
node = Fake()
with contextlib.suppress(Exception):  # its stop signal ends the spin however it comes
    rclpy.spin(node)
