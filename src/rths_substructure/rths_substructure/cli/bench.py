"""``rths bench [WHICH]``: the project's benchmarks, each beside its baseline."""

from __future__ import annotations

import argparse
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.options import domain_id


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths bench``."""
    parser.add_argument(
        'which',
        nargs='?',
        default='all',
        choices=(
            'all',
            'throughput',
            'loop',
            'filter',
            'opensees',
            'identify',
            'sweep',
            'vrths',
            'memory',
            'plan',
            'main',
        ),
    )
    parser.add_argument(
        '--loop-seconds',
        type=float,
        default=20.0,
        help='BLWN seconds per rate and scheduling (bench loop)',
    )
    parser.add_argument('--steps', type=int, default=10240, help='loop steps per measurement')
    parser.add_argument(
        '--memory-minutes',
        type=float,
        nargs=2,
        default=(1.0, 10.0),
        metavar=('SHORT', 'LONG'),
        help='bench memory: the two test lengths compared (default 1 and 10 minutes)',
    )
    parser.add_argument(
        '--plan-hours',
        type=float,
        default=24.0,
        help='bench plan: the length of the BLWN test planned (default 24 hours)',
    )
    parser.add_argument('--domain-id', type=domain_id, default=None)
    parser.add_argument(
        '--model',
        default='runs/bench/model2.yaml',
        help='where the identification benchmark writes its model (the sweep '
        'benchmark designs from it)',
    )
    parser.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    """``rths bench``."""
    from rths_substructure.bench.designs import bench_sweep
    from rths_substructure.bench.filter import bench_filter
    from rths_substructure.bench.identify import bench_identify
    from rths_substructure.bench.loop import bench_loop
    from rths_substructure.bench.main_job import bench_main
    from rths_substructure.bench.memory import bench_memory, bench_plan
    from rths_substructure.bench.opensees import bench_opensees
    from rths_substructure.bench.throughput import bench_throughput
    from rths_substructure.bench.vrths import bench_vrths

    if args.which in ('all', 'throughput'):
        bench_throughput(steps=args.steps, domain_id=args.domain_id)
    if args.which in ('all', 'loop'):
        bench_loop(seconds=args.loop_seconds, domain_id=args.domain_id)
    if args.which in ('all', 'filter'):
        bench_filter()
    if args.which in ('all', 'opensees'):
        bench_opensees(config_dir=Path('config'))
    if args.which in ('all', 'identify', 'sweep'):
        bench_identify(model_out=args.model)
    if args.which in ('all', 'sweep'):
        bench_sweep(Path(args.model))
    if args.which in ('all', 'vrths'):
        bench_vrths(config_dir=Path('config'), data_dir=Path('data'))
    if args.which in ('all', 'memory'):
        bench_memory(minutes=tuple(args.memory_minutes), domain_id=args.domain_id)
    if args.which in ('all', 'plan'):
        bench_plan(hours=args.plan_hours)
    if args.which in ('all', 'main'):
        bench_main(domain_id=args.domain_id)
    return ExitCode.OK
