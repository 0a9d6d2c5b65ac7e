"""``rths marths``: the multi-axial RTHS benchmark (maRTHS), in process or through the graph."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rths_compensator.cli import rate_hz_option
from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.options import add_executor_options, executor_of

if TYPE_CHECKING:
    from rths_substructure.studies.marths import MarthsTrialResult


KINDS = (
    'none',
    'mimo_fir',
    'mimo_fir_adaptive',
    'decentralised_fir',
    'decentralised',
    'rodeac',
    'rodeac_calibrated',
)
"""``--compensator``'s choices: the campaign's kinds, written here so that ``--help`` needs no
import of the studies (a test keeps the two equal)."""
CHANNEL_PLANTS = ('diagonal', 'loaded')
"""``--channel-plant``'s choices, the studies' (kept equal by the same test)."""


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths marths``."""
    parser.add_argument('--record', default='elcentro', choices=('elcentro', 'kobe', 'morgan_hill'))
    parser.add_argument('--scale', type=float, default=0.4, help='ground-motion scale')
    parser.add_argument(
        '--trials', type=int, default=1, help='trial 1 nominal, later draws of the uncertainty'
    )
    parser.add_argument('--seed', type=int, default=1, help="seed of the plant's draws")
    parser.add_argument('--rate', type=rate_hz_option, default=1024.0, help='loop rate (Hz)')
    parser.add_argument('--no-noise', action='store_true', help='without the sensor noise')
    parser.add_argument(
        '--duration', type=float, default=0.0, help='play only the first seconds (0: all)'
    )
    parser.add_argument(
        '--compensator',
        default='none',
        choices=KINDS,
        help=(
            'none: the command is the target; mimo_fir: the FIR matrix designed on the 2x2 '
            'model identified now from the nominal plant; mimo_fir_adaptive: that FIR matrix '
            'after a RoDeAC loop per actuator that adapts its target (calibrated with it); '
            "decentralised_fir: the paper's FIR (LS) per actuator, each on its diagonal entry "
            'of that model; decentralised: --channel-compensator per actuator (a model-based '
            "type on its diagonal entry); rodeac: the lab's RoDeAC with the benchmark "
            "package's stored start parameters; rodeac_calibrated: RoDeAC calibrated now as "
            "the package's offline "
            'calibration does (99 runs)'
        ),
    )
    parser.add_argument(
        '--all',
        action='store_true',
        help=(
            'the comparison campaign: none, decentralised_fir, mimo_fir, mimo_fir with 20 '
            'robust draws, mimo_fir_adaptive and rodeac on the same trials (comparison.md)'
        ),
    )
    parser.add_argument(
        '--channel-compensator',
        default='fir:scheme=ls,n_taps=200,fc_hz=20',
        help='decentralised: any registered SISO type, TYPE[:name=value,...] (e.g. zpetc, ats)',
    )
    parser.add_argument(
        '--channel-plant',
        default='diagonal',
        choices=CHANNEL_PLANTS,
        help=(
            'decentralised_fir, or decentralised with a model-based type: design each '
            "actuator on its diagonal entry of the 2x2 model, or on its channel as the others' "
            "coupling loads it when they move as the record moves them (the reference frame's "
            'response through the kinematics)'
        ),
    )
    parser.add_argument('--n-taps', type=int, default=200, help='FIR taps (of each entry)')
    parser.add_argument('--fc', type=float, default=20.0, help='FIR cut-off (Hz)')
    parser.add_argument(
        '--stopband-weight',
        type=float,
        default=1e-4,
        help='mimo_fir: weight of |P G|^2 above the cut-off',
    )
    parser.add_argument(
        '--robust-draws',
        type=int,
        default=0,
        help='mimo_fir: also serve this many draws of the uncertainty model (their mean)',
    )
    parser.add_argument(
        '--scheme',
        default='ls',
        choices=('ls', 'wls', 'mm'),
        help=(
            'mimo_fir: the convex program generalised from the paper (ls: the closed form '
            'unless a bound is given; wls; mm: the smallest stopband peak)'
        ),
    )
    parser.add_argument(
        '--channel-bound', type=float, help='mimo_fir: bound of each |T_jj - 1| below fc'
    )
    parser.add_argument(
        '--coupling-bound', type=float, help='mimo_fir: bound of the coupling |T_ij| below fc'
    )
    parser.add_argument(
        '--max-gain', type=float, help='mimo_fir: bound of every |G_ij| up to Nyquist'
    )
    parser.add_argument(
        '--trim-covariance-scale',
        type=float,
        help="mimo_fir_adaptive: the loops' start covariance over their calibration's (1e3)",
    )
    parser.add_argument(
        '--calibration-records',
        default='elcentro,kobe,morgan_hill',
        help="a calibration's records (RoDeAC's, the adaptive loops'), comma-separated",
    )
    parser.add_argument(
        '--calibration-scales', default='0.2,0.4,0.6', help="a calibration's intensities"
    )
    parser.add_argument(
        '--calibration-draws',
        type=int,
        default=10,
        help="a calibration's drawn plants besides the nominal one",
    )
    parser.add_argument(
        '--graph',
        action='store_true',
        help=(
            'run each trial through the node graph (the substructure, the compensator with '
            'its design file, the test bed; lock-step, a bag per trial under OUT/trials, '
            'with --all under OUT/trials/LABEL, one trial after another)'
        ),
    )
    parser.add_argument(
        '--noise-cost',
        action='store_true',
        help=(
            "the sensor noise's share of the commands on trial 1 (in process, run again "
            'without the noise): the command noise the compensator costs, total and above --fc; '
            'predicted on the identified 2x2 model as the plant, then on the trial plant'
        ),
    )
    parser.add_argument(
        '--no-figures',
        action='store_true',
        help="write the tables without the nominal trial's figures (seconds sooner)",
    )
    add_executor_options(parser, workers=1)
    parser.add_argument('--config-dir', default='config', help='folder holding marths/')
    parser.add_argument('--data-dir', default='data', help='folder holding ground_motions/vrths')
    parser.add_argument('--out', required=True, help='folder for the tables and figures')
    parser.set_defaults(func=run_marths)


