"""RoDeAC on the maRTHS benchmark: its stored start parameters, its offline calibration.

RoDeAC (:mod:`rths_compensator.compensators.rodeac`) is the benchmark's lab baseline: one
adaptive inverse FIR per actuator, on the actuator's target and measured stroke (mm). Its start
taps and covariance are either the participant package's stored ones
(``config/marths/rodeac_initial.yaml``, :func:`benchmark_rodeac`) or made here by the package's
offline calibration (:func:`calibrate_rodeac`, the facts sheet's 5.3): the numerical
substructure under each record and intensity with no feedback force, its actuator targets
played by each calibration plant with the command equal to the target and the sensor noise
added, and each actuator's least-squares fit averaged over the runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import yaml

from rths_compensator.compensators.rodeac import (
    COVARIANCE_SCALE,
    N_TAPS,
    calibrate,
)
from rths_compensator.compensators.rodeac_channels import (
    RodeacCalibration,
    calibration_from_mapping,
)
from rths_compensator.design.compensator_design import CompensatorError
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.marths_plant import sensor_noise_std_mm, trial_plant
from rths_substructure.dynamics.fe_structure import NewmarkAverageAcceleration
from rths_substructure.dynamics.marths_frame import (
    INTERFACE_DOFS,
    marths_numerical,
    marths_reference,
)
from rths_substructure.studies.marths import (
    NOISE_SEED,
    RATE_HZ,
    RECORDS,
    MarthsError,
    MarthsTrial,
    ground_acceleration,
    hold_response,
    marths_setup,
)

CALIBRATION_SCALES = (0.2, 0.4, 0.6)
"""The calibration's intensities (the package's)."""
CALIBRATION_DRAWS = 10
"""Uncertain plants of the calibration besides the nominal one (the package's)."""
CALIBRATION_SEED = 5300
"""Seed of the calibration's plant draws: other plants than the trials' (seed 1)."""


def benchmark_rodeac(config_dir: Path) -> RodeacCalibration:
    """The participant package's stored start parameters (``marths/rodeac_initial.yaml``).

    Raises:
        MarthsError: A missing file or field, or one of the wrong shape (named).

    """
    path = config_dir / 'marths' / 'rodeac_initial.yaml'
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        msg = f'{path}: {err}'
        raise MarthsError(msg) from None
    if not isinstance(doc, dict):
        msg = f'{path}: expected a mapping with actuators'
        raise MarthsError(msg)
    try:
        return calibration_from_mapping(
            doc,
            where=str(path),
            channels=2,
            n_taps=int(N_TAPS.default),
            source='the benchmark package (Initial_parameters)',
        )
    except CompensatorError as err:
        raise MarthsError(str(err)) from None


def _calibration(
    thetas: Sequence[FloatArray], covariances: Sequence[FloatArray], *, source: str
) -> RodeacCalibration:
    return RodeacCalibration(
        theta0=tuple(tuple(float(v) for v in t) for t in thetas),
        p0=tuple(tuple(tuple(float(v) for v in row) for row in p) for p in covariances),
        source=source,
    )


def calibration_targets(
    record: str, scale: float, *, config_dir: Path, data_dir: Path, rate_hz: float = RATE_HZ
) -> FloatArray:
    """The actuators' targets (mm, ``(steps, 2)``) of the numerical substructure alone.

    The numerical substructure under the record with no feedback force, its interface pose
    through the exact kinematics: what the package's calibration model plays.

    Raises:
        MarthsError: A bad record or scale.

    """
    accel = ground_acceleration(MarthsTrial(record=record, scale=scale, rate_hz=rate_hz), data_dir)
    coupler = marths_setup(config_dir)
    numerical = marths_numerical(marths_reference(config_dir))
    step = NewmarkAverageAcceleration(numerical, rate_hz=rate_hz)
    x, theta = numerical.index(INTERFACE_DOFS['x']), numerical.index(INTERFACE_DOFS['theta'])
    force = np.zeros(numerical.size)
    targets = np.empty((accel.size, 2))
    for k in range(accel.size):
        u = step.step(float(accel[k]), force)
        targets[k] = 1000.0 * coupler.to_actuators(u[x], -u[theta])
    return targets


def calibrate_rodeac(
    *,
    config_dir: Path,
    data_dir: Path,
    records: Sequence[str] = RECORDS,
    scales: Sequence[float] = CALIBRATION_SCALES,
    draws: int = CALIBRATION_DRAWS,
    seed: int = CALIBRATION_SEED,
    rate_hz: float = RATE_HZ,
    noise: bool = True,
    shaping: Callable[[FloatArray], FloatArray] | None = None,
    covariance_scale: float = float(COVARIANCE_SCALE.default),
) -> RodeacCalibration:
    """The package's offline calibration: every record, intensity and plant, averaged.

    Each run plays one record's targets at one intensity (:func:`calibration_targets`) on one
    plant (the nominal, then ``draws`` draws of the uncertainty with ``seed``) with the command
    equal to the target (or ``shaping`` of the targets: the loops then fit what is left of the
    plant after it), adds the sensor noise (one sequence on both strokes, as in a trial), and
    fits each actuator (:func:`rths_compensator.compensators.rodeac.calibrate`, in mm, with
    ``covariance_scale``: the package's by default).

    Raises:
        MarthsError: A bad record, scale or count.

    """
    if draws < 0 or not records or not scales:
        msg = 'calibration: needs a record, an intensity and draws >= 0'
        raise MarthsError(msg)
    plants = [
        trial_plant(trial, seed=seed).discretise(rate_hz=rate_hz) for trial in range(1, draws + 2)
    ]
    std = sensor_noise_std_mm(rate_hz) if noise else 0.0
    pairs: list[list[tuple[FloatArray, FloatArray]]] = [[], []]
    for r, record in enumerate(records):
        for s, scale in enumerate(scales):
            targets = calibration_targets(
                record, scale, config_dir=config_dir, data_dir=data_dir, rate_hz=rate_hz
            )
            commands = targets if shaping is None else shaping(targets)
            for p, plant in enumerate(plants):
                measured = hold_response(plant.a, plant.b, plant.c, commands)
                sensor = np.random.default_rng([NOISE_SEED, seed, r, s, p])
                noise = np.asarray(sensor.standard_normal(targets.shape[0]), dtype=float) * std
                measured = measured + noise[:, None]
                for i in range(2):
                    pairs[i].append((targets[:, i], measured[:, i]))
    fits = [
        calibrate(channel, n_taps=int(N_TAPS.default), covariance_scale=covariance_scale)
        for channel in pairs
    ]
    runs = len(records) * len(scales) * len(plants)
    return _calibration(
        [f[0] for f in fits],
        [f[1] for f in fits],
        source=f'calibrated here: {runs} runs ({", ".join(records)} x {len(scales)} intensities '
        f'x {len(plants)} plants)',
    )
