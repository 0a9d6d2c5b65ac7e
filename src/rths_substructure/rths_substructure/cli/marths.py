"""``rths marths``: the multi-axial RTHS benchmark (maRTHS) in process, its tables and figures."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rths_compensator.cli import rate_hz_option
from rths_msgs_py.errors import ExitCode

if TYPE_CHECKING:
    from rths_compensator.design.mimo_fir import MimoFirDesign
    from rths_substructure.studies.marths import ChannelCompensator

TRIM_COVARIANCE_SCALE = 1e3
"""The adaptive MIMO FIR's loops start less far from their calibration than RoDeAC's (1e6)."""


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
        choices=(
            'none',
            'mimo_fir',
            'mimo_fir_adaptive',
            'decentralised_fir',
            'rodeac',
            'rodeac_calibrated',
        ),
        help=(
            'none: the command is the target; mimo_fir: the FIR matrix designed on the 2x2 '
            'model identified now from the nominal plant; mimo_fir_adaptive: that FIR matrix '
            'after a RoDeAC loop per actuator that adapts its target (calibrated with it); '
            "decentralised_fir: the paper's FIR "
            "(LS) per actuator, each on its diagonal entry of that model; rodeac: the lab's "
            "RoDeAC with the benchmark package's stored start parameters; rodeac_calibrated: "
            "RoDeAC calibrated now as the package's offline calibration does (99 runs)"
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
        '--trim-covariance-scale',
        type=float,
        default=TRIM_COVARIANCE_SCALE,
        help="mimo_fir_adaptive: the loops' start covariance over their calibration's",
    )
    parser.add_argument('--config-dir', default='config', help='folder holding marths/')
    parser.add_argument('--data-dir', default='data', help='folder holding ground_motions/vrths')
    parser.add_argument('--out', required=True, help='folder for the tables and figures')
    parser.set_defaults(func=run_marths)


def run_marths(args: argparse.Namespace) -> int:
    """Run the trials without compensation; write ``marths.csv``, ``marths.md`` and figures."""
    from rths_substructure.studies.marths import MarthsError, MarthsTrial, run_marths_trial
    from rths_substructure.studies.marths_outputs import write_marths_outputs

    if args.trials < 1:
        print('error: --trials: must be at least 1', file=sys.stderr)
        return ExitCode.REFUSED
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    started = time.monotonic()
    factory = None
    if args.compensator != 'none':
        try:
            factory = _compensator(args, out)
        except ValueError as err:
            print(f'error: {err}', file=sys.stderr)
            return ExitCode.REFUSED
    for trial in range(1, args.trials + 1):
        spec = MarthsTrial(
            record=args.record,
            scale=args.scale,
            trial=trial,
            seed=args.seed,
            rate_hz=args.rate,
            noise=not args.no_noise,
            duration_s=args.duration,
        )
        try:
            result = run_marths_trial(
                spec,
                config_dir=Path(args.config_dir),
                data_dir=Path(args.data_dir),
                compensator=factory,
                keep_series=trial == 1,
            )
        except (MarthsError, ValueError) as err:
            print(f'error: {err}', file=sys.stderr)
            return ExitCode.REFUSED
        results.append(result)
        j1 = result.criteria.j1_ms
        print(
            f'trial {trial}/{args.trials}: J1 {j1[0]:.1f} / {j1[1]:.1f} ms, J2 '
            f'{result.criteria.j2_pct[0]:.2f} / {result.criteria.j2_pct[1]:.2f} %, J7 '
            f'{result.criteria.j7_pct[0]:.2f} / {result.criteria.j7_pct[1]:.2f} %'
        )
    for line in write_marths_outputs(results, out, compensator=args.compensator):
        print(line)
    print(f'{len(results)} trial(s) in {time.monotonic() - started:.1f} s; tables in {out}')
    return ExitCode.OK


def _compensator(args: argparse.Namespace, out: Path) -> Callable[[], ChannelCompensator]:
    """The compensator asked for, designed on the model identified now.

    What was identified and designed is printed; the decentralised designs' model files go to
    ``out/models``.
    """
    from rths_compensator.design.mimo_fir import MimoFirFilter
    from rths_substructure.studies.marths import (
        Decentralised,
        MarthsTrial,
        decentralised_for,
        identify_nominal,
        mimo_fir_for,
    )

    if args.compensator in ('rodeac', 'rodeac_calibrated'):
        return _rodeac(args)
    model, said = identify_nominal(MarthsTrial(rate_hz=args.rate, noise=not args.no_noise))
    for line in said:
        print(line)
    if args.compensator in ('mimo_fir', 'mimo_fir_adaptive'):
        design, line = mimo_fir_for(
            model,
            n_taps=args.n_taps,
            fc_hz=args.fc,
            stopband_weight=args.stopband_weight,
            robust_draws=args.robust_draws,
        )
        print(line)
        if args.compensator == 'mimo_fir_adaptive':
            return _trimmed(args, design)
        return lambda: MimoFirFilter(design)
    designs, line = decentralised_for(
        model,
        'fir',
        {'scheme': 'ls', 'n_taps': args.n_taps, 'fc_hz': args.fc},
        folder=out / 'models',
    )
    print(line)
    return lambda: Decentralised(designs)


def _rodeac(args: argparse.Namespace) -> Callable[[], ChannelCompensator]:
    """RoDeAC with the stored or a new calibration; its taps' DC gains are printed."""
    from rths_substructure.studies.marths_rodeac import (
        Rodeac,
        benchmark_rodeac,
        calibrate_rodeac,
    )

    if args.compensator == 'rodeac':
        calibration = benchmark_rodeac(Path(args.config_dir))
    else:
        started = time.monotonic()
        calibration = calibrate_rodeac(
            config_dir=Path(args.config_dir),
            data_dir=Path(args.data_dir),
            rate_hz=args.rate,
            noise=not args.no_noise,
        )
        print(f'RoDeAC calibration in {time.monotonic() - started:.1f} s')
    gains = ' / '.join(f'{sum(theta):.4f}' for theta in calibration.theta0)
    print(f'RoDeAC from {calibration.source}: start taps of DC gain {gains}')
    rate = args.rate
    return lambda: Rodeac(calibration, rate)


def _trimmed(args: argparse.Namespace, design: MimoFirDesign) -> Callable[[], ChannelCompensator]:
    """The MIMO FIR after RoDeAC loops calibrated through it (the package's 99 runs)."""
    from rths_compensator.design.mimo_fir import MimoFirFilter
    from rths_substructure.studies.marths_rodeac import TrimmedMimoFir, calibrate_rodeac

    started = time.monotonic()
    calibration = calibrate_rodeac(
        config_dir=Path(args.config_dir),
        data_dir=Path(args.data_dir),
        rate_hz=args.rate,
        noise=not args.no_noise,
        shaping=lambda targets: MimoFirFilter.commands(design, targets),
        covariance_scale=args.trim_covariance_scale,
    )
    gains = ' / '.join(f'{sum(theta):.4f}' for theta in calibration.theta0)
    print(
        f'adaptive loops {calibration.source} through the MIMO FIR in '
        f'{time.monotonic() - started:.1f} s: start taps of DC gain {gains}'
    )
    rate = args.rate
    return lambda: TrimmedMimoFir(design, calibration, rate)
