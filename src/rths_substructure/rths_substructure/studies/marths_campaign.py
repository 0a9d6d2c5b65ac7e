"""The maRTHS comparison campaign: every compensator on the same trials, through an executor.

``rths marths --all`` designs each compensator once (the FIRs on the one 2x2 model identified
from the nominal plant, RoDeAC from the package's start parameters, the adaptive MIMO FIR's
loops calibrated through its FIR), then runs every (compensator, trial) as an independent job
(:mod:`rths_substructure.studies.executor`: in this process, local worker processes or a Dask
cluster; the numbers are the same wherever a job runs), and writes each compensator's
``marths.csv``/``.md`` and figures beside one comparison table over the uncertain trials.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rths_compensator.compensators.rodeac import COVARIANCE_SCALE
from rths_compensator.compensators.rodeac_channels import RodeacCalibration, RodeacDesign
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.design.mimo_fir import MimoFirDesign, MimoFirFilter
from rths_compensator.identification.mimo_arx import MimoArxModel
from rths_compensator.runtime.channel_switching import ChannelDesign, running_filter
from rths_msgs_py.arrays import FloatArray
from rths_substructure.studies.executor import Executor, LocalExecutor
from rths_substructure.studies.marths import (
    CHANNEL_PLANTS,
    ChannelCompensator,
    MarthsError,
    MarthsTrial,
    MarthsTrialResult,
    MimoFirBounds,
    decentralised_for,
    identify_nominal,
    mimo_fir_for,
    record_motion_ratios,
    run_marths_trial,
)
from rths_substructure.studies.marths_outputs import write_marths_outputs
from rths_substructure.studies.marths_rodeac import (
    CALIBRATION_DRAWS,
    CALIBRATION_SCALES,
    benchmark_rodeac,
    calibrate_rodeac,
)
from rths_substructure.studies.tables import write_rows_csv

KINDS = (
    'none',
    'mimo_fir',
    'mimo_fir_adaptive',
    'decentralised_fir',
    'decentralised',
    'rodeac',
    'rodeac_calibrated',
)
"""The compensators a campaign can prepare (``rths marths --compensator``)."""
CAMPAIGN = (
    ('none', 'none', 0),
    ('decentralised_fir', 'decentralised_fir', 0),
    ('mimo_fir', 'mimo_fir', 0),
    ('mimo_fir_robust', 'mimo_fir', 20),
    ('mimo_fir_adaptive', 'mimo_fir_adaptive', 0),
    ('rodeac', 'rodeac', 0),
)
"""``--all``: (label, kind, robust draws) of each compensator the campaign runs."""
TRIM_COVARIANCE_SCALE = 1e3
"""The adaptive MIMO FIR's loops start less far from their calibration than RoDeAC's (1e6)."""


@dataclass(frozen=True, kw_only=True)
class CompensatorSettings:
    """How the compensators are designed and calibrated (the ``rths marths`` options).

    Attributes:
        n_taps: FIR taps of each entry (MIMO) or of each channel (decentralised).
        fc_hz: The FIRs' cut-off.
        stopband_weight: The MIMO FIR's weight of ``|P G|^2`` above the cut-off.
        robust_draws: Draws of the uncertainty the MIMO FIR also serves (0: nominal only).
        trim_covariance_scale: The adaptive MIMO FIR's loops' start covariance over the fit's.
        calibration_records: The records of a calibration (RoDeAC's, the adaptive loops').
        calibration_scales: Its intensities.
        calibration_draws: Its drawn plants besides the nominal one.
        bounds: The MIMO FIR's convex scheme and bounds (None: the closed-form LS design).
        channel_type: ``decentralised``'s SISO type per actuator.
        channel_parameters: Its parameters (``model_file`` is each channel's own).
        channel_plant: What a decentralised model-based design is made on
            (:data:`~rths_substructure.studies.marths.CHANNEL_PLANTS`): the diagonal entries,
            or each channel as the others load it moving as ``loading_record`` moves them.
        loading_record: The record whose motion loads the channels (``loaded``).

    """

    n_taps: int = 200
    fc_hz: float = 20.0
    stopband_weight: float = 1e-4
    robust_draws: int = 0
    trim_covariance_scale: float = TRIM_COVARIANCE_SCALE
    calibration_records: tuple[str, ...] = ('elcentro', 'kobe', 'morgan_hill')
    calibration_scales: tuple[float, ...] = CALIBRATION_SCALES
    calibration_draws: int = CALIBRATION_DRAWS
    bounds: MimoFirBounds | None = None
    channel_type: str = 'fir'
    channel_parameters: Mapping[str, Any] = field(default_factory=dict)
    channel_plant: str = 'diagonal'
    loading_record: str = 'elcentro'


@dataclass(frozen=True)
class MarthsCompensator:
    """A designed compensator that makes a fresh running one per trial (picklable).

    Attributes:
        kind: One of :data:`KINDS`.
        mimo: The MIMO FIR (``mimo_fir``, ``mimo_fir_adaptive``).
        calibration: The RoDeAC loops' start parameters (``rodeac*``, ``mimo_fir_adaptive``).
        designs: The per-actuator SISO designs (``decentralised_fir``, ``decentralised``).
        rate_hz: The loop rate.
        model: The identified 2x2 model it was designed on (a model-based kind).

    """

    kind: str
    mimo: MimoFirDesign | None = field(default=None, repr=False)
    calibration: RodeacCalibration | None = field(default=None, repr=False)
    designs: tuple[CompensatorDesign, ...] = field(default=(), repr=False)
    rate_hz: float = 1024.0
    model: MimoArxModel | None = field(default=None, repr=False)

    def channel_design(self) -> ChannelDesign:
        """The design as the compensator node runs it (its design file's content).

        Raises:
            MarthsError: A kind whose design is missing.

        """
        if self.kind == 'mimo_fir' and self.mimo is not None:
            return ChannelDesign(mimo=self.mimo)
        if self.kind == 'mimo_fir_adaptive' and self.mimo is not None and self.calibration:
            return ChannelDesign(
                adaptive=RodeacDesign(
                    calibration=self.calibration, rate_hz=self.rate_hz, mimo=self.mimo
                )
            )
        if self.kind.startswith('rodeac') and self.calibration is not None:
            return ChannelDesign(
                adaptive=RodeacDesign(calibration=self.calibration, rate_hz=self.rate_hz)
            )
        if self.kind.startswith('decentralised') and self.designs:
            return ChannelDesign(siso=self.designs)
        msg = f'compensator {self.kind!r}: not designed'
        raise MarthsError(msg)

    def make(self) -> ChannelCompensator:
        """A running compensator at rest, on targets and strokes in m (the node's)."""
        return running_filter(self.channel_design())


def prepare(
    kinds: Sequence[tuple[str, str, int]],
    *,
    settings: CompensatorSettings,
    config_dir: Path,
    data_dir: Path,
    rate_hz: float,
    noise: bool,
    folder: Path,
    say: Callable[[str], None] = lambda _line: None,
) -> dict[str, MarthsCompensator | None]:
    """Design each ``(label, kind, robust draws)`` once; ``None`` for ``none``.

    The 2x2 model is identified once for every FIR; what was identified, designed and
    calibrated is said line by line.

    Raises:
        MarthsError: A kind that is not known, or a design or calibration refused (its reason).

    """
    if settings.channel_plant not in CHANNEL_PLANTS:
        msg = f'--channel-plant: one of {", ".join(CHANNEL_PLANTS)}, got {settings.channel_plant!r}'
        raise MarthsError(msg)
    unknown = sorted({kind for _, kind, _ in kinds} - set(KINDS))
    if unknown:
        msg = f'--compensator: unknown {unknown[0]!r} (known: {", ".join(KINDS)})'
        raise MarthsError(msg)
    model = None
    from rths_compensator.registry import compensator_type

    def needs_model(kind: str) -> bool:
        if kind.startswith(('mimo_fir', 'decentralised_fir')):
            return True
        return kind == 'decentralised' and compensator_type(settings.channel_type).needs_model

    if any(needs_model(kind) for _, kind, _ in kinds):
        model, said = identify_nominal(MarthsTrial(rate_hz=rate_hz, noise=noise))
        for line in said:
            say(line)

    def calibrated(
        shaping: Callable[[FloatArray], FloatArray] | None = None,
        covariance_scale: float = float(COVARIANCE_SCALE.default),
    ) -> RodeacCalibration:
        return calibrate_rodeac(
            config_dir=config_dir,
            data_dir=data_dir,
            records=settings.calibration_records,
            scales=settings.calibration_scales,
            draws=settings.calibration_draws,
            rate_hz=rate_hz,
            noise=noise,
            shaping=shaping,
            covariance_scale=covariance_scale,
        )

    prepared: dict[str, MarthsCompensator | None] = {}
    mimo_designs: dict[int, tuple[MimoFirDesign, str]] = {}
    for label, kind, draws in kinds:
        if kind == 'none':
            prepared[label] = None
        elif kind in ('mimo_fir', 'mimo_fir_adaptive'):
            assert model is not None
            if draws not in mimo_designs:  # the plain and the adaptive one share their FIR
                mimo_designs[draws] = mimo_fir_for(
                    model,
                    n_taps=settings.n_taps,
                    fc_hz=settings.fc_hz,
                    stopband_weight=settings.stopband_weight,
                    robust_draws=draws,
                    bounds=None if draws else settings.bounds,
                )
            design, line = mimo_designs[draws]
            say(f'{label}: {line}')
            calibration = None
            if kind == 'mimo_fir_adaptive':
                calibration = calibrated(
                    partial(MimoFirFilter.commands, design), settings.trim_covariance_scale
                )
                say(f'{label}: loops {calibration.source} through the FIR; {_gains(calibration)}')
            prepared[label] = MarthsCompensator(
                kind, mimo=design, calibration=calibration, rate_hz=rate_hz, model=model
            )
        elif kind.startswith('decentralised'):
            fir = {'scheme': 'ls', 'n_taps': settings.n_taps, 'fc_hz': settings.fc_hz}
            loading = None
            if settings.channel_plant == 'loaded' and needs_model(kind):
                loading = record_motion_ratios(
                    MarthsTrial(record=settings.loading_record, rate_hz=rate_hz),
                    config_dir=config_dir,
                    data_dir=data_dir,
                )
            designs, line = decentralised_for(
                model,
                'fir' if kind == 'decentralised_fir' else settings.channel_type,
                fir if kind == 'decentralised_fir' else settings.channel_parameters,
                folder=folder / 'models',
                rate_hz=rate_hz,
                loading=loading,
            )
            say(f'{label}: {line}')
            prepared[label] = MarthsCompensator(
                kind,
                designs=tuple(designs),
                rate_hz=rate_hz,
                model=model if needs_model(kind) else None,
            )
        else:
            calibration = benchmark_rodeac(config_dir) if kind == 'rodeac' else calibrated()
            say(f'{label}: RoDeAC from {calibration.source}; {_gains(calibration)}')
            prepared[label] = MarthsCompensator(kind, calibration=calibration, rate_hz=rate_hz)
    return prepared


def _gains(calibration: RodeacCalibration) -> str:
    gains = ' / '.join(f'{sum(theta):.4f}' for theta in calibration.theta0)
    return f'start taps of DC gain {gains}'


@dataclass(frozen=True)
class MarthsJob:
    """One (compensator, trial) of a campaign: what a worker needs to run it."""

    label: str
    spec: MarthsTrial
    compensator: MarthsCompensator | None
    config_dir: Path
    data_dir: Path


def run_job(job: MarthsJob) -> tuple[str, MarthsTrialResult]:
    """Run one job; its label and result (the nominal trial keeps its series)."""
    return job.label, run_marths_trial(
        job.spec,
        config_dir=job.config_dir,
        data_dir=job.data_dir,
        compensator=None if job.compensator is None else job.compensator.make,
        keep_series=job.spec.trial == 1,
    )


def run_campaign(
    prepared: dict[str, MarthsCompensator | None],
    specs: Sequence[MarthsTrial],
    *,
    config_dir: Path,
    data_dir: Path,
    executor: Executor | None = None,
    progress: Callable[[tuple[str, MarthsTrialResult]], None] | None = None,
) -> dict[str, list[MarthsTrialResult]]:
    """Every prepared compensator on every trial; each label's results in trial order."""
    jobs = [
        MarthsJob(label, spec, compensator, config_dir, data_dir)
        for label, compensator in prepared.items()
        for spec in specs
    ]
    results: dict[str, list[MarthsTrialResult]] = {label: [] for label in prepared}
    for label, result in (executor or LocalExecutor()).map(run_job, jobs, progress=progress):
        results[label].append(result)
    return results


COMPARED = (('J1', 0), ('J1', 1), ('J2', 0), ('J2', 1), ('J7', 0), ('J7', 1), ('J8', 0), ('J8', 2))
"""The comparison table's columns: (criterion, component)."""
COMPARED_NAMES = ('J1 act. 1', 'J1 act. 2', 'J2 act. 1', 'J2 act. 2', 'J7 x', 'J7 theta',
                  'J8 x2', 'J8 x3')  # fmt: skip


def write_campaign(
    results: dict[str, list[MarthsTrialResult]], out: Path, *, figures: bool = True
) -> list[str]:
    """Each compensator's outputs in ``out/LABEL`` and ``comparison.csv``/``.md``; the files.

    ``figures``: with each compensator's figures of its nominal trial.
    """
    written: list[str] = []
    rows = []
    for label, trials in results.items():
        written += write_marths_outputs(trials, out / label, compensator=label, figures=figures)
        uncertain = [r for r in trials if r.trial.trial > 1] or trials
        row: dict[str, object] = {
            'compensator': label,
            'trials': len(trials),
            'j1_zero_on_both': sum(
                r.criteria.as_dict()['J1'][0] == 0 and r.criteria.as_dict()['J1'][1] == 0
                for r in trials
            ),
            'realisable': sum(r.realisable for r in trials),
        }
        for (name, i), column in zip(COMPARED, COMPARED_NAMES, strict=True):
            values = np.array([r.criteria.as_dict()[name][i] for r in uncertain])
            key = _key(column)
            row[f'{key}_mean'] = float(values.mean())
            row[f'{key}_worst'] = float(values[np.argmax(np.abs(values))])
        rows.append(row)
    write_rows_csv(out / 'comparison.csv', rows)
    first = next(iter(results.values()))
    spec = first[0].trial
    over = 'uncertain' if any(r.trial.trial > 1 for r in first) else 'nominal'
    lines = [
        '# maRTHS comparison',
        '',
        f'{spec.record} x {spec.scale:g}, {spec.rate_hz:g} Hz, {len(first)} trials (seed '
        f'{spec.seed}): the mean (worst) over the {over} trials, J1 in ms, the others in %; '
        'the trials with J1 = 0 on both actuators and those within the volt limit, of all.',
        '',
        '| compensator | J1 = 0 on both | realisable | ' + ' | '.join(COMPARED_NAMES) + ' |',
        '| --- | ---: | ---: | ' + ' | '.join('---:' for _ in COMPARED_NAMES) + ' |',
    ]
    for row in rows:
        cells = [
            f'{row[_key(c) + "_mean"]:.2f} ({row[_key(c) + "_worst"]:.2f})' for c in COMPARED_NAMES
        ]
        lines.append(
            f'| {row["compensator"]} | {row["j1_zero_on_both"]} of {row["trials"]} | '
            f'{row["realisable"]} of {row["trials"]} | ' + ' | '.join(cells) + ' |'
        )
    (out / 'comparison.md').write_text('\n'.join([*lines, '']), encoding='utf-8')
    return [*written, f'table: {out / "comparison.csv"}', f'table: {out / "comparison.md"}']


def _key(column: str) -> str:
    """A comparison column's name in ``comparison.csv``: ``J1 act. 1`` -> ``J1_act_1``."""
    return column.replace(' ', '_').replace('.', '')
