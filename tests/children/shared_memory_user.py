import rclpy
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node('shm_user')
node.create_publisher(String, 'rths_shm_test', 10)
print('up', flush=True)
rclpy.spin(node)
