"""The ``rths`` command-line tool.

Subcommands:

* ``rths main --out DIR``: the main job (``make run``): characterise, identify, design, RTHS.
* ``rths run CONFIG --out DIR``: run an experiment through the node graph, record it, analyse.
* ``rths analyze BAG [--json FILE]``: delay, RMS error and step audit of a recorded run.
* ``rths identify CAMPAIGN|FOLDER --out MODEL.yaml``: characterise the plant (Section 4).
* ``rths table4``: the paper's Table 4 in simulation.
* ``rths sweep --model MODEL.yaml --out DIR``: the compensator study (Section 5).
* ``rths design --type T ... --out COMP.yaml``: one compensator into a design file.
* ``rths study rths [--graph]``: the paper's RTHS campaign (Section 6.2, Figs. 10-12).
* ``rths param get|set|list NODE [NAME [VALUE]]``: a running node's parameters.
* ``rths bench [throughput|loop|filter|identify|sweep|vrths]``: the project's benchmarks.
* ``rths docs parameters [--out FILE]``: the parameter reference (``docs/parameters.md``).
* ``rths vrths --case N --trials N --compensator SPEC --out DIR``: the vRTHS benchmark.

A refused input (bad configuration, missing file) prints one line naming the field and exits
with code 2; a test that did not finish exits with 1 (:class:`~rths_msgs_py.errors.ExitCode`).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, NoReturn

from rths_msgs_py.errors import ExitCode
from rths_msgs_py.files import finite_json
from rths_msgs_py.runtime.domain import DomainInUseError
from rths_substructure.cli.options import (
    add_executor_options,
    add_lab_data_options,
    domain_id,
    executor_of,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, code 2
        self.exit(ExitCode.REFUSED, f'{self.prog}: error: {message}\n')


def _fail(message: str, code: int = ExitCode.REFUSED) -> int:
    print(f'error: {message}', file=sys.stderr)
    return code


def _write_json(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(finite_json(data), indent=2, allow_nan=False)  # valid JSON: no Infinity
    path.write_text(text + '\n', encoding='utf-8')


def cmd_run(args: argparse.Namespace) -> int:
    """``rths run``."""
    from rths_substructure.analysis.report import paper_comparison, write_report
    from rths_substructure.analysis.run import AnalysisError, analyze_run, format_table, read_run
    from rths_substructure.experiment.config import (
        ExperimentError,
        load_experiment,
        require_test,
    )
    from rths_substructure.graph.launch import CONTAINER, LiveOptions, run_experiment

    try:
        experiment = load_experiment(Path(args.config))
        require_test(experiment)
    except ExperimentError as err:
        return _fail(str(err))
    out = Path(args.out)
    if (out / 'bag').exists():
        return _fail(f'--out: {out} already holds a run (bag/); choose a new folder')
    remote = frozenset(n.strip() for n in args.remote.split(',') if n.strip())
    try:
        live = LiveOptions(port=args.live_port, host=args.live_host) if args.live else None
        if live is not None and not 0 <= live.port <= 65535:
            return _fail(f'--live-port: must be 0 (any free port) to 65535, got {live.port}')
        result = run_experiment(
            experiment,
            out,
            domain_id=args.domain_id,
            remote=remote,
            compose=True if args.compose else False if args.processes else None,
            live=live,
        )
    except ValueError as err:
        return _fail(str(err))
    if result.fault:
        print(f'fault: {result.fault}', file=sys.stderr)
    elif result.substructure_code != ExitCode.OK:
        log = CONTAINER if result.composed else 'substructure'
        print(f'test aborted (see {out / "logs" / f"{log}.log"})', file=sys.stderr)
    try:
        run = read_run(result.bag)
        analysis = analyze_run(run)
    except AnalysisError as err:
        return _fail(f'no analysis: {err}', ExitCode.FAILED)
    analysis = analysis.with_launch(
        fault=result.fault,
        fault_noticed_monotonic_s=result.fault_noticed_at,
        process_exit_codes=result.exit_codes,
        process_peak_memory_mb=result.peak_memory_mb,
    )
    table = format_table(analysis)
    _write_json(out / 'analysis.json', analysis.as_json())
    write_report(run, analysis, out, config=str(args.config))
    print(table)
    for line in paper_comparison(analysis):
        print(line)
    print(f'report: {out / "report.md"}  analysis: {out / "analysis.json"}')
    return ExitCode.OK if result.ok and analysis.complete else ExitCode.FAILED


def _band_of(text: str | None) -> tuple[float, float] | None:
    """``--band LO,HI`` (Hz)."""
    from rths_substructure.recording.lab_data import LabDataError

    if text is None:
        return None
    try:
        low, high = (float(v) for v in text.split(','))
    except ValueError:
        msg = f'--band: expected LOW,HIGH in Hz, got {text!r}'
        raise LabDataError(msg) from None
    return low, high


def cmd_analyze(args: argparse.Namespace) -> int:
    """``rths analyze``."""
    from rths_substructure.analysis.report import write_report
    from rths_substructure.analysis.run import (
        AnalysisError,
        analyze_run,
        format_table,
        read_run,
        run_from_recording,
    )
    from rths_substructure.cli.options import channels_of
    from rths_substructure.recording.lab_data import LabDataError, read_recording

    try:
        channels = channels_of(args)
        band = _band_of(args.band)
        if channels is None:
            if band is not None:
                return _fail('--band: an rths bag is judged over its own band (run_info)')
            run = read_run(Path(args.bag))
        else:
            recording = read_recording(Path(args.bag), channels=channels)
            run = run_from_recording(recording, band_hz=band)
            for note in recording.notes:
                print(f'note: {note}')
        analysis = analyze_run(run, sampling=args.sampling)
    except (AnalysisError, LabDataError) as err:
        return _fail(str(err))
    print(format_table(analysis))
    if args.json:
        _write_json(Path(args.json), analysis.as_json())
    if args.report:
        print(f'report: {write_report(run, analysis, Path(args.report))}')
    return ExitCode.OK


def cmd_study_robustness(args: argparse.Namespace) -> int:
    """``rths study robustness``: every compensator on specimens that change."""
    import time

    from rths_compensator.design.compensator_design import CompensatorError
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.robustness import (
        CASES,
        RobustnessError,
        compensator_specs,
        run_study,
        write_figures,
        write_tables,
    )
    from rths_substructure.studies.robustness import beds as study_beds

    out = Path(args.out)
    bed_names = [b.strip() for b in args.beds.split(',') if b.strip()]
    only = {x.strip() for x in args.only.split(',') if x.strip()} or None
    known = study_beds(Path(args.config_dir))
    try:
        executor = executor_of(args)
    except ValueError as err:
        return _fail(str(err))
    total = sum(
        len([lb for lb, _ in compensator_specs(known[b]) if not only or lb in only])
        for b in bed_names
        if b in known
    )
    print(f'designing, then {total * len(CASES)} tests ({total} compensators x {len(CASES)} cases)')
    bar = progress_bar(total * len(CASES))
    start = time.perf_counter()
    try:
        rows, design_s = run_study(
            Path(args.config_dir),
            out / 'work',
            bed_names=bed_names,
            only=only,
            duration_s=args.duration,
            executor=executor,
            progress=lambda _: bar.update(),
        )
    except (RobustnessError, CompensatorError) as err:
        return _fail(str(err))
    finally:
        bar.close()
    table = write_tables(rows, out)
    figures = write_figures(rows, out)
    print(table.read_text(encoding='utf-8'))
    slow = ', '.join(f'{k} {v:.0f} s' for k, v in design_s.items() if v >= 1.0)
    print(
        f'{len(rows)} tests in {time.perf_counter() - start:.0f} s '
        f'(designs taking a second or more: {slow or "none"})'
    )
    print(f'tables: {table}, {out / "robustness.csv"}; figures: {", ".join(map(str, figures))}')
    return ExitCode.OK


def cmd_study(args: argparse.Namespace) -> int:
    """``rths study rths`` (and ``robustness``)."""
    import time

    args.out = args.out or f'runs/study_{args.which}'
    if args.which == 'robustness':
        return cmd_study_robustness(args)

    from rths_compensator.identification.arx_fit import IdentificationError, read_model
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.rths_campaign import GROUND_MOTIONS, run_study, study_specs
    from rths_substructure.studies.rths_campaign import write_figures as write_study_figures
    from rths_substructure.studies.rths_campaign import write_tables as write_study_tables

    model = Path(args.model)
    try:
        read_model(model)
    except IdentificationError as err:
        return _fail(str(err))
    out = Path(args.out)
    labels = [label for label, _ in study_specs(model, epsilon=args.epsilon)]
    only = {x.strip() for x in args.only.split(',') if x.strip()} or None
    unknown = sorted((only or set()) - set(labels))
    if unknown:
        return _fail(f'--only: unknown compensator {unknown[0]!r} (known: {", ".join(labels)})')
    try:
        executor = executor_of(args)
    except ValueError as err:
        return _fail(str(err))
    n = len(only) if only else len(labels)
    bar = progress_bar(n * (1 + len(GROUND_MOTIONS)))
    start = time.perf_counter()
    try:
        rows = run_study(
            Path(args.config_dir),
            model,
            epsilon=args.epsilon,
            graph=args.graph,
            work=out / 'runs',
            only=only,
            executor=executor,
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()
    write_study_tables(rows, out)
    write_study_figures(rows, out)
    print((out / 'rths_study.md').read_text(encoding='utf-8'))
    where = 'through the node graph' if args.graph else 'in process'
    print(
        f'{len(rows)} compensators x {len(GROUND_MOTIONS)} motions {where} in '
        f'{time.perf_counter() - start:.0f} s'
    )
    print(f'tables: {out / "rths_study.csv"}, {out / "rths_study.md"}; Figs. 10-12 in {out}')
    return ExitCode.OK


def cmd_main(args: argparse.Namespace) -> int:
    """``rths main``: the main job of ``make run``."""
    from rths_substructure.studies.main_job import progress_total, run_main_job
    from rths_substructure.studies.progress import progress_bar

    out = Path(args.out)
    if (out / 'report.md').exists():
        return _fail(f'--out: {out} already holds a main job; choose a new folder')
    bar = progress_bar(progress_total(Path(args.config_dir)))
    try:
        result = run_main_job(
            Path(args.config_dir),
            out,
            domain_id=args.domain_id,
            say=lambda text: bar.write(text, file=sys.stdout),
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()
    for table in result.tables:
        print(table)
    for line in result.rows:
        print(line)
    for line in result.comparison:
        print(line)
    print('; '.join(stage.line() for stage in result.stages))
    print(f'main job in {result.seconds:.0f} s; report: {result.report}')
    return ExitCode.OK if result.complete else ExitCode.FAILED


def _noise_request(args: argparse.Namespace) -> tuple[float, float, Any]:
    """``--sensor-noise`` and ``--noise-in``'s experiment, checked before anything is designed.

    Returns:
        Displacement noise (m), force noise (N), and the experiment (``None`` without
        ``--noise-in``).

    Raises:
        ValueError: The option that is refused, and why.

    """
    from rths_compensator.identification.arx_fit import IdentificationError, model_sampling
    from rths_substructure.experiment.config import ExperimentError, load_experiment

    try:
        disp_m, force_n = (float(v) for v in args.sensor_noise.split(','))
    except ValueError:
        msg = f'--sensor-noise: expected DISP_M,FORCE_N, got {args.sensor_noise!r}'
        raise ValueError(msg) from None
    if not (disp_m >= 0 and force_n >= 0):  # nan too
        msg = f'--sensor-noise: must be >= 0, got {args.sensor_noise!r}'
        raise ValueError(msg)
    if not args.noise_in:
        return disp_m, force_n, None
    if args.pareto:
        msg = '--noise-in: not with --pareto (it predicts one design)'
        raise ValueError(msg)
    if not getattr(args, 'model_file', None):
        msg = '--noise-in: the prediction runs on the design model: give --model'
        raise ValueError(msg)
    try:
        experiment = load_experiment(Path(args.noise_in))
        recorded = model_sampling(Path(args.model_file))
    except (ExperimentError, IdentificationError) as err:
        msg = f'--noise-in: {err}'
        raise ValueError(msg) from None
    if recorded != experiment.actuator.sampling:
        msg = (
            f'--noise-in: the model was identified from {recorded} data and {args.noise_in} '
            f'measures in {experiment.actuator.sampling}'
        )
        raise ValueError(msg)
    return disp_m, force_n, experiment


def cmd_design_noise(args: argparse.Namespace) -> int:
    """``rths design`` and, with ``--noise-in``, the expected command noise in the report."""
    from rths_compensator.cli import cmd_design
    from rths_compensator.design.compensator_design import read_design, write_design
    from rths_substructure.studies.noise_cost import NoiseCostError, expected_command_noise

    try:
        disp_m, force_n, experiment = _noise_request(args)
    except ValueError as err:
        return _fail(str(err))
    code = cmd_design(args)
    if experiment is None or code != ExitCode.OK:
        return code
    design = read_design(Path(args.out), rate_hz=args.rate)
    try:
        noise = expected_command_noise(
            design, experiment, displacement_std_m=disp_m, force_std_n=force_n
        )
    except (NoiseCostError, ValueError) as err:
        return _fail(f'--noise-in: {err}')
    report = {**design.report, 'expected_command_noise': noise.as_json()}
    write_design(Path(args.out), replace(design, report=report))
    print(
        f'expected command noise in {args.noise_in} for {disp_m:g} m / {force_n:g} N sensor '
        f'noise: {1e6 * noise.command_rms_m:.3g} um rms, {1e6 * noise.command_rms_above_fc_m:.3g}'
        f' um above {noise.above_hz:g} Hz'
    )
    return ExitCode.OK


def cmd_bench(args: argparse.Namespace) -> int:
    """``rths bench``."""
    from rths_substructure.bench.benchmarks import (
        bench_filter,
        bench_identify,
        bench_loop,
        bench_main,
        bench_memory,
        bench_plan,
        bench_sweep,
        bench_throughput,
        bench_vrths,
    )

    if args.which in ('all', 'throughput'):
        bench_throughput(steps=args.steps, domain_id=args.domain_id)
    if args.which in ('all', 'loop'):
        bench_loop(seconds=args.loop_seconds, domain_id=args.domain_id)
    if args.which in ('all', 'filter'):
        bench_filter()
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rths``."""
    parser = _Parser(prog='rths', description='Real-time hybrid simulation on ROS 2.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    run = sub.add_parser('run', help='run an experiment through the node graph and analyse it')
    run.add_argument('config', help='experiment file (ROS 2 parameters file)')
    run.add_argument('--out', required=True, help='folder for the bag, analysis and report')
    run.add_argument(
        '--domain-id', type=domain_id, default=None, help='ROS_DOMAIN_ID for the nodes'
    )
    run.add_argument(
        '--remote',
        default='',
        help='nodes started on another computer, not here (e.g. actuator_sim)',
    )
    arrangement = run.add_mutually_exclusive_group()
    arrangement.add_argument(
        '--compose',
        action='store_true',
        help='run the three loop nodes in one process (loop_container): the lowest latency '
        '(the default in lock-step)',
    )
    arrangement.add_argument(
        '--processes',
        action='store_true',
        help='run the three loop nodes as three processes (the default in real-time pacing)',
    )
    run.add_argument(
        '--live',
        action='store_true',
        help='serve the run live over the Foxglove WebSocket protocol (open it in Foxglove)',
    )
    run.add_argument(
        '--live-port',
        type=int,
        default=8765,
        help='port of the live view (default 8765; 0: any free port)',
    )
    run.add_argument(
        '--live-host',
        default='127.0.0.1',
        help='address of the live view (default 127.0.0.1: this computer only)',
    )
    run.set_defaults(func=cmd_run)

    analyze = sub.add_parser(
        'analyze', help="analyse a recorded run (an rths bag, or a lab's CSV, .mat or bag)"
    )
    analyze.add_argument(
        'bag', help='rths bag folder, or with --desired/--measured a CSV, .mat file or bag'
    )
    analyze.add_argument('--json', help='write the analysis to this file')
    analyze.add_argument('--report', help='write report.md with its figures into this folder')
    analyze.add_argument(
        '--sampling',
        choices=('tick', 'end_of_hold'),
        default=None,
        help='report the metrics in this sampling convention (default: the recorded one; a '
        "lab recording's is tick)",
    )
    analyze.add_argument(
        '--band',
        help='lab recordings: the band LOW,HIGH (Hz) the delay and RMS error are judged over '
        "(default: 0 to where 99 %% of the desired's power lies)",
    )
    add_lab_data_options(analyze)
    analyze.set_defaults(func=cmd_analyze)

    main = sub.add_parser(
        'main', help='the main job: characterise, identify, design, El Centro RTHS (make run)'
    )
    main.add_argument('--out', required=True, help='folder for the model, design, runs, report')
    main.add_argument('--config-dir', default='config', help='folder of the experiment files')
    main.add_argument(
        '--domain-id', type=domain_id, default=None, help='ROS_DOMAIN_ID for the nodes'
    )
    main.set_defaults(func=cmd_main)

    study = sub.add_parser(
        'study',
        help="the paper's RTHS campaign (Section 6.2, Figs. 10-12), or the robustness study",
    )
    study.add_argument(
        'which',
        choices=('rths', 'robustness'),
        help='rths: the RTHS campaign; robustness: every compensator on specimens that change',
    )
    study.add_argument(
        '--model', default='config/models/model2_identified.yaml', help='identified model file'
    )
    study.add_argument(
        '--config-dir', default='config', help='folder of rths_elcentro.yaml and rths_blwn.yaml'
    )
    study.add_argument(
        '--epsilon', type=float, default=0.005, help='FIR design tolerance (as the RTHS configs)'
    )
    study.add_argument('--graph', action='store_true', help='run each test through the graph')
    study.add_argument(
        '--only',
        default='',
        help='comma-separated compensator labels to run (e.g. none,fir-ls-n200; default: all)',
    )
    study.add_argument(
        '--out', default=None, help='folder for tables and figures (runs/study_WHICH)'
    )
    study.add_argument(
        '--beds',
        default='benchmark,paper',
        help='robustness: test beds (benchmark: the vRTHS transfer system; paper: Model #2)',
    )
    study.add_argument(
        '--duration', type=float, default=20.0, help='robustness: seconds of each test'
    )
    add_executor_options(study)
    study.set_defaults(func=cmd_study)

    bench = sub.add_parser('bench', help='run benchmarks and print their figures')
    bench.add_argument(
        'which',
        nargs='?',
        default='all',
        choices=(
            'all',
            'throughput',
            'loop',
            'filter',
            'identify',
            'sweep',
            'vrths',
            'memory',
            'plan',
            'main',
        ),
    )
    bench.add_argument(
        '--loop-seconds',
        type=float,
        default=20.0,
        help='BLWN seconds per rate and scheduling (bench loop)',
    )
    bench.add_argument('--steps', type=int, default=10240, help='loop steps per measurement')
    bench.add_argument(
        '--memory-minutes',
        type=float,
        nargs=2,
        default=(1.0, 10.0),
        metavar=('SHORT', 'LONG'),
        help='bench memory: the two test lengths compared (default 1 and 10 minutes)',
    )
    bench.add_argument(
        '--plan-hours',
        type=float,
        default=24.0,
        help='bench plan: the length of the BLWN test planned (default 24 hours)',
    )
    bench.add_argument('--domain-id', type=domain_id, default=None)
    bench.add_argument(
        '--model',
        default='runs/bench/model2.yaml',
        help='where the identification benchmark writes its model (the sweep '
        'benchmark designs from it)',
    )
    bench.set_defaults(func=cmd_bench)

    from rths_compensator.cli import add_command as add_design
    from rths_substructure.cli.docs import add_command as add_docs
    from rths_substructure.cli.identify import add_commands
    from rths_substructure.cli.param import add_command as add_param
    from rths_substructure.cli.vrths import add_command as add_vrths

    add_commands(sub)
    design = add_design(sub)
    design.add_argument(
        '--noise-in',
        metavar='CONFIG',
        default='',
        help='an RTHS experiment file: add to the report the command noise the design is '
        'expected to carry in it for --sensor-noise (through the loop, on the design model)',
    )
    design.add_argument(
        '--sensor-noise',
        default='1e-6,10',
        metavar='DISP_M,FORCE_N',
        help='with --noise-in: the displacement (m) and force (N) sensor noise, rms',
    )
    design.set_defaults(func=cmd_design_noise)
    add_param(sub)
    add_docs(sub)
    add_vrths(sub)
    return parser


def _param_parser() -> argparse.ArgumentParser:
    """``rths`` with only its ``param`` command (the same options as in :func:`build_parser`)."""
    from rths_substructure.cli.param import add_command as add_param

    parser = _Parser(prog='rths', description='Real-time hybrid simulation on ROS 2.')
    add_param(parser.add_subparsers(dest='command', required=True, parser_class=_Parser))
    return parser


def _interrupt(signum: int, frame: object) -> None:
    # The first stop signal stops the run in order; a repeated Ctrl-C must not interrupt
    # that stop, nor the analysis and report of what was recorded.
    signal.signal(signal.SIGINT, _already_stopping)
    signal.signal(signal.SIGTERM, _already_stopping)
    raise KeyboardInterrupt


def _already_stopping(signum: int, frame: object) -> None:
    if not getattr(_already_stopping, 'said', False):
        _already_stopping.said = True  # type: ignore[attr-defined]
        os.write(  # not print(): the handler may run in the middle of one
            sys.stderr.fileno(),
            b'stopping: the nodes are being stopped in order and what was recorded is kept; '
            b'please wait\n',
        )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rths``; SIGINT and SIGTERM stop a run in order."""
    argv = sys.argv[1:] if argv is None else argv
    # `rths param` is what an operator types during a test: parsed without the design
    # options (their registry imports every compensator), it answers in a fraction of a second
    args = (_param_parser() if argv[:1] == ['param'] else build_parser()).parse_args(argv)
    refused = _output_refusal(getattr(args, 'out', None))
    if refused:
        print(f'error: --out: {refused}', file=sys.stderr)
        return ExitCode.REFUSED
    if argv[:1] == ['param'] or getattr(args, 'domain_id', 0) is None:
        refused = _environment_domain_refusal()
        if refused:
            print(f'error: {refused}', file=sys.stderr)
            return ExitCode.REFUSED
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        return ExitCode.INTERRUPTED
    except DomainInUseError as err:  # another run on the domain: nothing was started
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    except OSError as err:  # a path the system refused (a file where a folder goes, no room)
        where = f'{err.filename}: ' if err.filename else ''
        print(f'error: {where}{err.strerror or err}', file=sys.stderr)
        return ExitCode.FAILED


def _environment_domain_refusal() -> str:
    """Why the environment's ``ROS_DOMAIN_ID`` cannot be used (empty if it can).

    The nodes take the domain from the environment when ``--domain-id`` is not given; it is
    checked as the option is, before any node starts (an empty value is ROS 2's default).
    """
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return ''
    try:
        domain_id(text)
    except argparse.ArgumentTypeError as err:
        return f'ROS_DOMAIN_ID={text!r} in the environment: {err} (or give --domain-id)'
    return ''


def _output_refusal(out: str | Path | None) -> str:
    """Why ``--out`` cannot be written (empty if it can), checked before anything starts."""
    if not out:
        return ''
    path = Path(out)
    existing = next((p for p in (path, *path.parents) if p.exists()), Path('.'))
    if existing != path and not existing.is_dir():
        return f'{path}: {existing} is a file, not a folder'
    folder = existing if existing.is_dir() else existing.parent
    pseudo = _pseudo_filesystem(folder)
    if pseudo:
        mount, kind = pseudo
        return (
            f"{path}: {mount} is a {kind} pseudo-filesystem (the kernel's, not a disk): a "
            "run's files cannot be written there; choose a folder on a disk"
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        return f'{path}: {folder} is not writable'
    return ''


PSEUDO_FILESYSTEMS = frozenset(
    {'proc', 'sysfs', 'devtmpfs', 'devpts', 'cgroup', 'cgroup2', 'debugfs', 'tracefs',
     'securityfs', 'pstore', 'bpf', 'configfs', 'fusectl', 'mqueue', 'hugetlbfs', 'efivarfs',
     'binfmt_misc', 'autofs', 'rpc_pipefs', 'nsfs'}
)  # fmt: skip
"""Filesystem types that hold the kernel's objects, where no file of a run can be written."""


def _pseudo_filesystem(folder: Path) -> tuple[str, str] | None:
    """The mount point and type of ``folder``'s filesystem if it is a pseudo-filesystem."""
    try:
        mounts = Path('/proc/self/mounts').read_text(encoding='utf-8').splitlines()
    except OSError:  # no /proc: nothing to tell
        return None
    target = str(folder.resolve())
    best: tuple[str, str] | None = None
    for line in mounts:
        fields = line.split()
        if len(fields) < 3:
            continue
        mount = fields[1].replace('\\040', ' ')
        inside = target == mount or target.startswith(mount.rstrip('/') + '/')
        if inside and (best is None or len(mount) > len(best[0])):
            best = (mount, fields[2])
    return best if best is not None and best[1] in PSEUDO_FILESYSTEMS else None


if __name__ == '__main__':
    sys.exit(main())
