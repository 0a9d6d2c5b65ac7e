"""``rths sweep``: the paper's compensator study (Section 5), numerical and on the simulator.

The 72 FIR compensators (LS, WLS, MM x n in 25, 50, 75, 100, 200, 300 x fc in 32, 64, 96,
128 Hz) and the baselines (NPZ-Ignore, ZPETC, ZMETC, model-based feedforward with alpha 3, 5, 7
on Models #1 and #2, none) are designed from the identified model and evaluated under BLWN
0-10, 0-20 and 0-30 Hz at 0.2 in, twice: on the identified model itself (the paper's numerical
study) and on the simulated actuator's true plant, which the identified model only approximates
(its experimental study). Each evaluation runs the desired displacement through G and the plant
(``lfilter`` of their transfer functions, the arithmetic of the loop without its per-step
Python) and measures delay (Eq. 17, from the H1 estimate) and RMS error (Eq. 18) as
``rths analyze`` does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import lfilter

from rths_compensator.compensators.fir import SWEEP_CUTOFFS_HZ, SWEEP_TAPS
from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.design.fir_problem import DEFAULT_EPSILON, SCHEMES
from rths_compensator.identification.model_files import model_sampling, read_model
from rths_compensator.metrics import (
    estimate_frequency_response,
    mean_delay,
    relative_rms_error,
)
from rths_compensator.registry import CompensatorSpec, build_design, design_cost, study_variants
from rths_msgs_py.models.plants import discretise, named_plant
from rths_msgs_py.params import ParameterValue
from rths_msgs_py.sampling import Sampling
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.studies.executor import Executor, LocalExecutor
from rths_substructure.studies.tables import write_rows_csv

BANDS_HZ = (10.0, 20.0, 30.0)
PEAK_M = 0.00508


@dataclass(frozen=True, kw_only=True)
class SweepRow:
    """One compensator's design and evaluation."""

    label: str
    spec: CompensatorSpec
    design: CompensatorDesign | None = field(repr=False)
    error: str = ''
    design_s: float = 0.0
    results: dict[str, float] = field(default_factory=dict)

    def as_record(self) -> dict[str, Any]:
        """A flat row for the CSV table."""
        opt = self.design.report.get('optimisation', {}) if self.design else {}
        return {
            'compensator': self.label,
            'type': self.spec.type,
            'scheme': self.spec.values.get('scheme', ''),
            'n': self.spec.values.get('n_taps', ''),
            'fc_hz': self.spec.values.get('fc_hz', ''),
            'status': opt.get('status', 'ok') if self.design else f'refused: {self.error}',
            'design_s': round(self.design_s, 3),
            'noise_gain': self.design.report.get('noise_gain', '') if self.design else '',
            'stopband_peak_gain': opt.get('stopband_peak_gain', ''),
            **self.results,
        }


@dataclass(frozen=True, kw_only=True)
class SweepGrid:
    """Which FIR designs a sweep makes (the paper's 72 by default)."""

    schemes: tuple[str, ...] = SCHEMES
    taps: tuple[int, ...] = SWEEP_TAPS
    cutoffs_hz: tuple[float, ...] = SWEEP_CUTOFFS_HZ


def specs(
    model_file: Path, *, epsilon: float, grid: SweepGrid | None = None
) -> list[tuple[str, CompensatorSpec]]:
    """Every compensator of the study, labelled: each registered type's ``sweep`` variants."""
    grid = grid or SweepGrid()
    fir_axes: dict[str, tuple[ParameterValue, ...]] = {
        'scheme': grid.schemes,
        'n_taps': grid.taps,
        'fc_hz': grid.cutoffs_hz,
    }
    return study_variants(
        'sweep',
        common={'model_file': str(model_file), 'epsilon': epsilon},
        axes={'fir': fir_axes},
    )


def evaluate(
    design: CompensatorDesign,
    plant: tuple[Any, Any],
    desired: np.ndarray,
    *,
    bw: float,
    rate_hz: float,
) -> tuple[float, float]:
    """Delay (ms) and RMS error (%) of the compensated plant under ``desired``."""
    command = lfilter(design.num, design.den, desired)
    measured = lfilter(plant[0], plant[1], command)
    if not np.all(np.isfinite(measured)):
        return float('nan'), float('nan')
    est = estimate_frequency_response(desired, measured, rate_hz=rate_hz)
    return (
        1e3 * mean_delay(est.freqs_hz, est.response, (0.0, bw)),
        relative_rms_error(measured, desired),
    )


def _design_worker(job: tuple[str, CompensatorSpec, float]) -> tuple[str, Any, str, float]:
    """Build one design in a worker process (Clarabel on one thread there)."""
    from rths_compensator.design import fir_problem as fir_design

    fir_design.SOLVER_THREADS = 1
    label, spec, rate_hz = job
    start = time.perf_counter()
    try:
        return label, build_design(spec, rate_hz=rate_hz), '', time.perf_counter() - start
    except CompensatorError as err:
        return label, None, str(err), time.perf_counter() - start


