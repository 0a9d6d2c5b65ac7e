import json

import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

rclpy.init()
node = rclpy.create_node('param_probe')
client = AsyncParameterClient(node, 'compensator')
assert client.wait_for_services(timeout_sec=20.0)


def call(future):
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    return future.result()


out = {}
res = call(client.set_parameters([Parameter('adaptive.freeze', value=True)]))
out['freeze'] = [(r.successful, r.reason) for r in res.results]
res = call(client.set_parameters([Parameter('adaptive.min_gap_s', value=-1.0)]))
out['bad_gap'] = [(r.successful, r.reason) for r in res.results]
got = call(client.get_parameters(['adaptive.freeze', 'adaptive.min_gap_s'])).values
out['after'] = [got[0].bool_value, got[1].double_value]
print(json.dumps(out))
node.destroy_node()
rclpy.shutdown()
