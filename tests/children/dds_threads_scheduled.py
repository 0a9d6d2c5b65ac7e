import json
import os
import sys
import threading

from rths_msgs_py.runtime.realtime import RealtimeSettings, apply_to_thread

named, end = threading.Event(), threading.Event()
tids = {}


def named_thread(name):  # a thread with a kernel name of its own, as Fast DDS names its
    tids[name] = threading.get_native_id()
    with open(f'/proc/self/task/{tids[name]}/comm', 'w') as comm:
        comm.write(name)
    named.set()
    end.wait(30)


threads = [threading.Thread(target=named_thread, args=(n,)) for n in ('dds.shm.7411', 'python')]
for t in threads:
    named.clear()
    t.start()
    named.wait(5)
out = []
settings = RealtimeSettings(scheduling='fifo', priority=42, dds_threads=sys.argv[1])
loop = threading.Thread(target=lambda: out.append(apply_to_thread(settings)))
loop.start()
loop.join()
policies = {
    n: [os.sched_getscheduler(t), os.sched_getparam(t).sched_priority] for n, t in tids.items()
}
end.set()
print(json.dumps({'in_force': out[0].as_json(), 'policies': policies}))
