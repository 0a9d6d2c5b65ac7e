"""The command noise a design will carry in an RTHS: sensor noise through the whole loop.

In an RTHS the measured force closes the numerical substructure's next step, so force-sensor
noise reaches the desired displacement and the compensator amplifies it into the command (and
displacement-sensor noise reaches a feedback compensator's command directly). The loop is
linear (frame, plant model, compensator), so the noise's share of the command is exactly the
difference between the same test run with and without the sensor noise. The prediction runs
the experiment in process with the design's own plant model as the actuator (the ARX model,
which already holds its data's sampling convention), not the simulated one: it is what the
design promises before any test.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rths_actuator_sim.sensors import SensorNoise
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.identification.arx_fit import IdentificationError
from rths_compensator.identification.model_files import model_sampling, read_model
from rths_compensator.runtime.compensator import Compensator
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.models.plants import arx_to_discrete
from rths_substructure.analysis.results import rms_above
from rths_substructure.experiment.config import Experiment
from rths_substructure.experiment.in_process import run_structure
from rths_substructure.plans import StructurePlan


class NoiseCostError(RthsError, ValueError):
    """A design or experiment the command noise cannot be predicted for (named)."""


@dataclass(frozen=True, kw_only=True)
class ExpectedCommandNoise:
    """The command noise a design is expected to carry in an RTHS, for a stated sensor noise.

    Attributes:
        displacement_std_m: The displacement-sensor noise assumed (rms).
        force_std_n: The force-sensor noise assumed (rms).
        command_rms_m: RMS of the noise's share of the command.
        command_rms_above_fc_m: The same above ``above_hz``.
        above_hz: The design's ``fc_hz`` (or the run's band edge without one).
        experiment: The experiment file it was predicted on.

    """

    displacement_std_m: float
    force_std_n: float
    command_rms_m: float
    command_rms_above_fc_m: float
    above_hz: float
    experiment: str

    def as_json(self) -> dict[str, Any]:
        """The entry of a design report (``expected_command_noise``)."""
        return {
            'displacement_std_m': self.displacement_std_m,
            'force_std_n': self.force_std_n,
            'command_rms_m': self.command_rms_m,
            'command_rms_above_fc_m': self.command_rms_above_fc_m,
            'above_hz': self.above_hz,
            'through': f'the RTHS of {self.experiment}, in process, on the design model',
        }


def _design_model(raw: str, experiment: Experiment) -> ArxModel:
    """The design's model file (relative to the experiment's folder if not found as given).

    Raises:
        NoiseCostError: A model that cannot be read, or one identified in another sampling
            convention than the experiment's actuator measures in.

    """
    path = Path(raw)
    if not (path.is_absolute() or path.exists()):
        path = experiment.path.parent / raw
    try:
        model = read_model(path)
        recorded = model_sampling(path)
    except IdentificationError as err:
        raise NoiseCostError(f'model_file: {err}') from None
    if recorded != experiment.actuator.sampling:
        msg = (
            f'model_file: {path} was identified from {recorded} data and {experiment.path} '
            f'measures in {experiment.actuator.sampling}: predict in one convention'
        )
        raise NoiseCostError(msg)
    return model


def expected_command_noise(
    design: CompensatorDesign,
    experiment: Experiment,
    *,
    displacement_std_m: float,
    force_std_n: float,
    seed: int = 7,
) -> ExpectedCommandNoise:
    """The command noise ``design`` carries in ``experiment``'s RTHS for this sensor noise.

    Args:
        design: A design made from an identified model (``model_file`` in its parameters).
        experiment: An RTHS of the paper's frame (structure mode).
        displacement_std_m: The displacement-sensor noise (rms, m).
        force_std_n: The force-sensor noise (rms, N).
        seed: Seed of the noise.

    Returns:
        The noise's share of the command, in total and above the design's cut-off.

    Raises:
        NoiseCostError: No model file, not a structure-mode RTHS, negative noise, or a model
            recorded in another sampling convention than the experiment's actuator.

    """
    raw = str(design.parameters.get('model_file', ''))
    if not raw:
        msg = f'{design.type}: no model_file: the command noise is predicted on the design model'
        raise NoiseCostError(msg)
    if not isinstance(experiment.plan, StructurePlan):
        msg = f'{experiment.path}: substructure.mode: an RTHS (structure mode) is needed here'
        raise NoiseCostError(msg)
    for name, value in (('displacement_std_m', displacement_std_m), ('force_std_n', force_std_n)):
        if not np.isfinite(value) or value < 0:
            msg = f'{name}: the sensor noise must be finite and >= 0, got {value!r}'
            raise NoiseCostError(msg)
    model = _design_model(raw, experiment)
    plant = arx_to_discrete(model, rate_hz=experiment.rate_hz)
    specimen = experiment.actuator.specimen
    structure = experiment.plan  # a StructurePlan (checked above), for the closure

    def command(noise: SensorNoise) -> np.ndarray:
        actuator = ActuatorSimulator(
            plant=plant, specimen=specimen, noise=noise, sampling='end_of_hold'
        )
        record = run_structure(
            structure.substructure(),
            compensator=Compensator(design),
            actuator=actuator,
        )
        if record.steps != structure.steps:
            msg = f'{experiment.path}: the RTHS on the design model stopped at {record.steps}'
            raise NoiseCostError(msg)
        return record.command

    clean = command(SensorNoise())
    noisy = command(
        SensorNoise(displacement_std_m=displacement_std_m, force_std_n=force_std_n, seed=seed)
    )
    share = noisy - clean
    fc = design.parameters.get('fc_hz')
    above = float(fc) if fc else float(experiment.plan.band_hz[1])
    return ExpectedCommandNoise(
        displacement_std_m=displacement_std_m,
        force_std_n=force_std_n,
        command_rms_m=float(np.sqrt(np.mean(share**2))),
        command_rms_above_fc_m=rms_above(share, rate_hz=experiment.rate_hz, above_hz=above),
        above_hz=above,
        experiment=str(experiment.path),
    )
