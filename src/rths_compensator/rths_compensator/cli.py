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
    if args.pareto:
        return _pareto(args, given)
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


def _pareto(args: argparse.Namespace, given: dict[str, Any]) -> int:
    """``rths design --pareto``: the FIR at several gain bounds, a table and a plot."""
    import csv

    from rths_compensator.design.pareto import pareto_front, plot_front

    try:
        bounds = [float(b) for b in args.bounds.split(',')] if args.bounds else None
    except ValueError:
        print(f'error: --bounds: expected numbers separated by commas, got {args.bounds!r}')
        return ExitCode.REFUSED
    out = Path(args.out)
    try:
        points = pareto_front(
            CompensatorSpec.of(args.type, **given), rate_hz=args.rate, bounds=bounds
        )
    except (CompensatorError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    out.mkdir(parents=True, exist_ok=True)
    with (out / 'pareto.csv').open('w', newline='', encoding='utf-8') as handle:
        writer = csv.DictWriter(handle, fieldnames=list(points[0].row()))
        writer.writeheader()
        writer.writerows(p.row() for p in points)
    plot_front(
        {f'n {given.get("n_taps", 200)}, fc {given.get("fc_hz", 64.0):g} Hz': points},
        out / 'pareto.png',
    )
    print(
        f'{"max_gain":>10}{"peak gain":>12}{"noise gain":>12}{"eps":>8}{"delay ms":>10}{"RMS %":>8}'
    )
    for p in points:
        if p.refused:
            print(f'{p.max_gain:>10.4g}  refused: {p.refused}')
            continue
        print(
            f'{p.max_gain or float("inf"):>10.4g}{p.peak_gain:>12.4g}{p.noise_gain:>12.4g}'
            f'{p.epsilon_reached:>8.4g}{p.delay_ms:>10.3f}{p.rms_error_pct:>8.3f}'
        )
    print(f'pareto: {out / "pareto.csv"}, {out / "pareto.png"}')
    return ExitCode.OK


def add_command(sub: Any) -> argparse.ArgumentParser:
    """Add ``design`` to the ``rths`` parser, its options from the registry; return it."""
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
    design.add_argument(
        '--pareto',
        action='store_true',
        help='fir: design at several max_gain bounds and write pareto.csv and pareto.png to '
        '--out (a folder): delay and RMS error against peak gain and noise gain',
    )
    design.add_argument(
        '--bounds',
        default='',
        help='with --pareto: the bounds, comma-separated (default: '
        '0.3, 0.1, ... 0.001 of the unbounded peak gain)',
    )
    design.add_argument('--out', required=True, help='design file to write (YAML)')
    design.set_defaults(func=cmd_design)
    return design
