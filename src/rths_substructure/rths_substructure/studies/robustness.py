"""``rths study robustness``: every compensator on specimens that change (issue 15).

Two test beds, each a tracking test of BLWN 0-20 Hz:

* ``benchmark``: the vRTHS benchmark's transfer system (servo-valve, actuator and specimen as
  states), so the plant's dynamics change with the specimen; the designs start from its exact
  nominal model (``config/vrths/transfer_system_1024_tick.yaml``).
* ``paper``: the paper's test bed (Model #2 of Table 3, the identified model of Section 4.2),
  where the specimen only changes the measured force, not the displacement the compensator
  tracks.

Cases: the specimen's stiffness at 0.5, 0.75, 1, 1.5 and 2 times nominal for the whole test, and
a step from 1 to 0.6 times at 10 s (judged over the last 5 s, after the adaptive FIR has had
time to follow). Each compensator is designed once, in this process (the robust and
gain-bounded FIR take seconds), and every (bed, compensator, case) runs in process with the
cores the nodes run, on the study's executor.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from rths_actuator_sim.parameters import build_simulator
from rths_compensator.design.compensator_design import CompensatorDesign, check_gain_limit
from rths_compensator.parameters import running_compensator
from rths_compensator.registry import CompensatorSpec, build_design
from rths_msgs_py.errors import RthsError
from rths_substructure.analysis.results import CommandNoise
from rths_substructure.analysis.run import tracking_metrics
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.experiment.in_process import run_tracking
from rths_substructure.studies.executor import Executor, LocalExecutor

if TYPE_CHECKING:
    from matplotlib.colors import ListedColormap

RATE_HZ = 1024.0
BAND_HZ = (0.0, 20.0)
FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)
STEP_AT_S, STEP_TO = 10.0, 0.6
JUDGED_AFTER_STEP_S = 5.0
"""The step case is judged over the last 5 s."""
NOISE = {'noise.displacement_std_m': 1e-6, 'noise.force_std_n': 0.1, 'noise.seed': 7}
"""Sensor noise of every test (1 um, 0.1 N rms): identification sees noisy data."""
ADAPTIVE = {'adapt_interval_s': 1.0, 'adapt_window_s': 2.0, 'adapt_apply_s': 0.5}
ROBUST_MEMBERS = (0.75, 1.5)
"""The robust FIR's members besides the nominal plant (benchmark bed)."""
GAIN_BOUND = 1000.0


class RobustnessError(RthsError, ValueError):
    """A study that cannot be run as asked (an unknown bed or compensator, named)."""


@dataclass(frozen=True, kw_only=True)
class Bed:
    """A test bed: the actuator's parameters and the model the designs start from."""

    name: str
    actuator: dict[str, Any]
    model_file: Path
    model_ff: dict[str, Any]
    gain_limit: float
    robust: bool


def beds(config_dir: Path) -> dict[str, Bed]:
    """The two test beds, with the project's model files under ``config_dir``."""
    return {
        'benchmark': Bed(
            name='benchmark',
            actuator={
                'plant': 'vrths',
                'specimen.mass_kg': 29.13,
                'specimen.stiffness_n_per_m': 1190e3,
                'specimen.damping_n_s_per_m': 114.2208,
            },
            model_file=config_dir / 'vrths' / 'transfer_system_1024_tick.yaml',
            model_ff={'plant_model': 'identified'},
            gain_limit=5e5,  # the exact plant's inverse reaches 2.6e5 near Nyquist
            robust=True,
        ),
        'paper': Bed(
            name='paper',
            actuator={
                'plant': 'model2',
                'specimen.mass_kg': 580.0,
                'specimen.stiffness_n_per_m': 1403e3,
                'specimen.damping_n_s_per_m': 0.0,
            },
            model_file=config_dir / 'models' / 'model2_identified.yaml',
            model_ff={'plant_model': 'model2'},
            # ZMETC on this model: 1.01e5, the largest of the bed's designs (the study's FIR:
            # 6.0e4; the paper's unbounded FIR at epsilon 0.005: 7.6e4)
            gain_limit=2e5,
            robust=False,
        ),
    }


@dataclass(frozen=True, kw_only=True)
class Case:
    """A specimen over the test: its stiffness schedule (times, factors)."""

    label: str
    times_s: tuple[float, ...]
    factors: tuple[float, ...]

    @property
    def stepped(self) -> bool:
        """Whether the stiffness changes during the test."""
        return len(set(self.factors)) > 1


CASES = (
    *(Case(label=f'x{f:g}', times_s=(0.0,), factors=(f,)) for f in FACTORS),
    Case(label=f'step 1->{STEP_TO:g}', times_s=(0.0, STEP_AT_S), factors=(1.0, STEP_TO)),
)