def run_marths(args: argparse.Namespace) -> int:
    """Design, run the trials, write ``marths.csv``/``.md`` and figures (``--all``: each)."""
    from rths_substructure.cli.vrths import compensator_values
    from rths_substructure.studies.executor import ExecutorError
    from rths_substructure.studies.marths import MarthsError, MarthsTrial, MimoFirBounds
    from rths_substructure.studies.marths_campaign import (
        CAMPAIGN,
        CompensatorSettings,
        prepare,
        run_campaign,
        write_campaign,
    )
    from rths_substructure.studies.marths_outputs import write_marths_outputs
    from rths_substructure.studies.progress import progress_bar

    if args.trials < 1:
        print('error: --trials: must be at least 1', file=sys.stderr)
        return ExitCode.REFUSED
    if args.all and args.compensator != 'none':
        print('error: --all runs its own compensators; leave out --compensator', file=sys.stderr)
        return ExitCode.REFUSED
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    kinds = CAMPAIGN if args.all else ((args.compensator, args.compensator, args.robust_draws),)
    config_dir, data_dir = Path(args.config_dir), Path(args.data_dir)
    try:
        channel_type, channel_values = compensator_values(args.channel_compensator)
        settings = CompensatorSettings(
            n_taps=args.n_taps,
            fc_hz=args.fc,
            stopband_weight=args.stopband_weight,
            **(
                {}
                if args.trim_covariance_scale is None
                else {'trim_covariance_scale': args.trim_covariance_scale}
            ),
            calibration_records=tuple(r for r in args.calibration_records.split(',') if r),
            calibration_scales=tuple(float(s) for s in args.calibration_scales.split(',') if s),
            calibration_draws=args.calibration_draws,
            channel_type=channel_type,
            channel_parameters=channel_values,
            channel_plant=args.channel_plant,
            loading_record=args.record,
            bounds=(
                None
                if args.scheme == 'ls'
                and args.channel_bound is None
                and args.coupling_bound is None
                and args.max_gain is None
                else MimoFirBounds(
                    scheme=args.scheme,
                    channel_bound=args.channel_bound,
                    coupling_bound=args.coupling_bound,
                    max_gain=args.max_gain,
                )
            ),
        )
        prepared = prepare(
            kinds,
            settings=settings,
            config_dir=config_dir,
            data_dir=data_dir,
            rate_hz=args.rate,
            noise=not args.no_noise,
            folder=out,
            say=print,
        )
        specs = [
            MarthsTrial(
                record=args.record,
                scale=args.scale,
                trial=trial,
                seed=args.seed,
                rate_hz=args.rate,
                noise=not args.no_noise,
                duration_s=args.duration,
            )
            for trial in range(1, args.trials + 1)
        ]
        bar = progress_bar(len(prepared) * len(specs))
        try:
            results = (
                _through_the_graph(args, prepared, specs, out, bar=bar)
                if args.graph
                else run_campaign(
                    prepared,
                    specs,
                    config_dir=config_dir,
                    data_dir=data_dir,
                    executor=executor_of(args),
                    progress=lambda done: _progress(done, args.trials, labelled=args.all, bar=bar),
                )
            )
        finally:
            bar.close()
        if args.noise_cost and not args.all:
            from rths_substructure.studies.marths import expected_command_noise, identify_nominal

            designed = prepared[args.compensator]
            model = None if designed is None else designed.model
            if model is None:
                model, _said = identify_nominal(
                    MarthsTrial(rate_hz=args.rate, noise=not args.no_noise)
                )
            for plant in (model, None):  # predicted, then as the trial gives it
                try:
                    noise = expected_command_noise(
                        replace(specs[0], noise=True),
                        compensator=None if designed is None else designed.make,
                        above_hz=args.fc,
                        config_dir=config_dir,
                        data_dir=data_dir,
                        model=plant,
                    )
                except (MarthsError, ValueError) as err:
                    if plant is None:
                        raise
                    print(f'{args.compensator}: no command noise predicted on the model: {err}')
                    continue
                print(f'{args.compensator}: {noise.line()}')
    except (MarthsError, ExecutorError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    figures = not args.no_figures
    lines = (
        write_campaign(results, out, figures=figures)
        if args.all
        else write_marths_outputs(
            results[args.compensator], out, compensator=args.compensator, figures=figures
        )
    )
    for line in lines:
        print(line)
    count = sum(len(r) for r in results.values())
    print(f'{count} trial(s) in {time.monotonic() - started:.1f} s; tables in {out}')
    return ExitCode.OK


def _through_the_graph(
    args: argparse.Namespace,
    prepared: dict[str, Any],
    specs: list[Any],
    out: Path,
    *,
    bar: Any,
) -> dict[str, list[MarthsTrialResult]]:
    """Each compensator's trials through the node graph, one after another.

    A trial's folder is ``out/trials/trial_N`` (``--all``: ``out/trials/LABEL/trial_N``).
    """
    from rths_substructure.studies.marths_graph import run_marths_trial_graph

    results: dict[str, list[MarthsTrialResult]] = {}
    for label, compensator in prepared.items():
        folder = out / 'trials' / label if args.all else out / 'trials'
        results[label] = []
        for spec in specs:
            result = run_marths_trial_graph(
                spec,
                design=None if compensator is None else compensator.mimo,
                siso=() if compensator is None else compensator.designs,
                calibration=None if compensator is None else compensator.calibration,
                config_dir=Path(args.config_dir),
                data_dir=Path(args.data_dir),
                out_dir=folder / f'trial_{spec.trial}',
                keep_series=spec.trial == 1,
            )
            _progress((label, result), args.trials, labelled=args.all, bar=bar)
            results[label].append(result)
    return results


def _progress(
    done: tuple[str, MarthsTrialResult], trials: int, *, labelled: bool, bar: Any
) -> None:
    """One trial's line (above the progress bar, which it moves on)."""
    label, result = done
    c = result.criteria
    bar.update()
    bar.write(
        f'{label + ", " if labelled else ""}trial {result.trial.trial}/{trials}: J1 '
        f'{c.j1_ms[0]:.1f} / {c.j1_ms[1]:.1f} ms, J2 {c.j2_pct[0]:.2f} / {c.j2_pct[1]:.2f} %, '
        f'J7 {c.j7_pct[0]:.2f} / {c.j7_pct[1]:.2f} %'
    )
