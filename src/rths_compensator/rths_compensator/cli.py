"""``rths design``: one compensator into a design file (no rclpy).

The options are the registered compensator types' parameters
(:func:`rths_compensator.registry.parameter_specs`): each parameter's option, type, default
and help come from its :class:`~rths_msgs_py.params.ParameterSpec`.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from rths_compensator.compensators.fir import cross_check
from rths_compensator.design.compensator_design import CompensatorError, write_design
from rths_compensator.registry import (
    CompensatorSpec,
    DesignContext,
    build_design,
    compensator_types,
    parameter_specs,
)
from rths_msgs_py.errors import ExitCode

RESIDUALS = {
    'eq12_dc_error': 'Eq.12 |T(0)-1|',
    'eq13_passband_magnitude': 'Eq.13 mag',
    'eq14_passband_phase': 'Eq.14 phase',
    'max_passband_error': 'max |T-1|',
}
"""The constraint residuals printed for each solver (Eqs. 12-14 and the pointwise bound)."""


def _print_solutions(report: dict[str, Any]) -> None:
    solutions = [report['optimisation']] if 'optimisation' in report else []
    solutions += list(report.get('cross_check', {}).values())
    if not solutions:
        return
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


def cmd_design(args: argparse.Namespace) -> int:
    """``rths design``."""
    given = {
        spec.name: getattr(args, spec.name)
        for spec in parameter_specs()
        if getattr(args, spec.name, None) is not None
    }
    try:
        spec = CompensatorSpec.of(args.type, **given)
        design = build_design(spec, rate_hz=args.rate)
        if args.cross_check:
            cross = cross_check(spec, DesignContext(rate_hz=args.rate))
            design = replace(design, report={**design.report, 'cross_check': cross})
    except (CompensatorError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    write_design(Path(args.out), design)
    _print_solutions(design.report)
    print(', '.join(f'{k} {v:.4g}' for k, v in design.report.items() if isinstance(v, float)))
    print(f'design: {args.out}')
    return ExitCode.OK


def add_command(sub: Any) -> None:
    """Add ``design`` to the ``rths`` parser, its options from the registry."""
    kinds = [kind for kind in compensator_types() if kind.designable]
    design = sub.add_parser(
        'design',
        help='design a compensator into a design file',
        description='Types: ' + '; '.join(f'{k.name}: {k.summary}' for k in kinds),
    )
    design.add_argument('--type', required=True, choices=[k.name for k in kinds])
    users: dict[str, list[str]] = {}
    for kind in kinds:
        for spec in kind.all_parameters:
            users.setdefault(spec.name, []).append(kind.name)
    for spec in parameter_specs():
        if spec.name not in users:
            continue
        extra = {'choices': spec.allowed_choices} if spec.allowed_choices else {}
        design.add_argument(
            spec.option,
            dest=spec.name,
            type=type(spec.default),
            default=None,
            help=f'{spec.description} [{", ".join(users[spec.name])}; default {spec.default!r}]',
            **extra,
        )
    design.add_argument('--rate', type=float, default=1024.0, help='loop rate (Hz)')
    design.add_argument(
        '--cross-check',
        action='store_true',
        help="fir: also solve with SLSQP (the paper's literal Eqs. 12-14 and the pointwise "
        'form, from NPZ-Ignore) and report both beside the convex optimum',
    )
    design.add_argument('--out', required=True, help='design file to write (YAML)')
    design.set_defaults(func=cmd_design)
