"""``rths vrths``: the vRTHS benchmark control problem, its arguments and its output."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rths_compensator.cli import rate_hz_option
from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.options import add_executor_options, domain_id, executor_of

if TYPE_CHECKING:
    from rths_compensator.design.compensator_design import CompensatorDesign
    from rths_compensator.registry import CompensatorSpec
    from rths_substructure.studies.vrths import TrialResult, TrialSpec


def parse_compensator(text: str) -> tuple[str, Any]:
    """``TYPE[:name=value,...]`` (values typed by the type's parameters) or a design file.

    Returns:
        The label and the :class:`~rths_compensator.registry.CompensatorSpec`.

    Raises:
        CompensatorError: An unknown type, parameter or value (named).

    """
    from rths_compensator.registry import CompensatorSpec

    if ':' not in text and text.endswith(('.yaml', '.yml')):
        return Path(text).stem, CompensatorSpec.of('file', design_file=str(Path(text).resolve()))
    kind, given = compensator_values(text)
    return text, CompensatorSpec.of(kind, **given)


def compensator_values(text: str) -> tuple[str, dict[str, Any]]:
    """``TYPE[:name=value,...]`` as the type and its given values, typed by the parameters.

    Raises:
        CompensatorError: An unknown parameter or a value of the wrong type (named).

    """
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_compensator.registry import parameter_specs

    kind, _, rest = text.partition(':')
    specs = {spec.name: spec for spec in parameter_specs()}
    given: dict[str, Any] = {}
    for item in filter(None, rest.split(',')):
        name, sep, raw = item.partition('=')
        if not sep or name not in specs:
            msg = f'--compensator {text}: {item!r} is not name=value of a compensator parameter'
            raise CompensatorError(msg)
        kind_of = type(specs[name].default)
        try:
            given[name] = kind_of(raw) if kind_of is not bool else raw.lower() == 'true'
        except ValueError:
            msg = f'--compensator {text}: {name}: expected {kind_of.__name__}, got {raw!r}'
            raise CompensatorError(msg) from None
    return kind, given


CAMPAIGN_COMPENSATORS = (
    ('sample', 'sample'),
    ('fir_ls_n200_fc32', 'fir:scheme=ls,n_taps=200,fc_hz=32,epsilon=0.01,model_file={model}'),
    ('fir_ls_n200_fc64', 'fir:scheme=ls,n_taps=200,fc_hz=64,epsilon=0.01,model_file={model}'),
    (
        'fir_ls_n200_fc32_adaptive',
        'fir:scheme=ls,n_taps=200,fc_hz=32,epsilon=0.01,model_file={model},adapt_interval_s=2',
    ),
    ('npz_ignore', 'npz_ignore:model_file={model}'),
    ('zpetc', 'zpetc:model_file={model}'),
    ('zmetc', 'zmetc:model_file={model}'),
    ('model_ff', 'model_ff:plant_model=identified,model_file={model}'),
)
"""``--all``: the campaign's compensators (label, ``--compensator`` text); the model-based ones
designed from ``rths identify`` on the benchmark plant (``{model}``)."""
CAMPAIGN_TRIALS = 20
IDENTIFICATION_FILE = Path('vrths') / 'identify_vrths.yaml'
"""The identification campaign ``--all`` runs when no ``--model`` is given (in --config-dir)."""


def identified_model(args: argparse.Namespace, out: Path) -> Path:
    """``--model``, or the benchmark plant identified now (``rths identify`` on its campaign)."""
    if args.model:
        return Path(args.model).resolve()
    from rths_substructure.studies.identification import identify_campaign

    model = out / 'model' / 'model.yaml'
    print(f'identifying the benchmark plant: {Path(args.config_dir) / IDENTIFICATION_FILE}')
    for line in identify_campaign(Path(args.config_dir) / IDENTIFICATION_FILE, model):
        print(f'  {line}')
    return model.resolve()


def requested_compensators(args: argparse.Namespace, out: Path) -> list[tuple[str, str]]:
    """``(label, text)`` of every compensator to run: ``--all``'s or the ``--compensator``s."""
    if args.all:
        model = identified_model(args, out)
        return [(label, text.format(model=model)) for label, text in CAMPAIGN_COMPENSATORS]
    texts = args.compensator or ['sample']
    return [(text, text) for text in texts]


def _write_plants(args: argparse.Namespace, trials: int) -> int:
    """``rths vrths --write-plants``: the trials' plants as model files."""
    from rths_substructure.studies.vrths import BenchmarkError, write_trial_plants

    try:
        paths = write_trial_plants(
            Path(args.out), trials=trials, seed=args.seed, rate_hz=args.rate, sampling=args.sampling
        )
    except BenchmarkError as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    print(
        f'{len(paths)} plants (trial 1 nominal, {len(paths) - 1} drawn with seed {args.seed}) at '
        f'{args.rate:g} Hz, {args.sampling} sampling, in {args.out}: rths design --type fir '
        f'--rate {args.rate:g} --model {paths[0]} --robust-models {args.out} --max-gain G ...'
    )
    return ExitCode.OK


def _run_specs(
    args: argparse.Namespace,
    specs: list[TrialSpec],
    parsed: dict[str, CompensatorSpec],
    designs: dict[str, CompensatorDesign],
) -> list[TrialResult]:
    """The trials, in process or through the graph (``--graph``), under a progress bar."""
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.vrths import run_trials, run_trials_graph

    bar = progress_bar(len(specs))
    try:
        if args.graph:
            return run_trials_graph(
                specs,
                compensators=parsed,
                config_dir=Path(args.config_dir),
                data_dir=Path(args.data_dir),
                out_dir=Path(args.out),
                domain_id=args.domain_id,
                progress=lambda _: bar.update(),
            )
        return run_trials(
            specs,
            designs=designs,
            config_dir=Path(args.config_dir),
            data_dir=Path(args.data_dir),
            executor=executor_of(args),
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()


def run_benchmark(args: argparse.Namespace) -> int:
    """``rths vrths``."""
    from rths_substructure.studies.vrths import RECORDS, TrialSpec, design_for
    from rths_substructure.studies.vrths_outputs import write_figures, write_tables

    if args.all and args.compensator:
        print('error: --all runs its own compensators; leave out --compensator', file=sys.stderr)
        return ExitCode.REFUSED
    if args.graph and args.executor != 'local':
        print(
            'error: --graph runs the trials one after another on this machine (each takes '
            'its cores); --executor applies to in-process trials',
            file=sys.stderr,
        )
        return ExitCode.REFUSED
    trials = CAMPAIGN_TRIALS if args.all and args.trials is None else (args.trials or 1)
    if args.write_plants:
        return _write_plants(args, trials)
    if trials < 1:
        print(f'error: --trials: must be >= 1, got {trials}', file=sys.stderr)
        return ExitCode.REFUSED
    out = Path(args.out)
    cases = [1, 2, 3, 4] if args.case == 0 or (args.all and args.case is None) else [args.case or 1]
    start = time.perf_counter()
    try:
        parsed = {
            label: parse_compensator(text)[1] for label, text in requested_compensators(args, out)
        }
        designs = {label: design_for(label, spec) for label, spec in parsed.items()}
        specs = [
            TrialSpec(
                case=case,
                record=args.record,
                trial=trial,
                seed=args.seed,
                compensator=label,
                noise=not args.no_noise,
                intensity=args.intensity,
                duration_s=args.duration,
            )
            for label in designs
            for case in cases
            for trial in range(1, trials + 1)
        ]
        results = _run_specs(args, specs, parsed, designs)
    except ValueError as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    summary = write_tables(results, out)
    write_figures(results[0], results, out)
    print((out / 'benchmark.md').read_text(encoding='utf-8'), end='')
    invalid = [r for r in results if not r.valid]
    for r in invalid:
        print(f'invalid: {r.spec.compensator} case {r.spec.case} trial {r.spec.trial}: {r.outcome}')
    seconds = time.perf_counter() - start
    where = 'through the node graph' if args.graph else 'in process'
    print(
        f'{len(results)} trials {where} ({len(summary)} groups, records: {", ".join(RECORDS)} '
        f'offered) in {seconds:.0f} s; tables and figures in {out}'
    )
    return ExitCode.OK if not invalid else ExitCode.FAILED


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths vrths``."""
    parser.add_argument(
        '--case',
        type=int,
        default=None,
        choices=(0, 1, 2, 3, 4),
        help='partitioning case 1-4 (0: all four; default 1, with --all all four)',
    )
    parser.add_argument('--record', default='elcentro', choices=('elcentro', 'kobe', 'morgan_hill'))
    parser.add_argument(
        '--trials',
        type=int,
        default=None,
        help='trial 1 nominal, later perturbed (default 1, with --all 20)',
    )
    parser.add_argument(
        '--compensator',
        action='append',
        help='TYPE[:name=value,...] or a design file; repeat for several (default: sample)',
    )
    parser.add_argument('--intensity', type=float, default=0.4, help='ground-motion scale')
    parser.add_argument(
        '--duration', type=float, default=0.0, help='play only the first seconds (0: all)'
    )
    parser.add_argument('--seed', type=int, default=1, help='seed of the draws and the noise')
    parser.add_argument('--no-noise', action='store_true', help='without the sensor noise')
    add_executor_options(parser)
    parser.add_argument(
        '--all',
        action='store_true',
        help=(
            'the campaign: cases 1-4, 20 trials, the sample controller, FIR LS n = 200 at 32 and '
            '64 Hz, the adaptive FIR (32 Hz, redesigned every 2 s), NPZ-Ignore, ZPETC, ZMETC and '
            'model-based feedforward designed from rths identify on the benchmark plant'
        ),
    )
    parser.add_argument(
        '--model',
        default='',
        help='with --all: an identified model file instead of identifying the plant now',
    )
    parser.add_argument(
        '--graph',
        action='store_true',
        help='through the node graph (lock-step, one trial after another; a run folder each)',
    )
    parser.add_argument(
        '--domain-id', type=domain_id, default=None, help='ROS_DOMAIN_ID with --graph'
    )
    parser.add_argument('--config-dir', default='config', help='folder holding vrths/case_N.yaml')
    parser.add_argument('--data-dir', default='data', help='folder holding ground_motions/vrths')
    parser.add_argument(
        '--write-plants',
        action='store_true',
        help=(
            'write the transfer system of trials 1..--trials (1 nominal, later the draws of '
            'its uncertainty with --seed) as model files in --out, at --rate and --sampling, '
            'for rths design --type fir --robust-models FOLDER; nothing is run'
        ),
    )
    parser.add_argument(
        '--rate', type=rate_hz_option, default=4096.0, help='with --write-plants (Hz)'
    )
    parser.add_argument(
        '--sampling', default='tick', choices=('tick', 'end_of_hold'), help='with --write-plants'
    )
    parser.add_argument('--out', required=True, help='folder for the tables and figures')
    parser.set_defaults(func=run_benchmark)
