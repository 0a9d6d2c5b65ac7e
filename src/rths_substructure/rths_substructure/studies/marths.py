"""The maRTHS benchmark (multi-axial RTHS, Condori Uribe et al. 2023) in process.

One trial is the benchmark's loop, step by step in the order its Simulink model computes
(the facts sheet's section 4): the plant's two measured strokes (its state's output plus the
sensor noise, one sequence on both channels as the benchmark seeds them) are turned into the
interface pose by the benchmark's own inverse kinematics; the "true" specimen's forces at that
pose (:mod:`rths_msgs_py.models.marths_specimen`) close the numerical substructure's Newmark
step under the ground acceleration of the step; its interface pose gives the two actuators'
targets (exact kinematics, mm); the compensator turns them into the commands, held over the
step by the plant's exact zero-order hold; the reference structure steps beside it under the
ground motion alone. J1-J10 are computed over the whole record
(:mod:`rths_substructure.analysis.marths_criteria`).

Trial 1 is the nominal plant, trial ``t > 1`` a draw of its uncertainty
(:func:`rths_msgs_py.models.marths_plant.trial_plant`). Without compensation the command is the
target.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.coupler import MARTHS_COUPLER
from rths_msgs_py.models.marths_plant import sensor_noise_std_mm, trial_plant
from rths_msgs_py.models.marths_specimen import BayForces
from rths_substructure.analysis.marths_criteria import MarthsCriteria, marths_criteria
from rths_substructure.dynamics.fe_structure import NewmarkAverageAcceleration
from rths_substructure.dynamics.marths_frame import (
    FLOOR_DOFS,
    INTERFACE_DOFS,
    marths_numerical,
    marths_reference,
)
from rths_substructure.dynamics.partitioned import ground_motion

__all__ = [
    'MarthsError',
    'MarthsTrial',
    'MarthsTrialResult',
    'noise_seed',
    'run_marths_trial',
    'volts',
]

RECORDS = ('elcentro', 'kobe', 'morgan_hill')
RATE_HZ = 1024.0
"""The benchmark's default loop rate."""
INTENSITY = 0.4
NOISE_SEED = 123
"""The nominal trial's noise seed in the benchmark (both channels)."""
VOLTS_PER_MM = ((7.4921, 0.0092, 1.053), (7.3907, -0.0059, 1.055))
"""Each actuator's command conversion: mm per V, offset (mm), correction gain."""
VOLT_LIMIT = 3.8
"""A trial whose commands both exceed this (V) is not realisable."""


class MarthsError(RthsError, ValueError):
    """A trial that cannot be run (a bad record, scale, trial or rate); the message says why."""


@dataclass(frozen=True, kw_only=True)
class MarthsTrial:
    """One trial of the benchmark.

    Attributes:
        record: ``elcentro``, ``kobe`` or ``morgan_hill``.
        scale: The ground motion's scale (the benchmark's 0.4).
        trial: 1: the nominal plant; later: a draw of its uncertainty with ``seed``.
        seed: The plant draws' seed.
        rate_hz: The loop rate.
        noise: Whether the sensor noise is added.
        noise_seed: The sensor noise's seed.
        duration_s: Only the record's first seconds (0: all of it).

    """

    record: str = 'elcentro'
    scale: float = INTENSITY
    trial: int = 1
    seed: int = 1
    rate_hz: float = RATE_HZ
    noise: bool = True
    noise_seed: int = NOISE_SEED
    duration_s: float = 0.0


@dataclass(frozen=True, kw_only=True)
class MarthsTrialResult:
    """A trial's criteria, its commands' peak volts and (when asked) its signals."""

    trial: MarthsTrial
    criteria: MarthsCriteria
    peak_volts: tuple[float, float]
    realisable: bool
    series: dict[str, FloatArray] | None = None

    def row(self) -> dict[str, Any]:
        """One CSV row: the trial and every component of J1-J10."""
        row: dict[str, Any] = {
            'record': self.trial.record,
            'trial': self.trial.trial,
            'seed': self.trial.seed,
        }
        for name, values in self.criteria.as_dict().items():
            for i, value in enumerate(values, start=1):
                row[f'{name}_{i}'] = value
        row['peak_volts_1'], row['peak_volts_2'] = self.peak_volts
        row['realisable'] = self.realisable
        return row


def noise_seed(spec: MarthsTrial) -> int | list[int]:
    """The sensor noise's seed: ``noise_seed`` for the nominal trial, then one per trial.

    The nominal trial's is ``noise_seed`` (the benchmark's 123); an uncertain trial's
    ``[noise_seed, seed, trial]``, so that each has its own noise (the benchmark draws a
    clock-based seed there).
    """
    return spec.noise_seed if spec.trial == 1 else [spec.noise_seed, spec.seed, spec.trial]


