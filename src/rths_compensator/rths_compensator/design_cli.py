"""``rths design``: one compensator into a design file (no rclpy)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rths_compensator.compensators import (
    COMPENSATOR_TYPES,
    DISCRETISATIONS,
    CompensatorError,
    CompensatorSpec,
    build_design,
    write_design,
)
from rths_compensator.fir_design import SCHEMES

DEFAULT_EPSILON = 0.05
"""The paper does not give its tolerance; 0.05 (|T_com - 1| <= 5 %, phase within 2.9 deg)
keeps every one of the paper's 72 designs feasible on the Eq. 16 numerator."""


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
    except (CompensatorError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    write_design(Path(args.out), design)
    report: dict[str, Any] = design.report
    opt = report.get('optimisation', {})
    if opt:
        print(
            f'{opt["solver"]}: {opt["status"]}, objective {opt["objective"]:.6g}, '
            f'{opt["solve_time_s"]:.2f} s; max passband |T_com - 1| '
            f'{opt["max_passband_error"]:.4g}, stopband peak {opt["stopband_peak_gain"]:.4g}'
        )
    print(', '.join(f'{k} {v:.4g}' for k, v in report.items() if isinstance(v, float)))
    print(f'design: {args.out}')
    return 0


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
    design.add_argument('--out', required=True, help='design file to write (YAML)')
    design.set_defaults(func=cmd_design)
