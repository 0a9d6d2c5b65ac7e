import json
import sys

import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

rclpy.init()
node = rclpy.create_node('param_probe')
client = AsyncParameterClient(node, 'compensator')
assert client.wait_for_services(timeout_sec=20.0)
out = {}


def call(future):
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    return future.result()


res = call(client.set_parameters([Parameter('type', value='fir')]))
out['refused'] = [(r.successful, r.reason) for r in res.results]
out['after_refusal'] = call(client.get_parameters(['type'])).values[0].string_value
res = call(
    client.set_parameters(
        [Parameter('model_file', value=sys.argv[1]), Parameter('type', value='npz_ignore')]
    )
)
out['accepted'] = [(r.successful, r.reason) for r in res.results]
out['after'] = call(client.get_parameters(['type'])).values[0].string_value
print(json.dumps(out))
node.destroy_node()
rclpy.shutdown()
