import sys
import time
from pathlib import Path

from rths_msgs_py.runtime.domain import hold_domain

with hold_domain(int(sys.argv[1]), out_dir=Path(sys.argv[2])):
    print('held', flush=True)
    time.sleep(60)
