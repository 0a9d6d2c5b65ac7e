"""``rths design``: one compensator into a design file; ``rths export``: a design out (no rclpy).

The options are the registered compensator types' parameters
(:func:`rths_compensator.registry.parameter_specs`): each parameter's option, type, default
and help come from its :class:`~rths_msgs_py.params.ParameterSpec`. ``rths design --export``
and ``rths export`` write a design for a lab's controller
(:mod:`rths_compensator.design.export`: MATLAB/Simulink, CSV, JSON, C).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from rths_compensator.compensators.fir import cross_check
from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    check_improvement,
    write_design,
)
from rths_compensator.design.export import (
    DEFAULT_NAME,
    FORMATS,
    ExportError,
    default_target,
    export_design,
    export_targets,
    read_design_file,
)
from rths_compensator.registry import (
    CompensatorSpec,
    DesignContext,
    build_design,
    compensator_types,
    parameter_specs,
    type_names,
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


def cmd_design(
    args: argparse.Namespace,
    *,
    amend: Callable[[CompensatorDesign], CompensatorDesign] | None = None,
) -> int:
    """``rths design``.

    Args:
        args: The parsed options.
        amend: Applied to the design before its file is written (``rths design --noise-in``
            adds its prediction to the report); a ``ValueError`` from it refuses the design.

    """
    given = {
        spec.name: getattr(args, spec.name)
        for spec in parameter_specs()
        if getattr(args, spec.name, None) is not None
    }
    out = Path(args.out)
    try:
        export_to = _design_outputs(args, out)
    except ExportError as err:
        return _refuse(str(err))
    if args.pareto:
        return _pareto(args, given)
    try:
        spec = CompensatorSpec.of(args.type, **given)
        design = build_design(spec, rate_hz=args.rate)
        check_improvement(design)  # refused as the node refuses it
        if args.cross_check:
            cross = cross_check(spec, DesignContext(rate_hz=args.rate))
            design = replace(design, report={**design.report, 'cross_check': cross})
        if amend is not None:
            design = amend(design)
        _write_design_file(out, design)
    except (CompensatorError, ValueError) as err:
        return _refuse(str(err))
    _print_solutions(design.report)
    print(', '.join(f'{k} {v:.4g}' for k, v in design.report.items() if isinstance(v, float)))
    print(f'design: {args.out}')
    if export_to is not None:
        try:
            written = export_design(
                design, fmt=args.export, out=export_to, name=args.name or DEFAULT_NAME
            )
        except ExportError as err:
            return _refuse(str(err))
        print(f'export: {", ".join(map(str, written))}')
    return ExitCode.OK


def _design_outputs(args: argparse.Namespace, out: Path) -> Path | None:
    """``rths design``'s outputs checked before the design: where to export (or ``None``).

    Raises:
        ExportError: ``--export`` with ``--pareto``, ``--name`` without ``--export c``, a
            design file that is a folder, or a bad export target.

    """
    if args.export and args.pareto:
        msg = '--export: not with --pareto (export one design file)'
        raise ExportError(msg)
    if args.name is not None and args.export != 'c':
        msg = '--name: only with --export c'
        raise ExportError(msg)
    if args.pareto:
        return None
    if out.is_dir():
        msg = f'--out: {out} is a folder; give the design file to write (YAML)'
        raise ExportError(msg)
    return _export_target(out, args.export, args.name, given_out=None) if args.export else None


def _write_design_file(path: Path, design: CompensatorDesign) -> None:
    """:func:`write_design`, an unwritable path refused in one line.

    Raises:
        ExportError: The file cannot be written (its reason).

    """
    try:
        write_design(path, design)
    except OSError as err:
        msg = f'--out: {path}: cannot write ({err.strerror or err})'
        raise ExportError(msg) from None


def _refuse(message: str) -> int:
    """Print ``error: message`` (one line) and return the refusal's exit code."""
    print(f'error: {message}', file=sys.stderr)
    return ExitCode.REFUSED


def _export_target(
    design_file: Path, fmt: str, name: str | None, *, given_out: Path | None
) -> Path:
    """Where to export (``given_out`` or beside the design file), checked before writing.

    Raises:
        ExportError: ``--name`` without ``c`` or not a C identifier, a target that is a
            folder, or an export that would overwrite the design file.

    """
    if name is not None and fmt != 'c':
        msg = f'--name: only with the c format, not {fmt}'
        raise ExportError(msg)
    target = given_out if given_out is not None else default_target(design_file, fmt=fmt)
    for path in export_targets(fmt=fmt, out=target, name=name or DEFAULT_NAME):
        if path.resolve() == design_file.resolve():
            msg = f'{path}: is the design file; the export would overwrite it (give --out)'
            raise ExportError(msg)
    return target


