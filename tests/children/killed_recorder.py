import sys
import time
from pathlib import Path

from rths_msgs_py.contract import (
    TOPIC_COMMAND,
    TOPIC_DESIRED,
    TOPIC_MEASURED,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    LoopSample,
    encode_status,
)
from rths_msgs_py.runtime.wire import encode_loop_sample
from rths_substructure.recording.bag import TYPESTORE, BagWriterThread

RATE = 1024.0
STRING = TYPESTORE.types['std_msgs/msg/String']


def status(payload):
    return bytes(TYPESTORE.serialize_cdr(STRING(data=encode_status(payload)), STRING.__msgtype__))


bag = BagWriterThread(Path(sys.argv[1]), storage=sys.argv[2])
info = {
    'mode': 'tracking',
    'rate_hz': RATE,
    'steps': 1_000_000,
    'band_hz': [0.0, 20.0],
    'pacing': 'realtime',
    'sampling': 'tick',
    'signal': {'source': 'blwn', 'bandwidth_hz': 20.0, 'peak_m': 0.005},
}
bag.write(TOPIC_RUN_INFO, time.time_ns(), status(info))
bag.write(TOPIC_RUN_STATE, time.time_ns(), status({'state': 'running', 'step': 0, 'reason': ''}))
start = time.monotonic()
for k in range(1_000_000):
    due = start + k / RATE
    time.sleep(max(0.0, due - time.monotonic()))
    x = 0.001 * (k % 97)
    for topic in (TOPIC_DESIRED, TOPIC_COMMAND, TOPIC_MEASURED):
        bag.write(topic, time.time_ns(), encode_loop_sample(LoopSample(step=k, position=x), RATE))
    print(k, flush=True)
