import json
import os
import threading

from rths_msgs_py.runtime.realtime import (
    CpuLatencyRequest,
    RealtimeSettings,
    apply_to_thread,
    lock_memory,
)

os.setgid(65534)
os.setuid(65534)  # nobody: no CAP_SYS_NICE, RLIMIT_RTPRIO 0
fifo = RealtimeSettings(scheduling='fifo')
out = []
t = threading.Thread(target=lambda: out.append(apply_to_thread(fifo)))
t.start()
t.join()
latency = CpuLatencyRequest(0)
print(
    json.dumps(
        {
            'in_force': out[0].as_json(),
            'lock': lock_memory(),
            'latency': [latency.held, latency.refused],
        }
    )
)
