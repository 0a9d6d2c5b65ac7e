import rclpy
from std_msgs.msg import String

from rths_msgs_py.runtime.ros import LATCHED_QOS

rclpy.init()
node = rclpy.create_node('reader')
node.create_subscription(String, 'rths_close_test', lambda m: None, LATCHED_QOS)
print('reading', flush=True)
rclpy.spin(node)
