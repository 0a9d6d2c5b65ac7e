"""The live view (issue 16): the recorder's topics over the Foxglove WebSocket protocol.

The core (:mod:`rths_substructure.live`) is tested without ROS: the queue's
dropping policy, the moving-window delay against the analysis' metric, and the server
spoken to by a client of the ``websockets`` package. The graph test (marked ``ros``) runs
``rths run --live`` with a client that connects, reads slowly and disconnects mid-run, and
checks that the bag still has every step.
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rths_compensator.metrics import estimate_frequency_response, mean_delay
from rths_msgs_py.contract import (
    LOOP_TOPICS,
    TOPIC_DESIRED,
    TOPIC_INTERLOCK,
    TOPIC_RUN_INFO,
    TOPIC_TYPES,
    LoopSample,
    encode_status,
)
from rths_msgs_py.errors import RthsError
from rths_msgs_py.runtime.wire import encode_loop_sample
from rths_substructure.live.config import (
    LIVE_TOPICS,
    SUBPROTOCOL,
    TOPIC_LIVE_DELAY,
    LiveConfig,
    LiveError,
)
from rths_substructure.live.delay import DelayEstimator
from rths_substructure.live.queue import DropQueue
from rths_substructure.live.view import LiveView
from rths_substructure.recording.bag import TYPESTORE

from helpers import CONFIG, ROOT, RTHS, assert_no_process_left, isolated_env

RATE = 1024.0


class FoxgloveClient:
    """A Foxglove WebSocket protocol client on ``websockets`` (sync API), for the tests."""

    def __init__(self, url: str, *, timeout: float = 10.0) -> None:
        from websockets.sync.client import connect

        self._connect = connect(
            url,
            subprotocols=[SUBPROTOCOL, 'foxglove.websocket.v1'],
            max_size=None,
            open_timeout=timeout,
        )
        self.ws = self._connect.__enter__()
        self.server_info: dict = {}
        self.channels: dict[int, dict] = {}  # channel id -> its advertisement
        self.subscriptions: dict[int, str] = {}  # subscription id -> topic
        self.received: dict[str, list[tuple[int, bytes]]] = {}

    def read_advertisements(self, topics: set[str], timeout: float = 10.0) -> None:
        """Read control messages until every topic of ``topics`` is advertised."""
        deadline = time.monotonic() + timeout
        while not topics <= {c['topic'] for c in self.channels.values()}:
            self.handle(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))

    def subscribe(self, topics: set[str]) -> None:
        wanted = [c for c in self.channels.values() if c['topic'] in topics]
        subs = [{'id': i + 1, 'channelId': c['id']} for i, c in enumerate(wanted)]
        self.subscriptions = {s['id']: c['topic'] for s, c in zip(subs, wanted, strict=True)}
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            message = json.loads(frame)
            if message['op'] == 'serverInfo':
                self.server_info = message
            elif message['op'] == 'advertise':
                self.channels.update({c['id']: c for c in message['channels']})
            return
        assert frame[0] == 1  # message data
        sub, stamp = struct.unpack_from('<IQ', frame, 1)
        topic = self.subscriptions[sub]
        self.received.setdefault(topic, []).append((stamp, bytes(frame[13:])))

    def read(self, timeout: float) -> bool:
        """Read one frame; ``False`` when none came within ``timeout``."""
        from websockets.exceptions import ConnectionClosed

        try:
            self.handle(self.ws.recv(timeout=timeout))
        except (TimeoutError, ConnectionClosed):
            return False
        return True

    def close(self) -> None:
        from websockets.exceptions import ConnectionClosed

        with contextlib.suppress(ConnectionClosed):  # the server went first (the run ended)
            self._connect.__exit__(None, None, None)


def _string_cdr(text: str) -> bytes:
    return bytes(
        TYPESTORE.serialize_cdr(
            TYPESTORE.types['std_msgs/msg/String'](data=text), 'std_msgs/msg/String'
        )
    )


def _blwn(n: int, seed: int = 1) -> np.ndarray:
    """Band-limited noise 0-20 Hz at 1024 Hz (a white noise through an FFT mask)."""
    rng = np.random.default_rng(seed)
    spectrum = np.fft.rfft(rng.standard_normal(n))
    spectrum[np.fft.rfftfreq(n, 1 / RATE) > 20.0] = 0
    return 1e-3 * np.fft.irfft(spectrum, n)


# --- the core, no ROS --------------------------------------------------------------------


def test_a_full_queue_drops_for_the_viewer_counts_and_never_blocks():
    q: DropQueue[int] = DropQueue(capacity=3)
    assert [q.offer(i) for i in range(5)] == [True, True, True, False, False]
    assert (len(q), q.dropped, q.offered) == (3, 2, 5)
    started = time.monotonic()
    for i in range(100_000):  # no consumer at all: offer returns at once every time
        q.offer(i)
    assert time.monotonic() - started < 10.0  # a hang guard, not a timing figure
    assert q.dropped == 100_002
    assert q.drain(limit=2) == [0, 1]  # oldest first; what was queued is kept
    assert q.offer(7)  # room again
    assert q.drain() == [2, 7]
    assert q.drain() == []
    with pytest.raises(LiveError):
        DropQueue(capacity=0)


def test_a_view_with_a_full_queue_drops_without_raising():
    view = LiveView(config=LiveConfig(queue_capacity=2, port=0))  # not started: nobody drains
    for step in range(10):
        view.offer(TOPIC_DESIRED, step, b'x')
    assert (len(view.queue), view.dropped) == (2, 8)


@pytest.mark.parametrize(
    ('field', 'value', 'match'),
    [
        ('port', 70000, 'live_port'),
        ('port', -1, 'live_port'),
        ('host', ' ', 'live_host'),
        ('queue_capacity', 0, 'queue_capacity'),
        ('window_s', 0.0, 'window_s'),
        ('min_window_s', 10.0, 'min_window_s'),
    ],
)
def test_live_config_refuses_bad_values(field, value, match):
    with pytest.raises(LiveError, match=match) as info:
        LiveConfig(**{field: value})
    assert isinstance(info.value, RthsError)
    assert isinstance(info.value, ValueError)


def test_the_moving_window_delay_is_the_analysis_metric():
    n = 6 * 1024
    desired = _blwn(n + 16)
    measured = desired[:-16]  # a pure delay of 16 steps (15.625 ms)
    desired = desired[16:]
    est = DelayEstimator(rate_hz=RATE, band_hz=(0.0, 20.0), window_s=4.0, min_window_s=2.0)
    estimates = []
    for k in range(n):  # measured before desired for odd steps: pairs form in any order
        first, second = ('desired', 'measured') if k % 2 else ('measured', 'desired')
        values = {'desired': desired[k], 'measured': measured[k]}
        for name in (first, second):
            got = est.add(step=k, **{name: values[name]})
            if got is not None:
                estimates.append(got)
    assert [e.step for e in estimates][:2] == [2047, 2559]  # after 2 s, then every 0.5 s
    assert estimates[0].window_s == 2.0
    assert estimates[-1].window_s == 4.0
    last = estimates[-1]
    window = slice(last.step - 4095, last.step + 1)
    response = estimate_frequency_response(desired[window], measured[window], rate_hz=RATE)
    expected = 1e3 * mean_delay(response.freqs_hz, response.response, (0.0, 20.0))
    assert last.delay_ms == pytest.approx(expected, rel=1e-9)
    assert last.delay_ms == pytest.approx(1e3 * 16 / RATE, abs=0.2)
    assert last.as_json()['delay_ms'] == last.delay_ms


def test_a_gap_in_the_window_waits_for_contiguous_steps():
    est = DelayEstimator(rate_hz=RATE, band_hz=(0.0, 20.0), window_s=4.0, min_window_s=2.0)
    signal = _blwn(5 * 1024)
    got = []
    for k, value in enumerate(signal):
        if k == 1000:  # the viewer lost the measurement of step 1000
            est.add(step=k, desired=value)
            continue
        got += [e for e in (est.add(step=k, desired=value), est.add(step=k, measured=value)) if e]
    # the first window of 2 s without the gap ends at step 1000 + 2048
    assert got[0].step >= 3048
    assert got[0].delay_ms == pytest.approx(0.0, abs=1e-6)


def test_the_server_speaks_the_foxglove_protocol_and_forwards_the_bytes():
    view = LiveView.start(config=LiveConfig(port=0, poll_s=0.005, min_window_s=1.0))
    try:
        assert view.port > 0
        assert view.url == f'ws://localhost:{view.port}'
        with pytest.raises(LiveError, match='cannot serve'):  # the port is taken now
            LiveView.start(config=LiveConfig(port=view.port))
        client = FoxgloveClient(view.url)
        client.read_advertisements(set(TOPIC_TYPES) | set(LIVE_TOPICS))
        assert client.server_info['name'] == 'rths'
        ads = {c['topic']: c for c in client.channels.values()}
        assert ads[TOPIC_DESIRED]['encoding'] == 'cdr'
        assert ads[TOPIC_DESIRED]['schemaName'] == 'sensor_msgs/msg/JointState'
        assert ads[TOPIC_DESIRED]['schemaEncoding'] == 'ros2msg'
        assert ads[TOPIC_INTERLOCK]['schemaName'] == 'std_msgs/msg/String'
        assert ads[TOPIC_LIVE_DELAY]['encoding'] == 'json'
        client.subscribe({*LOOP_TOPICS, TOPIC_LIVE_DELAY})
        time.sleep(0.3)  # the subscription reaches the server
        info = {'rate_hz': RATE, 'steps': 2048, 'band_hz': [0.0, 20.0]}
        view.offer(TOPIC_RUN_INFO, 1, _string_cdr(encode_status(info)))
        sent = {}
        signal = _blwn(1300)
        for k in range(1200):
            for topic in LOOP_TOPICS:
                data = encode_loop_sample(LoopSample(step=k, position=signal[k]), RATE)
                sent.setdefault(topic, []).append(data)
                view.offer(topic, 1_000 + k, data)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (
            all(len(client.received.get(t, [])) == 1200 for t in LOOP_TOPICS)
            and TOPIC_LIVE_DELAY in client.received
        ):
            client.read(timeout=0.5)
        for topic in LOOP_TOPICS:
            assert [data for _, data in client.received[topic]] == sent[topic]
            assert client.received[topic][0][0] == 1_000  # the recorder's receive time
        (_, payload), *_ = client.received[TOPIC_LIVE_DELAY]
        estimate = json.loads(payload)
        assert estimate['step'] == 1023
        assert estimate['delay_ms'] == pytest.approx(0.0, abs=1e-6)  # measured = desired
        assert view.dropped == 0
        client.close()
        late = FoxgloveClient(view.url)  # a viewer that comes mid-run gets the latched topics
        late.read_advertisements({TOPIC_RUN_INFO})
        late.subscribe({TOPIC_RUN_INFO})
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and TOPIC_RUN_INFO not in late.received:
            late.read(timeout=0.5)
        assert late.received[TOPIC_RUN_INFO] == [(1, _string_cdr(encode_status(info)))]
        late.close()
    finally:
        view.close()
    view.close()  # idempotent


def test_the_layout_plots_recorded_live_and_script_topics():
    """config/foxglove/rths_layout.json: every plotted topic is in a bag, served live, or made
    by one of the layout's user scripts from recorded topics (so it works on a bag too)."""
    layout = json.loads((ROOT / 'config' / 'foxglove' / 'rths_layout.json').read_text())
    scripts = {}
    for node in layout['userNodes'].values():
        source = node['sourceCode']
        inputs = json.loads(re.search(r'export const inputs = (\[.*?\]);', source).group(1))
        output = re.search(r'export const output = "(.*?)";', source).group(1)
        assert set(inputs) <= set(TOPIC_TYPES), inputs  # recorded, so the script runs on bags
        assert output.startswith('/foxglove_script/')
        scripts[output] = inputs
    known = set(TOPIC_TYPES) | set(LIVE_TOPICS) | set(scripts)
    paths = []
    for panel in layout['configById'].values():
        paths += [series['value'] for series in panel.get('paths', [])]
        paths += [panel[key] for key in ('path', 'topicPath') if key in panel]
    topics = {re.match(r'(/[\w/]+?)(?:\.|$)', path).group(1) for path in paths}
    assert topics <= known, topics - known
    assert {*LOOP_TOPICS, TOPIC_LIVE_DELAY} <= topics
    assert set(scripts) <= topics  # every script is shown
    ids = set(re.findall(r'"(\w+![\w]+)"', json.dumps(layout['layout'])))
    assert ids == set(layout['configById'])