def cmd_export(args: argparse.Namespace) -> int:
    """``rths export``."""
    source = Path(args.design)
    try:
        target = _export_target(
            source, args.format, args.name, given_out=Path(args.out) if args.out else None
        )
        design = read_design_file(source, known_types=type_names())
        written = export_design(design, fmt=args.format, out=target, name=args.name or DEFAULT_NAME)
    except (ExportError, CompensatorError) as err:
        return _refuse(str(err))
    print(f'export: {", ".join(map(str, written))}')
    return ExitCode.OK


def _pareto(args: argparse.Namespace, given: dict[str, Any]) -> int:
    """``rths design --pareto``: the FIR at several gain bounds, a table and a plot."""
    import csv

    from rths_compensator.pareto import pareto_front, plot_front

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


def rate_hz_option(text: str) -> float:
    """``--rate``: a positive, finite loop rate in Hz."""
    try:
        value = float(text)
    except ValueError:
        msg = f'expected a rate in Hz, got {text!r}'
        raise argparse.ArgumentTypeError(msg) from None
    if not (math.isfinite(value) and value > 0):
        msg = f'must be a positive rate in Hz, got {text}'
        raise argparse.ArgumentTypeError(msg)
    return value


def configure_design(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths design``: the registered types' parameters as options."""
    kinds = [kind for kind in compensator_types() if kind.designable]
    parser.description = 'Types: ' + '; '.join(f'{k.name}: {k.summary}' for k in kinds)
    parser.add_argument('--type', required=True, choices=[k.name for k in kinds])
    users: dict[str, list[str]] = {}
    for kind in kinds:
        for spec in kind.all_parameters:
            users.setdefault(spec.name, []).append(kind.name)
    for spec in parameter_specs():
        if spec.name not in users:
            continue
        extra: dict[str, Any] = {'choices': spec.allowed_choices} if spec.allowed_choices else {}
        parser.add_argument(
            spec.option,
            dest=spec.name,
            type=type(spec.default),
            default=None,
            help=f'{spec.description} [{", ".join(users[spec.name])}; default {spec.default!r}]',
            **extra,
        )
    parser.add_argument('--rate', type=rate_hz_option, default=1024.0, help='loop rate (Hz)')
    parser.add_argument(
        '--cross-check',
        action='store_true',
        help="fir: also solve with SLSQP (the paper's literal Eqs. 12-14 and the pointwise "
        'form, from NPZ-Ignore) and report both beside the convex optimum',
    )
    parser.add_argument(
        '--pareto',
        action='store_true',
        help='fir: design at several max_gain bounds and write pareto.csv and pareto.png to '
        '--out (a folder): delay and RMS error against peak gain and noise gain',
    )
    parser.add_argument(
        '--bounds',
        default='',
        help='with --pareto: the bounds, comma-separated (default: '
        '0.3, 0.1, ... 0.001 of the unbounded peak gain)',
    )
    parser.add_argument('--out', required=True, help='design file to write (YAML)')
    parser.add_argument(
        '--export',
        choices=FORMATS,
        default=None,
        help='also export the design beside --out (comp.yaml: comp.mat, comp.csv, comp.json; '
        "c: NAME.h and NAME.c in --out's folder)",
    )
    parser.add_argument(
        '--name',
        default=None,
        help=f'with --export c: the C prefix of the files, types and functions '
        f'(a C identifier; default {DEFAULT_NAME})',
    )
    parser.set_defaults(func=cmd_design)


def configure_export(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths export``."""
    parser.description = (
        'mat: Numerator/Denominator (padded to one length, for a Simulink '
        'Discrete Filter or Discrete Transfer Fcn block), Ts, rate_hz, type, taps (fir), '
        'FeedbackNumerator/FeedbackDenominator; csv: array,index,value rows; json: the '
        'coefficients and the report figures; c: NAME.h and NAME.c, a C99 filter without '
        'heap (NAME_reset, NAME_step; NAME_feedback_* for a feedback filter).'
    )
    parser.add_argument('design', help='the design file (YAML, from rths design)')
    parser.add_argument('--format', required=True, choices=FORMATS, help='the export format')
    parser.add_argument(
        '--name',
        default=None,
        help=f'c: the prefix of the files, types and functions (a C identifier; default '
        f'{DEFAULT_NAME})',
    )
    parser.add_argument(
        '--out',
        default=None,
        help='the file to write (mat, csv, json; default: beside the design file, its suffix '
        "changed) or the folder (c; default: the design file's folder)",
    )
    parser.set_defaults(func=cmd_export)
