"""The maRTHS benchmark's outputs: ``marths.csv`` (J1-J10 per trial), ``marths.md`` and figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rths_substructure.studies.marths import MarthsTrialResult, noise_floor_j2
from rths_substructure.studies.tables import write_rows_csv

COMPONENTS = {
    'J1': ('act. 1', 'act. 2'),
    'J2': ('act. 1', 'act. 2'),
    'J3': ('act. 1', 'act. 2'),
    'J4': ('act. 1', 'act. 2'),
    'J5': ('x', 'theta'),
    'J6': ('x', 'theta'),
    'J7': ('x', 'theta'),
    'J8': ('x2', 'theta2', 'x3', 'theta3'),
    'J9': ('x', 'theta'),
    'J10': ('x2', 'theta2', 'x3', 'theta3'),
}
"""Each criterion's components, in the order of its values."""


def summary(results: Sequence[MarthsTrialResult]) -> dict[str, dict[str, tuple[float, ...]]]:
    """Per criterion: the nominal trial's values, and the uncertain trials' mean and worst.

    The benchmark reports the mean over the uncertain trials only (the nominal excluded); the
    worst is the largest value (the largest magnitude for J1, a delay that may be negative).
    """
    nominal = next((r for r in results if r.trial.trial == 1), None)
    uncertain = [r for r in results if r.trial.trial > 1]
    out: dict[str, dict[str, tuple[float, ...]]] = {}
    for name in COMPONENTS:
        entry: dict[str, tuple[float, ...]] = {}
        if nominal is not None:
            entry['nominal'] = nominal.criteria.as_dict()[name]
        if uncertain:
            values = np.array([r.criteria.as_dict()[name] for r in uncertain])
            entry['mean'] = tuple(float(v) for v in values.mean(axis=0))
            worst = values[np.argmax(np.abs(values), axis=0), np.arange(values.shape[1])]
            entry['worst'] = tuple(float(v) for v in worst)
        out[name] = entry
    return out


def write_marths_outputs(
    results: Sequence[MarthsTrialResult],
    out: Path,
    *,
    compensator: str = 'none',
    figures: bool = True,
) -> list[str]:
    """Write the tables and (``figures``) the figures; return one line per file written."""
    out.mkdir(parents=True, exist_ok=True)
    write_rows_csv(out / 'marths.csv', [r.row() for r in results])
    table = summary(results)
    first = results[0].trial
    uncertain = sum(r.trial.trial > 1 for r in results)
    over = (
        f'; the mean and worst over the {uncertain} uncertain trials (seed {first.seed})'
        if uncertain
        else ''
    )
    lines = [
        '# maRTHS benchmark',
        '',
        f'{first.record} x {first.scale:g}, {first.rate_hz:g} Hz, compensator {compensator}: '
        f'the nominal trial{over}. J1 and J4 in ms, the others in %.',
        '',
        '| criterion | component | ' + ' | '.join(_columns(table)) + ' |',
        '| --- | --- | ' + ' | '.join('---:' for _ in _columns(table)) + ' |',
    ]
    for name, components in COMPONENTS.items():
        for i, component in enumerate(components):
            cells = [format(table[name][c][i], '.2f') for c in _columns(table)]
            lines.append(f'| {name} | {component} | ' + ' | '.join(cells) + ' |')
    nominal = next((r for r in results if r.trial.trial == 1 and r.series is not None), None)
    if nominal is not None and nominal.series is not None and 'clean_mm' in nominal.series:
        # (a run through the node graph has no noise-free stroke: a lab measures none)
        floor = noise_floor_j2(nominal)
        lines += [
            '',
            f"The noise floor of J2 (a perfect actuator with the nominal trial's sensor noise): "
            f'{floor[0]:.2f} / {floor[1]:.2f} %.',
        ]
    realisable = sum(r.realisable for r in results)
    lines += ['', f'Realisable (the commands within 3.8 V): {realisable} of {len(results)}.', '']
    (out / 'marths.md').write_text('\n'.join(lines), encoding='utf-8')
    written = [f'table: {out / "marths.csv"}', f'table: {out / "marths.md"}']
    if figures:
        written += [f'figure: {p}' for p in _figures(results, out)]
    return written


def _columns(table: dict[str, dict[str, tuple[float, ...]]]) -> list[str]:
    return [c for c in ('nominal', 'mean', 'worst') if c in table['J1']]


def _figures(results: Sequence[MarthsTrialResult], out: Path) -> list[Path]:
    """The nominal trial's actuator tracking and global response, if its series were kept."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    series: dict[str, Any] | None = next((r.series for r in results if r.series), None)
    if series is None:
        return []
    rate = results[0].trial.rate_hz
    t = np.arange(series['target_mm'].shape[0]) / rate
    written = []
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, series['target_mm'][:, i], label=f'target xa{i + 1}', lw=1.0)
        ax.plot(t, series['measured_mm'][:, i], label=f'measured xa{i + 1}', lw=0.8, ls='--')
        ax.set_ylabel(f'actuator {i + 1} (mm)')
        ax.grid(alpha=0.3)
        ax.legend(loc='upper right')
    axes[-1].set_xlabel('time (s)')
    axes[0].set_title('maRTHS: actuator tracking (nominal trial)')
    fig.tight_layout()
    path = out / 'actuator_tracking.png'
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(path)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    panels = (
        ('interface x (mm)', series['reference'][:, 0], series['estimate'][:, 0]),
        ('interface theta (rad)', series['reference'][:, 1], series['estimate'][:, 1]),
        ('2nd storey x (m)', series['reference_storeys'][:, 0], series['numerical_storeys'][:, 0]),
        ('3rd storey x (m)', series['reference_storeys'][:, 2], series['numerical_storeys'][:, 2]),
    )
    for ax, (label, reference, rths) in zip(axes.flat, panels, strict=True):
        ax.plot(t, reference, label='reference', lw=1.0)
        ax.plot(t, rths, label='RTHS', lw=0.8, ls='--')
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc='upper right')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.suptitle('maRTHS: global response (nominal trial)')
    fig.tight_layout()
    path = out / 'global_response.png'
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(path)
    return written