# --- through the node graph ----------------------------------------------------------------


def _realtime_experiment(path: Path, *, duration_s: float) -> Path:
    doc = yaml.safe_load((CONFIG / 'tracking_blwn_realtime.yaml').read_text())
    doc['substructure']['ros__parameters']['signal']['duration_s'] = duration_s
    path.write_text(yaml.safe_dump(doc))
    return path


def _wait_for_line(log: Path, marker: str, proc: subprocess.Popen, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.is_file():
            for line in log.read_text(errors='replace').splitlines():
                if marker in line:
                    return line
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    pytest.fail(f'{marker!r} never appeared in {log}')


@pytest.mark.ros
def test_a_live_run_serves_every_loop_topic_and_the_bag_loses_no_step(tmp_path):
    # long enough that the view's niced thread gives its first estimate on a loaded machine (it
    # came after 6 s of an 8 s run once in a full suite, after more than 9 s of a 12 s run once
    # at a slow hour, and after more than 13 s of a 16 s run in a full suite at a slower one)
    duration_s = 24.0
    steps = int(duration_s * RATE)
    config = _realtime_experiment(tmp_path / 'live.yaml', duration_s=duration_s)
    out = tmp_path / 'out'
    rths_run = [str(RTHS), 'run', str(config), '--out', str(out), '--no-figures']
    run = subprocess.Popen(
        [*rths_run, '--live', '--live-port', '0'],
        env=isolated_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    client = None
    try:
        line = _wait_for_line(out / 'logs' / 'recorder.log', 'live view: ws://', run, 120)
        url = line.split('live view: ')[1].split()[0]
        client = FoxgloveClient(url)
        wanted = {*LOOP_TOPICS, TOPIC_INTERLOCK, TOPIC_LIVE_DELAY}
        client.read_advertisements(wanted)
        client.subscribe(wanted)
        _wait_for_line(out / 'logs' / 'substructure.log', 'starting', run, 120)
        # Read at full speed until every loop topic and a delay estimate came, then slowly
        # (one frame every 20 ms, far below the 3 x 1024 messages a second), then leave.
        # the first estimate is late under load: wait for it until 3 s of the run are left (the
        # slow reading below, then the viewer leaves mid-run)
        deadline = time.monotonic() + duration_s - 3.0
        while time.monotonic() < deadline and not wanted - {TOPIC_INTERLOCK} <= set(
            client.received
        ):
            client.read(timeout=0.5)
        slow_until = time.monotonic() + 1.5
        while time.monotonic() < slow_until:
            client.read(timeout=0.5)
            time.sleep(0.02)
        assert run.poll() is None, 'the run ended before the viewer left: not mid-run'
        client.close()  # disconnects mid-run
        client_left = client
        client = None
        stdout, stderr = run.communicate(timeout=300)
    finally:
        if client is not None:
            client.close()
        if run.poll() is None:
            run.terminate()
            run.communicate(timeout=60)
    assert run.returncode == 0, stdout + stderr
    assert 'live view: ws://localhost:' in stdout  # the launcher says where to connect
    for topic in LOOP_TOPICS:
        assert client_left.received.get(topic), f'no {topic} message reached the viewer'
    assert TOPIC_INTERLOCK in {c['topic'] for c in client_left.channels.values()}
    estimate = json.loads(client_left.received[TOPIC_LIVE_DELAY][-1][1])
    assert 5.0 < estimate['delay_ms'] < 40.0  # the uncompensated actuator's lag, live
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'] == 'finished'
    assert analysis['complete']
    assert analysis['steps_run'] == steps
    assert all(s['lost_steps'] == 0 for s in analysis['segments'])
    for topic in LOOP_TOPICS:
        assert analysis['topics'][topic]['received'] == steps
        assert analysis['topics'][topic]['lost'] == 0
    assert 'live view closed' in (out / 'logs' / 'recorder.log').read_text()
    assert_no_process_left(out)


@pytest.mark.ros
def test_a_taken_port_records_on_without_the_view(tmp_path):
    config = _realtime_experiment(tmp_path / 'taken.yaml', duration_s=2.0)
    out = tmp_path / 'out'
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        rths_run = [str(RTHS), 'run', str(config), '--out', str(out), '--no-figures']
        proc = subprocess.run(
            [*rths_run, '--live', '--live-port', str(port)],
            env=isolated_env(),
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    log = (out / 'logs' / 'recorder.log').read_text()
    assert log.count('recording without the live view') == 1
    assert 'recording without the live view' in proc.stdout
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['complete']
    assert all(
        a['lost'] == 0 and a['received'] == 2048
        for t, a in analysis['topics'].items()
        if t in LOOP_TOPICS
    )
    assert_no_process_left(out)