def volts(command_mm: FloatArray) -> FloatArray:
    """The commands (mm, ``(steps, 2)``) as the benchmark's servo-valve volts."""
    out = np.empty_like(command_mm)
    for i, (gain, offset, correction) in enumerate(VOLTS_PER_MM):
        out[:, i] = (command_mm[:, i] / correction - offset) / gain
    return out


def _ground(spec: MarthsTrial, data_dir: Path) -> FloatArray:
    if spec.record not in RECORDS:
        msg = f'--record: must be one of {", ".join(RECORDS)}, got {spec.record!r}'
        raise MarthsError(msg)
    if not np.isfinite(spec.scale) or spec.scale <= 0:
        msg = f'--scale: must be a positive number, got {spec.scale!r}'
        raise MarthsError(msg)
    path = data_dir / 'ground_motions' / 'vrths' / f'{spec.record}_accel_unscaled.csv'
    accel = ground_motion(path, scale=spec.scale, rate_hz=spec.rate_hz)
    if spec.duration_s:
        accel = accel[: max(2, round(spec.duration_s * spec.rate_hz))]
    return accel


def run_marths_trial(
    spec: MarthsTrial,
    *,
    config_dir: Path,
    data_dir: Path,
    keep_series: bool = False,
) -> MarthsTrialResult:
    """One trial without compensation (the command is the target), in this process.

    Raises:
        MarthsError: A bad record, scale or trial.

    """
    try:
        plant = trial_plant(spec.trial, seed=spec.seed).discretise(rate_hz=spec.rate_hz)
    except ValueError as err:
        raise MarthsError(str(err)) from None
    accel = _ground(spec, data_dir)
    reference = marths_reference(config_dir)
    numerical = marths_numerical(reference)
    num_step = NewmarkAverageAcceleration(numerical, rate_hz=spec.rate_hz)
    ref_step = NewmarkAverageAcceleration(reference, rate_hz=spec.rate_hz)
    forces = BayForces(rate_hz=spec.rate_hz)
    x, theta, theta_2 = (numerical.index(INTERFACE_DOFS[k]) for k in ('x', 'theta', 'theta_2'))
    storeys = [numerical.index(FLOOR_DOFS[k]) for k in ('x2', 'theta2', 'x3', 'theta3')]
    steps = accel.size
    noise = (
        np.random.default_rng(noise_seed(spec)).standard_normal(steps)
        * sensor_noise_std_mm(spec.rate_hz)
        if spec.noise
        else np.zeros(steps)
    )
    log = {
        name: np.empty((steps, width))
        for name, width in (
            ('target_mm', 2),
            ('measured_mm', 2),
            ('command_mm', 2),
            ('estimate', 2),
            ('numerical', 2),
            ('reference', 2),
            ('numerical_storeys', 4),
            ('reference_storeys', 4),
            ('forces', 3),
        )
    }
    state = np.zeros(plant.a.shape[0])
    force = np.zeros(numerical.size)
    for k in range(steps):
        measured = plant.c @ state + noise[k]
        est_x, est_theta = MARTHS_COUPLER.benchmark_to_frame(measured / 1000.0)
        f_x, m_7, m_6 = forces.step(float(est_x), float(est_theta))
        force[x], force[theta], force[theta_2] = f_x, m_7, m_6
        u = num_step.step(float(accel[k]), force)
        target = 1000.0 * MARTHS_COUPLER.to_actuators(u[x], -u[theta])
        command = target  # no compensation
        state = plant.a @ state + plant.b @ command
        r = ref_step.step(float(accel[k]))
        log['target_mm'][k] = target
        log['measured_mm'][k] = measured
        log['command_mm'][k] = command
        log['estimate'][k] = (1000.0 * est_x, est_theta)
        log['numerical'][k] = (1000.0 * u[x], -u[theta])
        log['reference'][k] = (1000.0 * r[x], -r[theta])
        log['numerical_storeys'][k] = u[storeys]
        log['reference_storeys'][k] = r[storeys]
        log['forces'][k] = (f_x, m_7, m_6)
    criteria = marths_criteria(log, rate_hz=spec.rate_hz)
    peak = np.max(np.abs(volts(log['command_mm'])), axis=0)
    return MarthsTrialResult(
        trial=spec,
        criteria=criteria,
        peak_volts=(float(peak[0]), float(peak[1])),
        realisable=not bool(np.all(peak > VOLT_LIMIT)),
        series=log if keep_series else None,
    )


def run_marths_trials(
    specs: Sequence[MarthsTrial], *, config_dir: Path, data_dir: Path
) -> list[MarthsTrialResult]:
    """:func:`run_marths_trial` of each, in order."""
    return [run_marths_trial(s, config_dir=config_dir, data_dir=data_dir) for s in specs]