def compensator_specs(bed: Bed) -> list[tuple[str, CompensatorSpec]]:
    """Every compensator the study runs on ``bed`` (FIR: LS, n = 200, fc = 32 Hz, eps 0.01)."""
    model = str(bed.model_file)
    fir = {'model_file': model, 'scheme': 'ls', 'n_taps': 200, 'fc_hz': 32.0, 'epsilon': 0.01}
    out = [
        ('none', CompensatorSpec.of('none')),
        ('fir', CompensatorSpec.of('fir', **fir)),
        ('fir-bounded', CompensatorSpec.of('fir', **fir, max_gain=GAIN_BOUND)),
        ('fir-adaptive', CompensatorSpec.of('fir', **fir, **ADAPTIVE)),
    ]
    if bed.robust:
        members = ','.join(str(_member_file(bed, k)) for k in ROBUST_MEMBERS)
        robust = fir | {'n_taps': 100, 'max_gain': GAIN_BOUND, 'robust_models': members}
        out.append(('fir-robust', CompensatorSpec.of('fir', **robust)))
    out += [
        ('npz_ignore', CompensatorSpec.of('npz_ignore', model_file=model)),
        ('zpetc', CompensatorSpec.of('zpetc', model_file=model)),
        ('zmetc', CompensatorSpec.of('zmetc', model_file=model)),
        ('model_ff', CompensatorSpec.of('model_ff', model_file=model, **bed.model_ff)),
        ('ats', CompensatorSpec.of('ats')),
        ('extrapolation', CompensatorSpec.of('extrapolation')),
        ('amb', CompensatorSpec.of('amb')),
    ]
    return out


def _member_file(bed: Bed, factor: float) -> Path:
    return bed.model_file.parent / f'robust_members/stiffness_{factor:g}.yaml'


def write_members(bed: Bed, work: Path) -> Bed:
    """Write the robust FIR's member plants (the transfer system at ``ROBUST_MEMBERS``)."""
    from rths_actuator_sim.models.transfer_system import TransferSystem
    from rths_compensator.identification.model_files import write_model

    model_file = work / bed.model_file.name
    model_file.parent.mkdir(parents=True, exist_ok=True)
    model_file.write_bytes(bed.model_file.read_bytes())
    moved = replace(bed, model_file=model_file)
    nominal = TransferSystem()
    for factor in ROBUST_MEMBERS:
        plant = nominal.with_stiffness(nominal.ke * factor)
        model = plant.discretise(rate_hz=RATE_HZ).as_sampled('tick').as_arx()
        write_model(
            _member_file(moved, factor),
            model,
            sampling='tick',
            source=f'vRTHS transfer system at {factor:g} times the specimen stiffness',
        )
    return moved


@dataclass(frozen=True, kw_only=True)
class Job:
    """One test: a bed, a designed compensator, a case."""

    bed: Bed
    label: str
    design: CompensatorDesign = field(repr=False)
    case: Case
    duration_s: float
    seed: int


@dataclass(frozen=True, kw_only=True)
class Row:
    """One test's figures over its judged span."""

    bed: str
    compensator: str
    case: str
    delay_ms: float | None
    rmse_percent: float | None
    command_noise_ratio: float | None
    judged_s: float
    redesigns: int
    seconds: float
    note: str = ''
    error_trace: tuple[float, ...] = field(default=(), repr=False)
    """RMS of measured minus desired over each quarter second, relative to the desired's RMS
    over the test (%)."""

    def as_json(self) -> dict[str, Any]:
        """The row as written to ``robustness.json`` (``robustness.csv``: no trace)."""
        return dict(self.__dict__)


