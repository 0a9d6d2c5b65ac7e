"""Benchmarks of the loop, printed as figures (``rths bench``, ``make bench``)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import yaml

from rths_compensator.compensators import Compensator
from rths_msgs_py.contract import TOPIC_DESIRED, TOPIC_MEASURED
from rths_substructure.experiment import load_experiment
from rths_substructure.launch import run_experiment
from rths_substructure.loop import run_tracking


def _bag_span_s(bag: Path) -> float:
    """Wall time from the first desired to the last measured message, from the log times."""
    from rosbags.highlevel import AnyReader

    from rths_substructure.recorder import TYPESTORE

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


def bench_throughput(*, steps: int, domain_id: int | None = None) -> dict[str, float]:
    """Lock-step throughput through DDS (three nodes and the recorder) and in one process."""
    rate = 1024.0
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
        record = run_tracking(
            experiment.signal.desired,
            compensator=Compensator(experiment.compensator),
            actuator=experiment.actuator,
            rate_hz=rate,
        )
        in_process = record.steps / (time.perf_counter() - start)
        result = run_experiment(
            load_experiment(config), Path(tmp) / 'run', domain_id=domain_id, say=lambda _: None
        )
        if not result.ok:
            msg = f'DDS benchmark run failed: {result.fault or result.substructure_code}'
            raise RuntimeError(msg)
        dds = steps / _bag_span_s(result.bag)
    print(f'lock-step loop throughput, {steps} steps (compensator none, Model #1):')
    print(f'  {"path":<34}{"steps/s":>12}{"x real time @1024 Hz":>24}')
    print(f'  {"in-process (same cores)":<34}{in_process:>12.0f}{in_process / rate:>24.2f}')
    print(f'  {"DDS, 3 nodes + recorder":<34}{dds:>12.0f}{dds / rate:>24.2f}')
    print(f'  in-process / DDS: {in_process / dds:.1f}')
    return {'in_process_steps_per_s': in_process, 'dds_steps_per_s': dds}
