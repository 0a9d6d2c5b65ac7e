import contextlib
import sys

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from rths_msgs_py.contract import TOPIC_COMMAND, TOPIC_DESIRED
from rths_msgs_py.runtime.ros import LOOP_QOS, ReadinessAnnouncer

STOP_AT = int(sys.argv[1])


class Fake(Node):
    # a compensator that forwards the desired displacement, then goes silent (a hung node)
    def __init__(self):
        super().__init__('compensator')
        self.pub = self.create_publisher(JointState, TOPIC_COMMAND, LOOP_QOS)
        self.sub = self.create_subscription(JointState, TOPIC_DESIRED, self.on_desired, LOOP_QOS)
        self.n = 0
        self.ready = ReadinessAnnouncer(
            self, publishers=[(self.pub, 2)], subscriptions=[(self.sub, 1)]
        )

    def on_desired(self, msg):
        if self.n < STOP_AT:
            self.pub.publish(msg)
        self.n += 1


rclpy.init()
node = Fake()
with contextlib.suppress(Exception):  # its stop signal ends the spin however it comes
    rclpy.spin(node)
