"""The maRTHS benchmark through the node graph: one trial as an experiment of three nodes.

The substructure node runs the benchmark's numerical substructure (``mode: marths``), the
compensator node the MIMO FIR of a design file (or passes the targets on), the actuator node
the test bed of the trial (``plant: marths``); the recorder writes the bag, from which the
criteria are computed (:func:`~rths_substructure.analysis.marths_criteria.recorded_signals`).
In lock-step the run performs the in-process trial's arithmetic
(:func:`~rths_substructure.studies.marths.run_marths_trial`), so the two give the same criteria.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from rths_compensator.compensators.rodeac_channels import (
    RodeacCalibration,
    RodeacDesign,
    write_rodeac_design,
)
from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.design.decentralised import write_decentralised_design
from rths_compensator.design.mimo_fir import MimoFirDesign, write_mimo_design
from rths_compensator.parameters import GAIN_LIMIT, channel_design_from_parameters
from rths_msgs_py.errors import RthsError
from rths_substructure.analysis.marths_criteria import (
    MarthsCriteriaError,
    marths_criteria,
    recorded_signals,
)
from rths_substructure.studies.marths import (
    VOLT_LIMIT,
    MarthsError,
    MarthsTrial,
    MarthsTrialResult,
    ground_acceleration,
    volts,
)

__all__ = ['marths_experiment', 'run_marths_trial_graph']

DESIGN_FILE = 'mimo_fir.yaml'
"""The MIMO FIR's design file in a trial's folder."""
DECENTRALISED_FILE = 'decentralised.yaml'
"""The decentralised design file in a trial's folder (each actuator's beside it)."""
RODEAC_FILE = 'rodeac.yaml'
"""RoDeAC's design file in a trial's folder (the MIMO FIR's beside it, if it has one)."""


def marths_experiment(
    spec: MarthsTrial, *, config_dir: Path, data_dir: Path, design_file: Path | None
) -> dict[str, Any]:
    """The experiment file (ROS 2 parameters) of one trial through the node graph.

    Args:
        spec: The trial.
        config_dir: The folder holding ``marths/`` (structure and setup).
        data_dir: The folder holding ``ground_motions/vrths/``.
        design_file: The design file the compensator runs, a MIMO FIR's or a decentralised
            one (``None``: the commands are the targets); ``gain_limit`` is raised to its
            peak gain where it is above the node's default, explicitly in the file.

    Raises:
        MarthsError: A bad record or scale.

    """
    ground_acceleration(spec, data_dir)  # the record and the scale, refused here if bad
    setup = str((config_dir / 'marths' / 'setup.yaml').resolve())
    record = data_dir / 'ground_motions' / 'vrths' / f'{spec.record}_accel_unscaled.csv'
    compensator: dict[str, Any] = {'type': 'none', 'channels': 2}
    if design_file is not None:
        compensator['mimo'] = {'design_file': str(design_file.resolve())}
        given = {
            'channels': 2,
            'loop_rate_hz': float(spec.rate_hz),
            'mimo.design_file': str(design_file.resolve()),
            'gain_limit': 0.0,
        }
        peak = channel_design_from_parameters(given).peak_gain()
        if peak > cast(float, GAIN_LIMIT.default):  # the design's gain, run on purpose
            compensator['gain_limit'] = float(f'{peak * 1.01:.3g}')
    return {
        '/**': {'ros__parameters': {'loop_rate_hz': float(spec.rate_hz)}},
        'substructure': {
            'ros__parameters': {
                'mode': 'marths',
                'marths': {
                    'structure_file': str((config_dir / 'marths' / 'structure.yaml').resolve()),
                    'setup_file': setup,
                    'ground_file': str(record.resolve()),
                    'ground_scale': float(spec.scale),
                },
                'ground': {'max_duration_s': float(spec.duration_s)},
            }
        },
        'compensator': {'ros__parameters': compensator},
        'actuator_sim': {
            'ros__parameters': {
                'plant': 'marths',
                'marths': {'setup_file': setup, 'sensor_noise': bool(spec.noise)},
                'transfer_system': {'trial': spec.trial, 'seed': spec.seed},
                'noise': {'seed': spec.noise_seed},
            }
        },
        'recorder': {'ros__parameters': {'storage': 'mcap'}},
    }


def run_marths_trial_graph(
    spec: MarthsTrial,
    *,
    design: MimoFirDesign | None,
    siso: tuple[CompensatorDesign, ...] = (),
    calibration: RodeacCalibration | None = None,
    config_dir: Path,
    data_dir: Path,
    out_dir: Path,
    domain_id: int | None = None,
    keep_series: bool = False,
) -> MarthsTrialResult:
    """One trial through the node graph (lock-step, the loop nodes composed in one process).

    The compensator runs, from its design file, the MIMO FIR ``design``, or the SISO designs
    ``siso`` (one per actuator, decentralised), or RoDeAC's loops from ``calibration`` (before
    ``design`` if there is one: the adaptive MIMO FIR), or none. The trial's
    folder (``out_dir``: the design file, the experiment file, the run's bag and logs) is kept.

    Raises:
        MarthsError: A bad record or scale, a run that could not start or did not finish (its
            reason; the steps up to it are in the bag), or a bag the criteria cannot be read
            from.

    """
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import run_experiment
    from rths_substructure.recording.recorded_run import read_run

    out_dir.mkdir(parents=True, exist_ok=True)
    what = f'trial {spec.trial} ({spec.record}) through the node graph'
    design_file = None
    try:
        if calibration is not None:
            design_file = out_dir / RODEAC_FILE
            write_rodeac_design(
                design_file,
                RodeacDesign(calibration=calibration, rate_hz=spec.rate_hz, mimo=design),
            )
        elif design is not None:
            design_file = out_dir / DESIGN_FILE
            write_mimo_design(design_file, design)
        elif siso:
            design_file = out_dir / DECENTRALISED_FILE
            write_decentralised_design(design_file, siso)
    except CompensatorError as err:
        raise MarthsError(f'{what}: {err}') from None
    path = out_dir / 'experiment.yaml'
    doc = marths_experiment(spec, config_dir=config_dir, data_dir=data_dir, design_file=design_file)
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    try:
        result = run_experiment(
            load_experiment(path),
            out_dir / 'run',
            domain_id=domain_id,
            compose=True,
            say=lambda _: None,
        )
        run = read_run(result.bag)
    except RthsError as err:
        raise MarthsError(f'{what}: {err}') from None
    if run.outcome != 'finished' or result.fault:
        fault = f'; fault: {result.fault}' if result.fault else ''
        msg = f'{what}: {run.outcome}{fault} (the steps run are in {result.bag})'
        raise MarthsError(msg)
    try:
        signals = recorded_signals(run)
        criteria = marths_criteria(signals, rate_hz=spec.rate_hz)
    except MarthsCriteriaError as err:
        raise MarthsError(f'{what}: {err}') from None
    peak = np.max(np.abs(volts(signals['command_mm'])), axis=0)
    return MarthsTrialResult(
        trial=spec,
        criteria=criteria,
        peak_volts=(float(peak[0]), float(peak[1])),
        realisable=not bool(np.all(peak > VOLT_LIMIT)),
        series=signals if keep_series else None,
    )
