"""``rths design``: one compensator into a design file, with its expected command noise.

The design options are the compensator package's (:func:`rths_compensator.cli.configure_design`);
``--noise-in`` adds the command noise the design is expected to carry in an RTHS experiment.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from rths_compensator.cli import cmd_design, configure_design
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.common import fail


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths design``: the compensator's, and the noise prediction's."""
    configure_design(parser)
    parser.add_argument(
        '--noise-in',
        metavar='CONFIG',
        default='',
        help='an RTHS experiment file: add to the report the command noise the design is '
        'expected to carry in it for --sensor-noise (through the loop, on the design model)',
    )
    parser.add_argument(
        '--sensor-noise',
        default='1e-6,10',
        metavar='DISP_M,FORCE_N',
        help='with --noise-in: the displacement (m) and force (N) sensor noise, rms',
    )
    parser.set_defaults(func=cmd_design_noise)


def _noise_request(args: argparse.Namespace) -> tuple[float, float, Any]:
    """``--sensor-noise`` and ``--noise-in``'s experiment, checked before anything is designed.

    Returns:
        Displacement noise (m), force noise (N), and the experiment (``None`` without
        ``--noise-in``).

    Raises:
        ValueError: The option that is refused, and why.

    """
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
    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_compensator.identification.model_files import model_sampling
    from rths_substructure.experiment.config import ExperimentError, load_experiment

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
    try:
        disp_m, force_n, experiment = _noise_request(args)
    except ValueError as err:
        return fail(str(err))
    if experiment is None:
        return cmd_design(args)
    from rths_substructure.studies.noise_cost import NoiseCostError, expected_command_noise

    predicted: list[Any] = []

    def with_noise(design: CompensatorDesign) -> CompensatorDesign:
        try:
            noise = expected_command_noise(
                design, experiment, displacement_std_m=disp_m, force_std_n=force_n
            )
        except (NoiseCostError, ValueError) as err:
            msg = f'--noise-in: {err}'
            raise ValueError(msg) from None
        predicted.append(noise)
        return replace(design, report={**design.report, 'expected_command_noise': noise.as_json()})

    code = cmd_design(args, amend=with_noise)
    if code != ExitCode.OK:
        return code
    (noise,) = predicted
    print(
        f'expected command noise in {args.noise_in} for {disp_m:g} m / {force_n:g} N sensor '
        f'noise: {1e6 * noise.command_rms_m:.3g} um rms, {1e6 * noise.command_rms_above_fc_m:.3g}'
        f' um above {noise.above_hz:g} Hz'
    )
    return ExitCode.OK
