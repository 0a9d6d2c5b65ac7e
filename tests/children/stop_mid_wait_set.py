import sys
import threading

import rclpy.executors
from rclpy.node import Node

from rths_msgs_py.runtime.ros import run_node

real, shut = rclpy.executors._rclpy, threading.Event()


class Between:
    def __getattr__(self, name):
        return getattr(real, name)

    def WaitSet(self, *args):  # noqa: N802 - rclpy's name, which it stands in for
        if shut.is_set():
            args[-1].shutdown()  # the wait set's context handle
        return real.WaitSet(*args)


rclpy.executors._rclpy = Between()


class Ticking(Node):
    def __init__(self, loop=None):
        super().__init__('ticking')
        self.create_timer(0.2, lambda: None)  # the executor builds its wait set again
        threading.Timer(1.0, shut.set).start()

    def close(self):
        pass


sys.exit(run_node(Ticking))
