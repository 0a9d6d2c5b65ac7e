import signal
import sys
import time

from rths_msgs_py.runtime.process_settings import dump_stacks_on_signal

if sys.argv[1] == 'with_stacks':
    dump_stacks_on_signal()
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)


def stuck_in_its_close():
    print('stuck', flush=True)
    while True:
        time.sleep(0.05)


stuck_in_its_close()
