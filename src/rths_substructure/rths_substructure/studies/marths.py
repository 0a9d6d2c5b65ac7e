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

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rths_actuator_sim.multi_axial import MarthsTestBed, TestBedError
from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.design.decentralised import check_decentralised
from rths_compensator.design.mimo_fir import MimoFirDesign
from rths_compensator.identification.mimo_arx import MimoArxModel, MimoRecord
from rths_compensator.registry import CompensatorSpec
from rths_compensator.runtime.channel_switching import Decentralised
from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.contract import MM_PER_M
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.coupler import Coupler, CouplerError, read_setup
from rths_msgs_py.models.marths_plant import (
    DiscreteStateSpace,
    sensor_noise_std_mm,
    trial_plant,
)
from rths_substructure.analysis.marths_criteria import MarthsCriteria, marths_criteria
from rths_substructure.dynamics.marths_frame import (
    MarthsSubstructure,
    marths_ground_motion,
    marths_reference,
)

__all__ = [
    'CHANNEL_PLANTS',
    'ChannelCompensator',
    'Decentralised',
    'MarthsCommandNoise',
    'MarthsError',
    'MarthsTrial',
    'MarthsTrialResult',
    'MimoFirBounds',
    'characterise_marths',
    'decentralised_for',
    'expected_command_noise',
    'ground_acceleration',
    'hold_response',
    'identified_mimo_fir',
    'identify_nominal',
    'marths_setup',
    'mimo_fir_for',
    'noise_floor_j2',
    'record_motion_ratios',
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
class MimoFirBounds:
    """The convex MIMO FIR's scheme and bounds (``None``: that bound not imposed).

    Attributes:
        scheme: ``ls``, ``wls`` or ``mm``.
        channel_bound: Bound of each channel's ``|T_jj - 1|`` below the cut-off.
        coupling_bound: Bound of the coupling terms ``|T_ij|`` below the cut-off.
        max_gain: Bound of every entry ``|G_lj|`` to Nyquist.

    """

    scheme: str = 'ls'
    channel_bound: float | None = None
    coupling_bound: float | None = None
    max_gain: float | None = None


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


def volts(command_mm: FloatArray) -> FloatArray:
    """The commands (mm, ``(steps, 2)``) as the benchmark's servo-valve volts."""
    out = np.empty_like(command_mm)
    for i, (gain, offset, correction) in enumerate(VOLTS_PER_MM):
        out[:, i] = (command_mm[:, i] / correction - offset) / gain
    return out


def marths_setup(config_dir: Path) -> Coupler:
    """The benchmark's experimental setup, ``config_dir/marths/setup.yaml`` (the coupler).

    Raises:
        MarthsError: A missing file or a field that cannot be used (named).

    """
    try:
        return read_setup(config_dir / 'marths' / 'setup.yaml')
    except CouplerError as err:
        raise MarthsError(str(err)) from None


def ground_acceleration(spec: MarthsTrial, data_dir: Path) -> FloatArray:
    """The trial's ground acceleration (m/s^2) at its rate, scaled and cut to its duration.

    Raises:
        MarthsError: A record the benchmark does not have, or a scale that is not positive.

    """
    if spec.record not in RECORDS:
        msg = f'--record: must be one of {", ".join(RECORDS)}, got {spec.record!r}'
        raise MarthsError(msg)
    if not np.isfinite(spec.scale) or spec.scale <= 0:
        msg = f'--scale: must be a positive number, got {spec.scale!r}'
        raise MarthsError(msg)
    path = data_dir / 'ground_motions' / 'vrths' / f'{spec.record}_accel_unscaled.csv'
    return marths_ground_motion(
        path, scale=spec.scale, rate_hz=spec.rate_hz, duration_s=spec.duration_s
    )


class ChannelCompensator(Protocol):
    """What turns a step's targets into its commands (m, one per actuator, as on the wire)."""

    def step(self, target: FloatArray, measured: FloatArray, /) -> FloatArray:
        """The commands for this step's targets, given the strokes measured at its start."""
        ...


SERIES = {
    'target_mm': 2,
    'measured_mm': 2,
    'command_mm': 2,
    'estimate': 2,
    'numerical': 2,
    'reference': 2,
    'numerical_storeys': 4,
    'reference_storeys': 4,
    'forces': 3,
    'clean_mm': 2,
}
"""A trial's time histories (:attr:`MarthsTrialResult.series`) and their widths."""


def marths_loop(
    spec: MarthsTrial,
    *,
    config_dir: Path,
    data_dir: Path,
    plant: DiscreteStateSpace | None = None,
) -> tuple[MarthsTestBed, MarthsSubstructure]:
    """The trial's test bed (plant, sensors, specimen) and numerical substructure.

    ``plant``: in place of the trial's (an identified model's, for a prediction).

    Raises:
        MarthsError: A bad record, scale or trial, or a setup file that cannot be used.

    """
    accel = ground_acceleration(spec, data_dir)
    coupler = marths_setup(config_dir)
    try:
        bed = MarthsTestBed(
            coupler=coupler,
            trial=spec.trial,
            seed=spec.seed,
            rate_hz=spec.rate_hz,
            noise_seed=spec.noise_seed if spec.noise else None,
            plant=plant,
        )
    except TestBedError as err:
        raise MarthsError(str(err)) from None
    substructure = MarthsSubstructure(
        reference=marths_reference(config_dir),
        coupler=coupler,
        ground_accel=accel,
        rate_hz=spec.rate_hz,
    )
    return bed, substructure


def _step_trial(
    bed: MarthsTestBed,
    substructure: MarthsSubstructure,
    channel: ChannelCompensator | None,
    log: dict[str, FloatArray],
) -> None:
    """Every step of a trial into ``log``.

    Raises:
        MarthsError: A step the setup or the plant refuses (a loop that diverged), named.

    """
    for k in range(substructure.steps):
        try:
            m = bed.measure()
            strokes_m = m.strokes_mm / MM_PER_M
            s = substructure.step(m.forces)
            target_m = s.target_mm / MM_PER_M
            command_m = target_m if channel is None else channel.step(target_m, strokes_m)
            command = MM_PER_M * command_m
            bed.apply(command)
        except (CouplerError, TestBedError) as err:
            msg = f'step {k}: {err}'
            raise MarthsError(msg) from None
        log['target_mm'][k] = MM_PER_M * target_m
        log['measured_mm'][k] = MM_PER_M * strokes_m
        log['clean_mm'][k] = m.clean_mm
        log['command_mm'][k] = command
        log['estimate'][k] = (MM_PER_M * m.pose[0], m.pose[1])
        log['numerical'][k] = s.numerical
        log['reference'][k] = s.reference
        log['numerical_storeys'][k] = s.numerical_storeys
        log['reference_storeys'][k] = s.reference_storeys
        log['forces'][k] = m.forces


def run_marths_trial(
    spec: MarthsTrial,
    *,
    config_dir: Path,
    data_dir: Path,
    compensator: Callable[[], ChannelCompensator] | None = None,
    keep_series: bool = False,
    plant: DiscreteStateSpace | None = None,
) -> MarthsTrialResult:
    """One trial in this process; ``compensator`` makes a fresh one (None: command = target).

    The coupler is the setup file's (:func:`marths_setup`); ``plant`` replaces the trial's.
    Targets, strokes and commands pass between the parts in m, each rounded as the nodes'
    messages round it, so that a compensator steps on the numbers the compensator node's does.

    Raises:
        MarthsError: A bad record, scale or trial, or a step the setup or the plant refuses (a
            loop that diverged: its step named).

    """
    bed, substructure = marths_loop(spec, config_dir=config_dir, data_dir=data_dir, plant=plant)
    steps = substructure.steps
    log = {name: np.empty((steps, width)) for name, width in SERIES.items()}
    channel = None if compensator is None else compensator()
    try:
        _step_trial(bed, substructure, channel, log)
    except MarthsError as err:
        msg = f'trial {spec.trial} ({spec.record}): {err}'
        raise MarthsError(msg) from None
    criteria = marths_criteria(log, rate_hz=spec.rate_hz)
    peak = np.max(np.abs(volts(log['command_mm'])), axis=0)
    return MarthsTrialResult(
        trial=spec,
        criteria=criteria,
        peak_volts=(float(peak[0]), float(peak[1])),
        realisable=not bool(np.all(peak > VOLT_LIMIT)),
        series=log if keep_series else None,
    )


@dataclass(frozen=True, kw_only=True)
class MarthsCommandNoise:
    """The sensor noise's share of a trial's commands, per actuator (mm).

    Attributes:
        rms_mm: RMS of the share.
        rms_above_mm: The same above ``above_hz``.
        above_hz: The compensator's cut-off.
        plant: The plant the trial ran on: the trial's, or the identified model that predicts
            it.

    """

    rms_mm: tuple[float, float]
    rms_above_mm: tuple[float, float]
    above_hz: float
    plant: str = "the trial's plant"

    def line(self) -> str:
        """The report's line."""
        return (
            f"command noise on {self.plant} (the sensor noise's share of the commands, "
            f'the trial run again without it): {1e3 * self.rms_mm[0]:.4g} / '
            f'{1e3 * self.rms_mm[1]:.4g} um rms, {1e3 * self.rms_above_mm[0]:.4g} / '
            f'{1e3 * self.rms_above_mm[1]:.4g} um above {self.above_hz:g} Hz'
        )


def expected_command_noise(
    spec: MarthsTrial,
    *,
    compensator: Callable[[], ChannelCompensator] | None,
    above_hz: float,
    config_dir: Path,
    data_dir: Path,
    model: MimoArxModel | None = None,
) -> MarthsCommandNoise:
    """What the benchmark's sensor noise puts into the commands of ``spec``'s trial.

    The trial in process twice, with the sensor noise and without: the difference of the
    commands is the noise's share, through the whole loop (the measured strokes and forces, the
    numerical substructure's targets, the compensator). With ``model`` (the identified one)
    the trial runs on it in place of its plant: the prediction made before the test, the
    maRTHS counterpart of a SISO design's expected command noise on its design model.

    Raises:
        MarthsError: A bad record, scale or trial.

    """
    from dataclasses import replace

    from rths_substructure.analysis.results import rms_above

    def commands(noise: bool) -> FloatArray:
        result = run_marths_trial(
            replace(spec, noise=noise),
            config_dir=config_dir,
            data_dir=data_dir,
            compensator=compensator,
            keep_series=True,
            plant=None if model is None else model.as_state_space(),
        )
        assert result.series is not None
        return result.series['command_mm']

    share = commands(True) - commands(False)
    rms = np.sqrt(np.mean(share**2, axis=0))
    above = [rms_above(share[:, j], rate_hz=spec.rate_hz, above_hz=above_hz) for j in range(2)]
    return MarthsCommandNoise(
        rms_mm=(float(rms[0]), float(rms[1])),
        rms_above_mm=(above[0], above[1]),
        above_hz=above_hz,
        **({} if model is None else {'plant': 'the identified 2x2 model'}),
    )


CHARACTERISATION = (
    (64.0, 5.0),
    (128.0, 5.0),
    (64.0, 10.0),
    (128.0, 10.0),
    (64.0, 8.0),
    (128.0, 8.0),
)
"""The estimation tests: (bandwidth Hz, peak mm) of the band-limited white noise on each
actuator, 20 s each; two validation tests follow at 6 mm."""
VALIDATION = ((64.0, 6.0), (128.0, 6.0))
EXCITED_HZ = max(bw for bw, _ in CHARACTERISATION)
"""The band the characterisation excites: a model's zeros beyond it are the fit's guess."""


def characterise_marths(
    spec: MarthsTrial, *, duration_s: float = 20.0, seed: int = 1000
) -> tuple[list[MimoRecord], list[MimoRecord]]:
    """The trial's plant under independent band-limited white noise on both actuators.

    Each test drives the two actuators with noises of one band and peak and different seeds
    (uncorrelated inputs), and measures both strokes with the trial's sensor noise (one
    sequence on both, as in the benchmark). Returns the estimation and the validation records.
    """
    from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

    plant = trial_plant(spec.trial, seed=spec.seed).discretise(rate_hz=spec.rate_hz)
    std = sensor_noise_std_mm(spec.rate_hz) if spec.noise else 0.0

    def test(index: int, bandwidth_hz: float, peak_mm: float) -> MimoRecord:
        u = np.column_stack(
            [
                BandLimitedWhiteNoise(
                    bandwidth_hz=bandwidth_hz,
                    peak_m=peak_mm,
                    duration_s=duration_s,
                    seed=seed + 2 * index + channel,
                ).generate(spec.rate_hz)
                for channel in range(2)
            ]
        )
        y = hold_response(plant.a, plant.b, plant.c, u)
        noise = np.random.default_rng([seed, index]).standard_normal(u.shape[0]) * std
        return MimoRecord(u=u, y=y + np.asarray(noise)[:, None], rate_hz=spec.rate_hz)

    estimation = [test(i, bw, peak) for i, (bw, peak) in enumerate(CHARACTERISATION)]
    offset = len(CHARACTERISATION)
    validation = [test(offset + i, bw, peak) for i, (bw, peak) in enumerate(VALIDATION)]
    return estimation, validation


def hold_response(a: FloatArray, b: FloatArray, c: FloatArray, u: FloatArray) -> FloatArray:
    """``y_k = C x_k``, ``x_{k+1} = A x_k + B u_k`` from rest, for the whole record at once."""
    drive = np.asarray(u, dtype=float) @ b.T  # B u_k of every step
    states = np.empty((drive.shape[0], a.shape[0]))
    x = np.zeros(a.shape[0])
    for k, pushed in enumerate(drive):
        states[k] = x
        x = a @ x + pushed
    return states @ c.T


def noise_floor_j2(result: MarthsTrialResult) -> tuple[float, float]:
    """J2 of a perfect actuator with the trial's sensor noise: its std over the target's (%)."""
    if result.series is None:
        msg = 'noise_floor_j2: the trial kept no series'
        raise MarthsError(msg)
    s = result.series
    noise = s['measured_mm'] - s['clean_mm']
    return tuple(  # type: ignore[return-value]
        float(np.std(noise[:, i], ddof=1) / np.std(s['target_mm'][:, i], ddof=1) * 100.0)
        for i in range(2)
    )


def identify_nominal(nominal: MarthsTrial) -> tuple[MimoArxModel, list[str]]:
    """The 2x2 model identified from ``nominal``'s plant, and lines that say what it is.

    The plant is characterised (:func:`characterise_marths`) and identified
    (:func:`~rths_compensator.identification.mimo_arx.identify_mimo`, orders up to 6); the
    lines give its orders, its distance from the true plant over 0-30 Hz and its transmission
    zeros outside the unit circle with their frequencies. The characterisation is seeded, so a
    process identifies each trial once and gives the same model again (the model is frozen:
    leave its arrays as they are).
    """
    model, lines = _identified(nominal)
    return model, list(lines)


@lru_cache(maxsize=4)
def _identified(nominal: MarthsTrial) -> tuple[MimoArxModel, tuple[str, ...]]:
    """:func:`identify_nominal`, once per trial and process."""
    from rths_compensator.identification.mimo_arx import identify_mimo

    estimation, validation = characterise_marths(nominal)
    model, orders = identify_mimo(estimation, validation, max_order=6)
    band = np.linspace(0.0, 30.0, 61)
    truth = (
        trial_plant(nominal.trial, seed=nominal.seed)
        .discretise(rate_hz=nominal.rate_hz)
        .frequency_response(band)
    )
    gap = float(np.max(np.abs(model.frequency_response(band) - truth)) / np.max(np.abs(truth)))
    zeros = ', '.join(
        f'|z| {magnitude:.3g} at {hz:.1f} Hz '
        + ('(in band)' if hz <= EXCITED_HZ else '(beyond the band)')
        for magnitude, hz in _zeros_outside(model)
    )
    return model, (
        f'identified 2x2 model: orders (na, nb) {orders[0]} and {orders[1]} by output; 0-30 Hz '
        f'within {100 * gap:.3f} % of the true plant',
        f'transmission zeros outside the unit circle, against the data (excited to '
        f'{EXCITED_HZ:g} Hz): {zeros or "none"}',
    )


def _zeros_outside(model: MimoArxModel) -> list[tuple[float, float]]:
    """The model's transmission zeros outside the unit circle: ``(|z|, frequency in Hz)``."""
    return [
        (float(abs(z)), float(abs(np.angle(z)) / (2 * np.pi) * model.rate_hz))
        for z in model.transmission_zeros()
        if abs(z) >= 1.0
    ]


ROBUST_SEED = 777
"""The seed of a robust design's draws (apart from the trials' own)."""


def mimo_fir_for(
    model: MimoArxModel,
    *,
    n_taps: int,
    fc_hz: float,
    stopband_weight: float,
    robust_draws: int = 0,
    bounds: MimoFirBounds | None = None,
) -> tuple[MimoFirDesign, str]:
    """The MIMO FIR designed on ``model``, and a line that says how well it fits it.

    With ``robust_draws`` the design also serves that many draws of the benchmark's
    uncertainty model, each the identified model changed as the draw changes the nominal plant
    (entry by entry, ``P_model P_draw / P_nominal``), drawn with :data:`ROBUST_SEED`: the
    objective is their mean. With ``bounds`` it is the convex program of
    :mod:`rths_compensator.design.mimo_fir_convex` (its scheme and bounds).

    Raises:
        MarthsError: Bounds with robust draws, or a convex design refused (its reason).

    """
    from rths_compensator.design.mimo_fir import MimoFirError, design_mimo_fir
    from rths_compensator.design.mimo_fir_convex import MimoFirProblem, design_mimo_fir_convex

    if bounds is not None:
        if robust_draws:
            msg = '--robust-draws: the convex MIMO FIR (a scheme or a bound) serves one plant'
            raise MarthsError(msg)
        try:
            design, report = design_mimo_fir_convex(
                model.frequency_response,
                MimoFirProblem(
                    n_taps=n_taps,
                    fc_hz=fc_hz,
                    rate_hz=model.rate_hz,
                    stopband_weight=stopband_weight,
                    scheme=bounds.scheme,
                    channel_bound=bounds.channel_bound,
                    coupling_bound=bounds.coupling_bound,
                    max_gain=bounds.max_gain,
                ),
            )
        except MimoFirError as err:
            raise MarthsError(f'MIMO FIR: {err}') from None
        return design, (
            f'MIMO FIR ({bounds.scheme}, convex): {n_taps} taps per entry, fc {fc_hz:g} Hz: on '
            f'the model below fc |T_jj - 1| within {report.channel_error:.2e}, coupling '
            f'{report.coupling:.2e}; stopband peak {report.stopband_peak:.3g}, |G| peak '
            f'{report.peak_gain:.4g} ({report.solve_time_s:.1f} s)'
        )

    nominal = trial_plant(1, seed=ROBUST_SEED).discretise(rate_hz=model.rate_hz)

    def member(trial: int) -> Callable[[FloatArray], ComplexArray]:
        drawn = trial_plant(trial, seed=ROBUST_SEED).discretise(rate_hz=model.rate_hz)
        return lambda f: (
            model.frequency_response(f)
            * drawn.frequency_response(f)
            / nominal.frequency_response(f)
        )

    design = design_mimo_fir(
        model.frequency_response,
        n_taps=n_taps,
        fc_hz=fc_hz,
        rate_hz=model.rate_hz,
        stopband_weight=stopband_weight,
        members=[member(t) for t in range(2, 2 + robust_draws)],
    )
    robust = f', robust over {robust_draws} draws of the uncertainty' if robust_draws else ''
    gains = '; '.join(', '.join(f'{g:.3g}' for g in row) for row in design.noise_gains)
    return design, (
        f'MIMO FIR: {n_taps} taps per entry, fc {fc_hz:g} Hz{robust}: |P G - I| within '
        f'{design.passband_error:.2e} on the model below fc; noise gains (sum of squared taps, '
        f'command per target) [{gains}]; {_zeros_trusted(model, fc_hz)}'
    )


def _zeros_trusted(model: MimoArxModel, fc_hz: float) -> str:
    """What the model's zeros outside the unit circle mean for a design to ``fc_hz``.

    A zero below the cut-off bounds how near ``P G`` can come to the identity there; one in
    the data's band but above the cut-off costs gain; one beyond the band is the fit's guess.
    """
    outside = _zeros_outside(model)
    below = sum(hz <= fc_hz for _, hz in outside)
    in_band = sum(hz <= EXCITED_HZ for _, hz in outside)
    return (
        f'transmission zeros outside the unit circle: {below or "none"} below fc, '
        f"{in_band or 'none'} in the data's band (to {EXCITED_HZ:g} Hz), "
        f'{len(outside) - in_band or "none"} beyond it'
    )


def identified_mimo_fir(
    nominal: MarthsTrial,
    *,
    n_taps: int,
    fc_hz: float,
    stopband_weight: float,
) -> tuple[MimoFirDesign, list[str]]:
    """:func:`identify_nominal`, then :func:`mimo_fir_for` on its model."""
    model, said = identify_nominal(nominal)
    design, line = mimo_fir_for(model, n_taps=n_taps, fc_hz=fc_hz, stopband_weight=stopband_weight)
    return design, [*said, line]


def record_motion_ratios(spec: MarthsTrial, *, config_dir: Path, data_dir: Path) -> FloatArray:
    """How the trial's record moves each actuator against each other, ``(actuators, actuators)``.

    ``ratios[i, j]``: the least-squares factor of actuator ``j``'s target stroke on actuator
    ``i``'s over the record (``r_j ~ ratios[i, j] r_i``; the diagonal is 1), the targets those
    of the reference structure (the whole frame, linear: the motion the test aims at) under the
    trial's ground motion, through the setup's exact kinematics.

    Raises:
        MarthsError: A bad record or scale, a setup file that cannot be used, or a record
            that does not move an actuator.

    """
    from rths_substructure.dynamics.fe_structure import NewmarkAverageAcceleration
    from rths_substructure.dynamics.marths_frame import INTERFACE_DOFS

    reference = marths_reference(config_dir)
    motion = NewmarkAverageAcceleration(reference, rate_hz=spec.rate_hz).response(
        ground_acceleration(spec, data_dir)
    )
    x = motion[:, reference.index(INTERFACE_DOFS['x'])]
    theta = motion[:, reference.index(INTERFACE_DOFS['theta'])]
    strokes = marths_setup(config_dir).to_actuators(x, -theta)
    power = np.einsum('ti,ti->i', strokes, strokes)
    if not np.all(power > 0):
        msg = f'{spec.record}: the record does not move every actuator'
        raise MarthsError(msg)
    ratios = (strokes.T @ strokes) / power[:, None]
    np.fill_diagonal(ratios, 1.0)  # each actuator against itself, without the rounding
    return ratios


CHANNEL_PLANTS = ('diagonal', 'loaded')
"""What a decentralised model-based design is made on: each actuator's diagonal entry, or its
channel as the other actuators load it when they move as the test moves them."""


def decentralised_for(
    model: MimoArxModel | None,
    kind: str,
    parameters: Mapping[str, Any],
    *,
    folder: Path,
    rate_hz: float = RATE_HZ,
    loading: FloatArray | None = None,
) -> tuple[list[CompensatorDesign], str]:
    """One design of the SISO type ``kind`` per actuator (a model-based one on its channel).

    For a model-based type each diagonal entry ``B_ii / A_i`` of ``model`` (its one step of
    delay kept), or with ``loading`` (:func:`record_motion_ratios`) the channel as the other
    actuators load it when they move as the test moves them
    (:meth:`~rths_compensator.identification.mimo_arx.MimoArxModel.loaded_channel` with
    ``loading[i]``), is written as a model file ``folder/channel_i.yaml`` and ``kind`` (with
    ``parameters``) designed on it; any other registered type is made as it is, one per
    actuator, at ``rate_hz`` (``model`` may then be None). The coupling left over acts.

    Raises:
        MarthsError: A type or a design it refuses (its reason, with the channel), or a
            model-based type without a model.

    """
    from rths_compensator.identification.model_files import write_model
    from rths_compensator.registry import build_design, compensator_type
    from rths_msgs_py.models.arx import ArxModel

    try:
        needs_model = compensator_type(kind).needs_model
    except ValueError as err:
        raise MarthsError(f'decentralised: {err}') from None
    if needs_model and model is None:
        msg = f'decentralised: {kind} is designed on a model; none was identified'
        raise MarthsError(msg)
    rate = rate_hz if model is None else model.rate_hz
    designs = []
    for i in range(2 if model is None else model.outputs):
        values = dict(parameters)
        if needs_model and model is not None:
            path = folder / f'channel_{i + 1}.yaml'
            a, b = (
                (model.a[i], model.b[i][i])
                if loading is None
                else (model.loaded_channel(i, loading[i]))
            )
            entry = ArxModel(a=a, b=b[1:], rate_hz=model.rate_hz, delay_steps=1)
            source = (
                f'H{i + 1}{i + 1}'
                if loading is None
                else f'channel {i + 1} loaded by the others moving '
                + ', '.join(f'{v:.4g}' for v in loading[i])
                + ' times as far'
            )
            write_model(path, entry, source=f'maRTHS identified model, {source}')
            values['model_file'] = str(path.resolve())
        try:
            designs.append(build_design(CompensatorSpec.of(kind, **values), rate_hz=rate))
        except ValueError as err:
            msg = f'channel {i + 1}: {err}'
            raise MarthsError(msg) from None
    try:
        check_decentralised(designs)
    except CompensatorError as err:
        raise MarthsError(f'decentralised: {err}') from None
    on = ''
    if needs_model:
        on = (
            ', on H11 and H22 of the model'
            if loading is None
            else ', on each channel as the others load it (moving '
            + '; '.join(', '.join(f'{v:.3g}' for v in row) for row in loading)
            + ' times as far)'
        )
    return designs, f'decentralised {kind}: one per actuator{on}'