def design_all(
    jobs: list[tuple[str, CompensatorSpec]],
    *,
    rate_hz: float,
    executor: Executor | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, tuple[Any, str, float]]:
    """Every design, through ``executor`` (default: two local worker processes)."""
    # the slow designs (many taps, MiniMax) first, so that the workers end together
    work = sorted(
        ((label, spec, rate_hz) for label, spec in jobs), key=lambda job: -design_cost(job[1])
    )
    results = (executor or LocalExecutor(workers=2)).map(
        _design_worker, work, progress=(lambda r: progress(r[0])) if progress else None
    )
    return {label: (design, error, seconds) for label, design, error, seconds in results}


def run_sweep(
    model_file: Path,
    *,
    true_plant: str = 'model2',
    sampling: Sampling | None = None,
    epsilon: float = DEFAULT_EPSILON,
    duration_s: float = 20.0,
    rate_hz: float = 1024.0,
    grid: SweepGrid | None = None,
    executor: Executor | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[SweepRow]:
    """Design and evaluate every compensator of the study.

    The simulated actuator (``true_plant``) is measured in ``sampling``'s convention, by
    default the one the model file's data were recorded in.
    """
    model = read_model(model_file)
    sampling = sampling or model_sampling(model_file)
    truth_num, truth_den = (
        discretise(named_plant(true_plant).model, rate_hz=rate_hz)
        .as_sampled(sampling)
        .transfer_function()
    )
    signals = {
        bw: BandLimitedWhiteNoise(
            bandwidth_hz=bw, peak_m=PEAK_M, duration_s=duration_s, seed=1
        ).generate(rate_hz)
        for bw in BANDS_HZ
    }
    jobs = specs(model_file, epsilon=epsilon, grid=grid)
    designs = design_all(jobs, rate_hz=rate_hz, executor=executor, progress=progress)
    rows = []
    for label, spec in jobs:
        design, error, seconds = designs[label]
        if design is None:
            rows.append(
                SweepRow(label=label, spec=spec, design=None, error=error, design_s=seconds)
            )
            continue
        results: dict[str, float] = {}
        for bw, desired in signals.items():
            for study, (num, den) in (
                ('num', (model.b, model.a)),
                ('exp', (truth_num, truth_den)),
            ):
                delay, rmse = evaluate(design, (num, den), desired, bw=bw, rate_hz=rate_hz)
                results[f'delay_ms_{study}_{bw:g}hz'] = delay
                results[f'rmse_pct_{study}_{bw:g}hz'] = rmse
        rows.append(
            SweepRow(label=label, spec=spec, design=design, design_s=seconds, results=results)
        )
    return rows


def write_study(
    rows: list[SweepRow], model_file: Path, out: Path, *, true_plant: str = 'model2'
) -> None:
    """What ``rths sweep`` writes: the tables (CSV, Markdown) and the figures (Figs. 3-5, 7)."""
    write_tables(rows, out)
    write_figures(rows, model_file, out, true_plant=true_plant)


def write_tables(rows: list[SweepRow], out: Path) -> None:
    """``sweep.csv`` and ``sweep.md``."""
    out.mkdir(parents=True, exist_ok=True)
    records = [r.as_record() for r in rows]
    write_rows_csv(out / 'sweep.csv', records)
    cols = [
        'compensator',
        'status',
        'design_s',
        'delay_ms_num_20hz',
        'rmse_pct_num_20hz',
        'delay_ms_exp_30hz',
        'rmse_pct_exp_30hz',
        'noise_gain',
    ]
    lines = ['| ' + ' | '.join(cols) + ' |', '|' + ' --- |' * len(cols)]
    for rec in records:
        cells = []
        for c in cols:
            v = rec.get(c, '')
            cells.append(f'{v:.4g}' if isinstance(v, float) else str(v)[:60])
        lines.append('| ' + ' | '.join(cells) + ' |')
    (out / 'sweep.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')


def write_figures(
    rows: list[SweepRow], model_file: Path, out: Path, *, true_plant: str, rate_hz: float = 1024.0
) -> None:
    """Surfaces over (n, fc) per scheme (Figs. 4-5), the Bode plot (Fig. 3), bars (Fig. 7)."""
    by = {r.label: r for r in rows}
    _surface_figures(by, out)
    _bode_figure(by, model_file, out)
    _bar_figure(rows, out, true_plant=true_plant)


def _surface_figures(by: dict[str, SweepRow], out: Path) -> None:
    """Figs. 4-5: the delay and the RMS error over (n, fc), per scheme, both studies."""
    from rths_substructure.analysis.plots import plt

    for metric, title in (('delay_ms', 'delay (ms)'), ('rmse_pct', 'RMS error (%)')):
        fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True, sharey=True)
        for col, scheme in enumerate(SCHEMES):
            for row_i, study in enumerate(('num', 'exp')):
                grid = np.full((len(SWEEP_CUTOFFS_HZ), len(SWEEP_TAPS)), np.nan)
                for i, fc in enumerate(SWEEP_CUTOFFS_HZ):
                    for j, n in enumerate(SWEEP_TAPS):
                        r = by.get(f'fir-{scheme}-n{n}-fc{fc:g}')
                        if r is not None and r.results:
                            grid[i, j] = r.results[f'{metric}_{study}_20hz']
                ax = axes[row_i, col]
                mesh = ax.pcolormesh(
                    np.arange(len(SWEEP_TAPS) + 1),
                    np.arange(len(SWEEP_CUTOFFS_HZ) + 1),
                    grid,
                    shading='flat',
                    cmap='viridis',
                )
                fig.colorbar(mesh, ax=ax)
                for i in range(len(SWEEP_CUTOFFS_HZ)):
                    for j in range(len(SWEEP_TAPS)):
                        if np.isfinite(grid[i, j]):
                            ax.text(
                                j + 0.5,
                                i + 0.5,
                                f'{grid[i, j]:.2g}',
                                ha='center',
                                va='center',
                                fontsize=7,
                                color='w',
                            )
                ax.set_title(f'{scheme.upper()} {"numerical" if study == "num" else "simulator"}')
                ax.set_xticks(np.arange(len(SWEEP_TAPS)) + 0.5, [str(n) for n in SWEEP_TAPS])
                ax.set_yticks(
                    np.arange(len(SWEEP_CUTOFFS_HZ)) + 0.5, [f'{f:g}' for f in SWEEP_CUTOFFS_HZ]
                )
        for ax in axes[-1]:
            ax.set_xlabel('n')
        for ax in axes[:, 0]:
            ax.set_ylabel('fc (Hz)')
        fig.suptitle(f'{title}, BLWN 0-20 Hz, 0.2 in')
        fig.tight_layout()
        fig.savefig(out / f'surface_{metric}.png', dpi=100)
        plt.close(fig)


