import time

from rths_msgs_py.runtime.realtime import CpuLatencyRequest

request = CpuLatencyRequest(7)
print(request.refused or 'held', flush=True)
time.sleep(60)
