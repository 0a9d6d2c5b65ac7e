"""The vRTHS benchmark's outputs: ``benchmark.csv``, ``benchmark.md`` (J1-J9) and figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rths_substructure.studies.tables import write_rows_csv
from rths_substructure.studies.vrths import RATE_HZ, TrialResult

J_KEYS = ('j1_ms', *(f'j{i}_pct' for i in range(2, 10)))


def summary_rows(results: Sequence[TrialResult]) -> list[dict[str, Any]]:
    """Mean, sample standard deviation and worst of each J per compensator and case."""
    groups: dict[tuple[str, int, str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault((r.spec.compensator, r.spec.case, r.spec.record), []).append(r)
    rows = []
    for (label, case, record), members in groups.items():
        scored = [r.criteria.as_json() for r in members if r.criteria is not None and r.valid]
        row: dict[str, Any] = {
            'compensator': label,
            'case': case,
            'record': record,
            'trials': len(members),
            'valid': sum(r.valid for r in members),
            'peak_force_n': max(r.peak_force_n for r in members),
        }
        for key in J_KEYS:
            values = np.array([s[key] for s in scored], dtype=float)
            row[f'{key}_mean'] = float(values.mean()) if values.size else None
            row[f'{key}_std'] = float(values.std(ddof=1)) if values.size > 1 else None
            row[f'{key}_worst'] = float(values.max()) if values.size else None
        rows.append(row)
    return rows


def write_tables(results: Sequence[TrialResult], out: Path) -> list[dict[str, Any]]:
    """``benchmark.csv`` (one row per trial) and ``benchmark.md`` (per compensator and case)."""
    out.mkdir(parents=True, exist_ok=True)
    write_rows_csv(out / 'benchmark.csv', [r.row() for r in results])
    summary = summary_rows(results)

    def cell(value: float | None, spec: str) -> str:
        return '-' if value is None else format(value, spec)

    lines = [
        '# vRTHS benchmark',
        '',
        'Mean (worst over the valid trials) of each criterion; J1 in ms, J2-J9 in %.',
        '',
        '| compensator | case | record | trials | valid | peak force N | '
        + ' | '.join(k.split('_')[0].upper() for k in J_KEYS)
        + ' |',
        '| --- | ---: | --- | ---: | ---: | ---: | ' + ' | '.join('---:' for _ in J_KEYS) + ' |',
    ]
    for s in summary:
        cells = [
            f'{cell(s[f"{k}_mean"], ".1f" if k == "j1_ms" else ".2f")} '
            f'({cell(s[f"{k}_worst"], ".1f" if k == "j1_ms" else ".2f")})'
            for k in J_KEYS
        ]
        lines.append(
            f'| {s["compensator"]} | {s["case"]} | {s["record"]} | {s["trials"]} | '
            f'{s["valid"]} | {s["peak_force_n"]:.0f} | ' + ' | '.join(cells) + ' |'
        )
    (out / 'benchmark.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return summary


def write_figures(nominal: TrialResult, results: Sequence[TrialResult], out: Path) -> list[Path]:
    """Floor-1 time histories of the nominal trial (with a zoom) and the J bars per compensator."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written = []
    s = nominal.series
    if s:
        t = np.arange(s['target'].size) / RATE_HZ
        fig, (full, zoom) = plt.subplots(2, 1, figsize=(10, 6))
        peak = int(np.argmax(np.abs(s['reference'][:, 0])))
        window = slice(max(0, peak - 1024), peak + 1024)
        for ax, part in ((full, slice(None)), (zoom, window)):
            ax.plot(t[part], 1e3 * s['reference'][part, 0], label='reference x_r1', lw=1.2)
            ax.plot(t[part], 1e3 * s['target'][part], label='target y1', lw=0.9)
            ax.plot(t[part], 1e3 * s['measured'][part], label='measured x_m', lw=0.9, ls='--')
            ax.set_ylabel('floor 1 (mm)')
            ax.grid(alpha=0.3)
        zoom.set_xlabel('time (s)')
        full.legend(loc='upper right')
        full.set_title(
            f'vRTHS case {nominal.spec.case}, {nominal.spec.record}, {nominal.spec.compensator}'
        )
        fig.tight_layout()
        path = out / 'time_histories_floor1.png'
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    summary = summary_rows(results)
    if summary:
        fig, axes = plt.subplots(3, 3, figsize=(12, 9))
        labels = [f'{r["compensator"]}\ncase {r["case"]}' for r in summary]
        for ax, key in zip(axes.flat, J_KEYS, strict=True):
            means = [r[f'{key}_mean'] or 0.0 for r in summary]
            spread = [r[f'{key}_std'] or 0.0 for r in summary]
            ax.bar(range(len(summary)), means, yerr=spread, capsize=3)
            ax.set_xticks(range(len(summary)), labels, fontsize=6, rotation=45)
            ax.set_title(key)
        fig.tight_layout()
        path = out / 'criteria_bars.png'
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written
