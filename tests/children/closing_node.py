import ctypes
import sys
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String

from rths_msgs_py.runtime.ros import LATCHED_QOS, run_node, wait_until_acked

HOW, END = sys.argv[1], Path(sys.argv[2])  # how to close; the run ends when END exists


class Closing(Node):
    def __init__(self, loop):
        super().__init__('closing')
        self._pub = self.create_publisher(String, 'rths_close_test', LATCHED_QOS)
        self.finished = Future()
        self._matched = False
        self.create_timer(0.01, self._publish)
        print('up', flush=True)

    def _publish(self):
        self._pub.publish(String(data='x' * 1000))
        if not self._matched and self._pub.get_subscription_count() > 0:
            self._matched = True
            print('matched', flush=True)
        if END.exists() and not self.finished.done():
            self.finished.set_result(0)

    def close(self):
        print('closing', flush=True)
        if HOW == 'acks':
            wait_until_acked(self, [self._pub], timeout_s=60.0)  # the close's budget wins
        elif HOW == 'hang':
            time.sleep(60.0)  # a close that hangs

    def destroy_node(self):
        if HOW == 'hang_in_destroy':  # a DDS teardown that hangs in C, holding the GIL
            ctypes.PyDLL(None).sleep(60)
        super().destroy_node()


sys.exit(run_node(Closing))
