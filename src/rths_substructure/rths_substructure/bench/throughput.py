"""``rths bench throughput``: the lock-step loop through DDS beside the in-process loop."""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import yaml

from rths_msgs_py.contract import TOPIC_DESIRED, TOPIC_MEASURED
from rths_msgs_py.runtime.transports import PROFILE_VARIABLES, profile_with_immediate_nack_responses
from rths_substructure.bench.graph_run import run_through_graph
from rths_substructure.experiment.config import load_experiment


def bag_span_s(bag: Path) -> float:
    """Wall time from the first desired to the last measured message, from the log times."""
    from rosbags.highlevel import AnyReader

    from rths_substructure.recording.bag import TYPESTORE

    first = last = None
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if c.topic in (TOPIC_DESIRED, TOPIC_MEASURED)]
        for conn, stamp, _ in reader.messages(connections=conns):
            if conn.topic == TOPIC_DESIRED and first is None:
                first = stamp
            if conn.topic == TOPIC_MEASURED:
                last = stamp
    if first is None or last is None:
        msg = f'{bag}: no loop messages'
        raise RuntimeError(msg)
    return (last - first) / 1e9


@contextlib.contextmanager
def _children_profile(profile: Path) -> Iterator[None]:
    """The node processes started meanwhile read ``profile`` (they inherit this environment)."""
    before = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    try:
        yield
    finally:
        if before is None:
            del os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']
        else:
            os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = before


def bench_throughput(*, steps: int, domain_id: int | None = None) -> dict[str, float]:
    """Lock-step throughput in one process and through DDS, composed and as processes.

    Steps per second over the bag's span (first desired to last measurement), as a ratio to
    real time at the loop's 1024 Hz. The composed path runs again with the rths profile's nack
    suppression taken out (``profile_with_immediate_nack_responses``), unless the user chose
    Fast DDS's profile or transports (then their choice runs both).
    """
    rate = 1024.0
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix='rths-bench-') as tmp:
        config = Path(tmp) / 'bench.yaml'
        config.write_text(
            yaml.safe_dump(
                {
                    '/**': {'ros__parameters': {'loop_rate_hz': rate}},
                    'substructure': {
                        'ros__parameters': {
                            'signal': {
                                'source': 'blwn',
                                'bandwidth_hz': 20.0,
                                'peak_m': 0.00508,
                                'duration_s': steps / rate,
                                'seed': 7,
                            }
                        }
                    },
                }
            )
        )
        experiment = load_experiment(config)
        start = time.perf_counter()
        record = experiment.run_in_process(whole_record=False)  # step by step, as the nodes
        figures['in_process'] = record.steps / (time.perf_counter() - start)
        for path in ('composed', 'processes'):
            bag = run_through_graph(
                experiment, Path(tmp) / path, path=path, domain_id=domain_id, label='throughput'
            )
            figures[path] = steps / bag_span_s(bag)
        if not any(os.environ.get(name) for name in PROFILE_VARIABLES):
            baseline = profile_with_immediate_nack_responses(Path(tmp) / 'fastdds_nack_0.xml')
            with _children_profile(baseline):
                bag = run_through_graph(
                    experiment,
                    Path(tmp) / 'composed_nack_0',
                    path='composed',
                    domain_id=domain_id,
                    label='throughput',
                )
            figures['composed_nack_0'] = steps / bag_span_s(bag)
    labels = {
        'in_process': 'in-process, stepped (same cores)',
        'composed': 'DDS, 3 nodes composed + recorder',
        'composed_nack_0': '  the same, nack suppression 0 s',
        'processes': 'DDS, 3 node processes + recorder',
    }
    print(f'lock-step loop throughput, {steps} steps (compensator none, Model #1):')
    print(f'  {"path":<36}{"steps/s":>10}{"x real time @1024 Hz":>24}{"/ in process":>14}')
    for path, label in labels.items():
        if path not in figures:
            continue
        print(
            f'  {label:<36}{figures[path]:>10.0f}{figures[path] / rate:>24.2f}'
            f'{figures[path] / figures["in_process"]:>14.3f}'
        )
    print(f'  composed / processes: {figures["composed"] / figures["processes"]:.2f}')
    if 'composed_nack_0' in figures:
        print(
            "  composed, nack suppression 10 ms (the rths profile) / 0 s (Fast DDS's): "
            f'{figures["composed"] / figures["composed_nack_0"]:.2f}'
        )
    return {f'{path}_steps_per_s': value for path, value in figures.items()}