def run_job(job: Job) -> Row:
    """Run one test in process and judge it (the step case over its last 5 s)."""
    started = time.perf_counter()
    actuator = build_simulator(
        {
            'loop_rate_hz': RATE_HZ,
            'sampling': 'tick',
            **job.bed.actuator,
            **NOISE,
            'specimen.schedule.times_s': job.case.times_s,
            'specimen.schedule.factors': job.case.factors,
        }
    )
    desired = BandLimitedWhiteNoise(
        bandwidth_hz=BAND_HZ[1], peak_m=0.002, duration_s=job.duration_s, seed=job.seed
    ).generate(RATE_HZ)
    compensator = running_compensator(
        {'loop_rate_hz': RATE_HZ, 'gain_limit': job.bed.gain_limit}, job.design
    )
    record = run_tracking(desired, compensator=compensator, actuator=actuator, rate_hz=RATE_HZ)
    judged = record.steps
    if job.case.stepped:
        judged = min(record.steps, round(JUDGED_AFTER_STEP_S * RATE_HZ))
    span = slice(record.steps - judged, record.steps)
    metrics = tracking_metrics(
        record.desired[span], record.displacement[span], rate_hz=RATE_HZ, band_hz=BAND_HZ
    )
    fc = job.design.parameters.get('fc_hz')
    noise = CommandNoise.of(  # over the whole test: it starts and ends at rest (no leakage)
        record.command, record.desired, rate_hz=RATE_HZ, above_hz=float(fc) if fc else BAND_HZ[1]
    )
    quarter = round(0.25 * RATE_HZ)
    blocks = (record.displacement - record.desired)[: record.steps // quarter * quarter]
    scale = float(np.sqrt(np.mean(record.desired**2))) or 1.0
    trace = np.sqrt(np.mean(blocks.reshape(-1, quarter) ** 2, axis=1)) / scale * 100
    note = metrics.note
    if record.trip is not None:
        note = f'tripped at step {record.steps}: {record.trip.reason}'
    return Row(
        bed=job.bed.name,
        compensator=job.label,
        case=job.case.label,
        delay_ms=metrics.values.get('delay_ms'),
        rmse_percent=metrics.values.get('rmse_percent'),
        command_noise_ratio=noise.ratio,
        judged_s=judged / RATE_HZ,
        redesigns=sum(1 for o in compensator.outcomes if o.accepted),
        seconds=time.perf_counter() - started,
        note=note,
        error_trace=tuple(float(v) for v in trace),
    )


def design_all(
    chosen: Sequence[Bed], *, only: set[str] | None = None
) -> list[tuple[Bed, str, CompensatorDesign, float]]:
    """Every compensator of every bed, designed once: ``(bed, label, design, seconds)``.

    Raises:
        CompensatorError: A design that cannot be made, or one above the bed's gain limit.

    """
    out = []
    for bed in chosen:
        for label, spec in compensator_specs(bed):
            if only and label not in only:
                continue
            started = time.perf_counter()
            design = build_design(spec, rate_hz=RATE_HZ)
            check_gain_limit(design, bed.gain_limit)  # the guard its redesigns meet as well
            out.append((bed, label, design, time.perf_counter() - started))
    return out


def run_study(
    config_dir: Path,
    work: Path,
    *,
    bed_names: Sequence[str] = ('benchmark', 'paper'),
    only: set[str] | None = None,
    duration_s: float = 20.0,
    seed: int = 1,
    executor: Executor | None = None,
    progress: Callable[[Row], None] | None = None,
) -> tuple[list[Row], dict[str, float]]:
    """Design, then run every (bed, compensator, case); the rows and each design's time.

    Raises:
        RobustnessError: An unknown bed or compensator label.

    """
    known = beds(config_dir)
    unknown = sorted(set(bed_names) - set(known))
    if unknown:
        msg = f'--beds: unknown test bed {unknown[0]!r} (known: {", ".join(known)})'
        raise RobustnessError(msg)
    chosen = [known[name] for name in bed_names]
    chosen = [write_members(bed, work / bed.name) if bed.robust else bed for bed in chosen]
    labels = {label for bed in chosen for label, _ in compensator_specs(bed)}
    missing = sorted((only or set()) - labels)
    if missing:
        msg = f'--only: unknown compensator {missing[0]!r} (known: {", ".join(sorted(labels))})'
        raise RobustnessError(msg)
    if duration_s <= STEP_AT_S + JUDGED_AFTER_STEP_S - 1e-9:
        msg = f'--duration: must exceed {STEP_AT_S + JUDGED_AFTER_STEP_S:g} s, got {duration_s:g}'
        raise RobustnessError(msg)
    designs = design_all(chosen, only=only)
    jobs = [
        Job(bed=bed, label=label, design=design, case=case, duration_s=duration_s, seed=seed)
        for bed, label, design, _ in designs
        for case in CASES
    ]
    rows = (executor or LocalExecutor()).map(run_job, jobs, progress=progress)
    times = {f'{bed.name}/{label}': seconds for bed, label, _, seconds in designs}
    return rows, times


def _cell(row: Row | None) -> str:
    if row is None or row.rmse_percent is None:
        return '-' if row is None else (row.note or '-')
    delay = '-' if row.delay_ms is None else f'{row.delay_ms:+.2f}'
    return f'{row.rmse_percent:.2f} / {delay}'


def write_tables(rows: Sequence[Row], out: Path) -> Path:
    """``robustness.csv``, ``robustness.json`` and ``robustness.md`` (one table per bed)."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / 'robustness.csv').open('w', newline='', encoding='utf-8') as f:
        fields = [k for k in rows[0].as_json() if k != 'error_trace']
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction='ignore')
        writer.writeheader()
        writer.writerows(r.as_json() for r in rows)
    (out / 'robustness.json').write_text(json.dumps([r.as_json() for r in rows], indent=1))
    lines = [
        '# Compensators on specimens that change (rths study robustness)',
        '',
        f'BLWN 0-{BAND_HZ[1]:g} Hz, 2 mm peak, {RATE_HZ:g} Hz, tick; sensor noise 1 um and 0.1 N. '
        'Each cell: RMS error % / delay ms (Eq. 17) over the whole test; the step case over '
        f"its last {JUDGED_AFTER_STEP_S:g} s. The command noise ratio (the command's content "
        "above the design's fc, or 20 Hz, over the desired's) is over the whole test.",
    ]
    for bed in dict.fromkeys(r.bed for r in rows):
        mine = [r for r in rows if r.bed == bed]
        cases = list(dict.fromkeys(r.case for r in mine))
        by = {(r.compensator, r.case): r for r in mine}
        header = '| compensator | ' + ' | '.join(cases) + ' |'
        rule = '|---' * (len(cases) + 1) + '|'
        lines += ['', f'## {bed}: RMS error % / delay ms', '', header, rule]
        for comp in dict.fromkeys(r.compensator for r in mine):
            cells = ' | '.join(_cell(by.get((comp, c))) for c in cases)
            lines.append(f'| {comp} | {cells} |')
        lines += ['', f'## {bed}: command noise ratio (above fc, or 20 Hz)', '', header, rule]
        for comp in dict.fromkeys(r.compensator for r in mine):
            ratios = [by.get((comp, c)) for c in cases]
            cells = ' | '.join(
                '-'
                if r is None or r.command_noise_ratio is None
                else f'{r.command_noise_ratio:.3g}'
                for r in ratios
            )
            lines.append(f'| {comp} | {cells} |')
    path = out / 'robustness.md'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def write_figures(rows: Sequence[Row], out: Path) -> list[Path]:
    """RMS error and delay against the stiffness factor, per bed and compensator."""
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r.compensator for r in rows))
    tab20 = cast('ListedColormap', plt.get_cmap('tab20'))  # get_cmap is typed as any Colormap
    palette = cast('Sequence[tuple[float, float, float]]', tab20.colors)  # typed as ArrayLike
    # one colour and line style per compensator, the same in every figure
    style: dict[str, dict[str, Any]] = {
        name: {'color': palette[(2 * i) % 20 + (i // 10) % 2], 'ls': ('-', '--', ':')[i % 3]}
        for i, name in enumerate(names)
    }
    paths = []
    for bed in dict.fromkeys(r.bed for r in rows):
        mine = [r for r in rows if r.bed == bed and r.rmse_percent is not None]
        fig, (ax_rms, ax_delay) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
        for comp in dict.fromkeys(r.compensator for r in mine):
            steady = [r for r in mine if r.compensator == comp and not r.case.startswith('step')]
            x = [float(r.case[1:]) for r in steady]
            ax_rms.plot(x, [r.rmse_percent for r in steady], marker='o', label=comp, **style[comp])
            ax_delay.plot(x, [r.delay_ms for r in steady], marker='o', label=comp, **style[comp])
        for ax, name in ((ax_rms, 'RMS error (%)'), (ax_delay, 'delay (ms, Eq. 17)')):
            ax.set_xscale('log')
            ax.set_xticks(FACTORS, [f'{f:g}' for f in FACTORS])
            ax.set_xticks([], minor=True)
            ax.set_xlabel('specimen stiffness / nominal')
            ax.set_ylabel(name)
            ax.grid(True, which='both', alpha=0.3)
        ax_rms.set_yscale('log')
        ax_delay.legend(fontsize=7, ncol=2)
        fig.suptitle(f'{bed}: BLWN 0-20 Hz, each compensator against the specimen stiffness')
        path = out / f'robustness_{bed}.png'
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
        stepped = [r for r in rows if r.bed == bed and r.case.startswith('step') and r.error_trace]
        if stepped:
            fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
            for r in stepped:
                if r.compensator == 'none':
                    continue
                t = (np.arange(len(r.error_trace)) + 0.5) * 0.25
                ax.plot(t, r.error_trace, label=r.compensator, lw=1.2, **style[r.compensator])
            ax.axvline(STEP_AT_S, color='k', ls=':', lw=1)
            ax.set_yscale('log')
            ax.set_xlabel('time (s); the stiffness steps from 1 to 0.6 times at the dotted line')
            ax.set_ylabel('RMS error per 0.25 s (%)')
            ax.grid(True, which='both', alpha=0.3)
            ax.legend(fontsize=7, ncol=3)
            path = out / f'robustness_{bed}_step.png'
            fig.savefig(path, dpi=120)
            plt.close(fig)
            paths.append(path)
    return paths
