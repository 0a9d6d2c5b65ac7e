"""Kill the loop process at times across the last second of a run; check every bag (issue 32).

Each run is an 8 s composed tracking test (``rths run --compose``). ``loop_container`` is
SIGKILLed at a time drawn from 1 s before to 0.3 s after the end of the loop, measured by a
first run. Then three things are checked:

* the bag was closed (its ``metadata.yaml`` written);
* every message the recorder received is in it (its ``bag closed:`` counts against the
  metadata's);
* the headline's outcome is the bag's own.

Run it from the repository's root, with nothing else on the machine (about 9 s a run)::

    .venv/bin/python tests/stress/kills_across_the_end.py 50 /tmp/kills

It prints one line per run and a last line counting the runs that passed every check.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from rths_substructure.analysis.run import analyze_run
from rths_substructure.recording.recorded_run import read_run

from helpers import RTHS, isolated_env, write_experiment


def launch(config: Path, out: Path, env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(RTHS), 'run', str(config), '--out', str(out), '--compose'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def started_at(log: Path, timeout_s: float = 60.0) -> float:
    """When the loop started (monotonic), from the container's log."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if log.is_file() and 'all peers connected: starting' in log.read_text():
            return time.monotonic()
        time.sleep(0.002)
    msg = f'{log}: the loop did not start'
    raise RuntimeError(msg)


def check(out: Path, stdout: str) -> dict[str, object]:
    """Whether the bag is closed, holds every received message, and the headline is true."""
    closed = (out / 'bag' / 'metadata.yaml').is_file()
    said = re.search(r'bag closed: (\{.*\})', (out / 'logs' / 'recorder.log').read_text())
    lost = None
    if closed and said:
        received = ast.literal_eval(said.group(1))
        info = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
        written = {
            t['topic_metadata']['name']: t['message_count']
            for t in info['rosbag2_bagfile_information']['topics_with_message_count']
        }
        lost = sum(n - written.get(t, 0) for t, n in received.items())
    analysis = json.loads((out / 'analysis.json').read_text())
    truly = analyze_run(read_run(out / 'bag')).outcome if closed else None
    return {
        'closed': closed,
        'lost': lost,
        'outcome': analysis['outcome'],
        'true': analysis['outcome'] == truly and stdout.count(f': {truly}') >= 1,
    }


def main(runs: int, root: Path) -> int:
    root.mkdir(parents=True, exist_ok=True)
    config = write_experiment(root / 'short.yaml', duration_s=8.0)
    env = isolated_env()
    first = launch(config, root / 'reference', env)
    t0 = started_at(root / 'reference' / 'logs' / 'loop_container.log')
    log = root / 'reference' / 'logs' / 'loop_container.log'
    while 'finished: ' not in log.read_text():
        time.sleep(0.002)
    loop_s = time.monotonic() - t0
    first.communicate(timeout=60)
    print(f'the loop takes {loop_s:.2f} s', flush=True)
    draw = np.random.default_rng(1)
    passed = 0
    for i in range(runs):
        out = root / f'kill{i:03d}'
        proc = launch(config, out, isolated_env())
        t0 = started_at(out / 'logs' / 'loop_container.log')
        at = loop_s + draw.uniform(-1.0, 0.3)
        time.sleep(max(0.0, t0 + at - time.monotonic()))
        try:
            os.kill(json.loads((out / 'processes.json').read_text())['loop_container'], 9)
            killed = True
        except ProcessLookupError:  # it had ended by itself
            killed = False
        stdout, _ = proc.communicate(timeout=120)
        result = {'run': i, 'kill_at_s': round(at - loop_s, 3), 'killed': killed}
        result |= check(out, stdout)
        passed += bool(result['closed'] and result['lost'] == 0 and result['true'])
        print(result, flush=True)
    print(f'{passed}/{runs} bags closed with metadata, no received message lost, headline true')
    return 0 if passed == runs else 1


if __name__ == '__main__':
    sys.exit(main(int(sys.argv[1]), Path(sys.argv[2])))
