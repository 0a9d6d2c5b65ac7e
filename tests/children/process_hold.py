import json

from rths_msgs_py.runtime.realtime import (
    ProcessHold,
    RealtimeSettings,
    cpu_latency_limit_us,
    memory_locked,
)

none = ProcessHold.take(RealtimeSettings())
out = {
    'none': [list(none.refused), none.request is None, none.cpu_latency_held_us, memory_locked()]
}
hold = ProcessHold.take(RealtimeSettings(lock_memory=True, cpu_latency_us=7))
out['taken'] = [
    list(hold.refused),
    hold.cpu_latency_held_us,
    memory_locked(),
    cpu_latency_limit_us(),
]
hold.release()
out['released'] = [hold.cpu_latency_held_us, memory_locked(), cpu_latency_limit_us()]
hold.release(unlock_memory_too=True)
out['unlocked'] = memory_locked()
print(json.dumps(out))
