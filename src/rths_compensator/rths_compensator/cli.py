"""``rths design``: one compensator into a design file (no rclpy)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from rths_compensator.design.compensators import (
    COMPENSATOR_TYPES,
    DISCRETISATIONS,
    CompensatorError,
    CompensatorSpec,
    build_design,
    cross_check_fir,
    write_design,
)
from rths_compensator.design.fir_problem import DEFAULT_EPSILON, SCHEMES
from rths_msgs_py.errors import ExitCode

RESIDUALS = {
    'eq12_dc_error': 'Eq.12 |T(0)-1|',
    'eq13_passband_magnitude': 'Eq.13 mag',
    'eq14_passband_phase': 'Eq.14 phase',
    'max_passband_error': 'max |T-1|',
}
"""The constraint residuals printed for each solver (Eqs. 12-14 and the pointwise bound)."""


def cmd_design(args: argparse.Namespace) -> int:
    """``rths design``."""
    try:
        spec = CompensatorSpec(
            type=args.type,
            model_file=args.model or '',
            scheme=args.scheme,
            n_taps=args.n,
            fc_hz=args.fc,
            epsilon=args.epsilon,
            n_freq=args.n_freq,
            stopband_bound=args.stopband_bound,
            alpha=args.alpha,
            plant_model=args.plant_model,
            discretisation=args.discretisation,
        )
        design = build_design(spec, rate_hz=args.rate)
        if args.cross_check:
            cross = cross_check_fir(spec, rate_hz=args.rate)
            design = replace(design, report={**design.report, 'cross_check': cross})
    except (CompensatorError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    write_design(Path(args.out), design)
    report: dict[str, Any] = design.report
    solutions = [report['optimisation']] if 'optimisation' in report else []
    solutions += list(report.get('cross_check', {}).values())
    if solutions:
        print(
            f'{"solver":<22}{"objective":>13}{"time s":>8}'
            + ''.join(f'{label:>15}' for label in RESIDUALS.values())
        )
        for opt in solutions:
            print(
                f'{opt["solver"]:<22}{opt["objective"]:>13.6g}{opt["solve_time_s"]:>8.2f}'
                + ''.join(f'{opt[r]:>15.4g}' for r in RESIDUALS)
                + f'  {opt["status"]}'
            )
        print(f'stopband peak {solutions[0]["stopband_peak_gain"]:.4g} (convex design)')
    print(', '.join(f'{k} {v:.4g}' for k, v in report.items() if isinstance(v, float)))
    print(f'design: {args.out}')
    return ExitCode.OK


def add_command(sub: Any) -> None:
    """Add ``design`` to the ``rths`` parser."""
    design = sub.add_parser('design', help='design a compensator into a design file')
    design.add_argument(
        '--type', required=True, choices=[t for t in COMPENSATOR_TYPES if t != 'file']
    )
    design.add_argument('--model', help='identified model file (fir, npz_ignore, zpetc, zmetc)')
    design.add_argument('--scheme', default='ls', choices=SCHEMES)
    design.add_argument('--n', type=int, default=200, help='FIR parameters n')
    design.add_argument('--fc', type=float, default=64.0, help='FIR cut-off (Hz)')
    design.add_argument('--epsilon', type=float, default=DEFAULT_EPSILON)
    design.add_argument('--n-freq', type=int, default=1024, help='design frequency points N')
    design.add_argument(
        '--stopband-bound', type=float, default=0.0, help='bound on |T_com| above fc (0: none)'
    )
    design.add_argument('--alpha', type=float, default=5.0, help='model_ff alpha')
    design.add_argument('--plant-model', default='model1', choices=('model1', 'model2'))
    design.add_argument('--discretisation', default='tustin', choices=DISCRETISATIONS)
    design.add_argument('--rate', type=float, default=1024.0, help='loop rate (Hz)')
    design.add_argument(
        '--cross-check',
        action='store_true',
        help="fir: also solve with SLSQP (the paper's literal Eqs. 12-14 and the pointwise "
        'form, from NPZ-Ignore) and report both beside the convex optimum',
    )
    design.add_argument('--out', required=True, help='design file to write (YAML)')
    design.set_defaults(func=cmd_design)