def _bode_figure(by: dict[str, SweepRow], model_file: Path, out: Path) -> None:
    """Fig. 3: the model's Bode plot and delay, before and after the LS n = 200, fc = 64 Hz FIR."""
    from rths_substructure.analysis.plots import plt

    model = read_model(model_file)
    f = np.linspace(0.25, 64, 256)
    t = model.frequency_response(f)
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    curves = {'no compensation': t}
    best = by.get('fir-ls-n200-fc64')
    if best is not None and best.design is not None:
        curves['FIR LS n=200 fc=64 Hz'] = t * best.design.frequency_response(f)
    for label, h in curves.items():
        phase = np.unwrap(np.angle(h))
        axes[0].plot(f, 20 * np.log10(np.abs(h)), label=label)
        axes[1].plot(f, np.degrees(phase))
        axes[2].plot(f, -1e3 * phase / (2 * np.pi * f))
    axes[0].set_ylabel('magnitude (dB)')
    axes[1].set_ylabel('phase (deg)')
    axes[2].set_ylabel('delay (ms), Eq. 17')
    axes[2].set_xlabel('frequency (Hz)')
    axes[0].legend()
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / 'bode_fig3.png', dpi=100)
    plt.close(fig)


def _bar_figure(rows: list[SweepRow], out: Path, *, true_plant: str) -> None:
    """Fig. 7: every compensator under BLWN 0-30 Hz on the simulator."""
    from rths_substructure.analysis.plots import plt

    shown = [r for r in rows if r.results and (r.spec.type != 'fir' or r.spec['fc_hz'] == 64.0)]
    labels = [r.label for r in shown]
    fig, axes = plt.subplots(2, 1, figsize=(12, 7), sharex=True)
    axes[0].bar(labels, [r.results['delay_ms_exp_30hz'] for r in shown])
    axes[0].axhline(1.0, color='k', lw=0.8, ls='--')
    axes[0].set_ylabel('delay (ms)')
    axes[1].bar(labels, [r.results['rmse_pct_exp_30hz'] for r in shown])
    axes[1].set_ylabel('RMS error (%)')
    axes[1].set_yscale('log')
    axes[1].tick_params(axis='x', rotation=90)
    fig.suptitle(f'BLWN 0-30 Hz, 0.2 in, on the simulated actuator ({true_plant})')
    fig.tight_layout()
    fig.savefig(out / 'bars_fig7.png', dpi=100)
    plt.close(fig)
