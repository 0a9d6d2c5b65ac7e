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
from rths_msgs_py.runtime.transports import PROFILE_VARIABLES, profile_without_nack_suppression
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
def _children_profile(profile: Path | None) -> Iterator[None]:
    """The node processes started meanwhile read ``profile`` (``None``: as they would).

    Only where the user named no profile (:data:`PROFILE_VARIABLES` unset): it is unset again.
    """
    if profile is None:
        yield
        return
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    try:
        yield
    finally:
        del os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']


def bench_throughput(*, steps: int, domain_id: int | None = None) -> dict[str, float]:
    """Lock-step throughput in one process and through DDS, composed and as processes.

    Steps per second over the bag's span (first desired to last measurement), as a ratio to
    real time at the loop's 1024 Hz. The composed path runs twice, alternating with the rths
    profile's nack suppression taken out (``profile_without_nack_suppression``), and the
    faster run of each counts; unless the user chose Fast DDS's profile or transports (then
    their choice runs once).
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
        profiles: dict[str, Path | None] = {'composed': None}
        if not any(os.environ.get(name) for name in PROFILE_VARIABLES):
            baseline = Path(tmp) / 'fastdds_nack_0.xml'
            profiles['composed_nack_0'] = profile_without_nack_suppression(baseline)
        runs: dict[str, list[float]] = {path: [] for path in profiles}
        # alternating, the faster of two runs each: the host's speed moves within seconds
        for run in range(2 if len(profiles) > 1 else 1):
            for path, profile in profiles.items():
                with _children_profile(profile):
                    bag = run_through_graph(
                        experiment,
                        Path(tmp) / f'{path}_{run}',
                        path='composed',
                        domain_id=domain_id,
                        label='throughput',
                    )
                runs[path].append(steps / bag_span_s(bag))
        figures.update({path: max(values) for path, values in runs.items()})
        bag = run_through_graph(
            experiment,
            Path(tmp) / 'processes',
            path='processes',
            domain_id=domain_id,
            label='throughput',
        )
        figures['processes'] = steps / bag_span_s(bag)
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
