import sys
import threading

import rclpy
from rclpy.node import Node
from rclpy.task import Future

HOW, AFTER_S = sys.argv[1], float(sys.argv[2])


class Quiet(Node):
    def __init__(self, loop=None):
        super().__init__('quiet')
        if HOW == 'run_master':
            self.finished = Future()  # with close(): a RunMaster, spun until it completes
        threading.Timer(AFTER_S, self.context.handle.shutdown).start()
        print('built', flush=True)

    def close(self):
        pass


if HOW == 'bare':
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    executor = SingleThreadedExecutor()
    executor.add_node(Quiet())
    executor.spin()
    sys.exit(0)
from rths_msgs_py.runtime.ros import run_node  # noqa: E402 - after the bare case, which runs without it

sys.exit(run_node(Quiet))
