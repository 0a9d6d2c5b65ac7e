"""The short Markdown report ``rths run`` leaves beside the bag."""

from __future__ import annotations

from typing import Any

from rths_substructure.paper import table4_row


def paper_comparison(analysis: dict[str, Any]) -> list[str]:
    """Lines comparing an uncompensated BLWN segment with the paper's Table 4 row."""
    signal = analysis.get('signal', {})
    if signal.get('source') != 'blwn':
        return []
    row = table4_row(signal.get('bandwidth_hz', -1))
    lines = []
    for seg in analysis['segments']:
        if seg['compensator'] != 'none' or row is None or seg['delay_ms'] is None:
            continue
        lines.append(
            f'BLWN 0-{signal["bandwidth_hz"]:g} Hz, no compensation: delay '
            f'{seg["delay_ms"]:.1f} ms (paper, Table 4: {row["delay_ms"]} ms), fitted-line '
            f'{seg["fitted_delay_ms"]:.1f} ms (paper: {row["fitted_delay_ms"]} ms), RMS error '
            f'{seg["rmse_percent"]:.1f} % (paper: {row["rmse_percent"]} %)'
        )
    return lines


def markdown_report(analysis: dict[str, Any], *, config: str, table: str) -> str:
    """The run's report: what ran, how it ended, the segment table, the paper's figures."""
    lines = [
        '# rths run report',
        '',
        f'- configuration: `{config}`',
        f'- outcome: **{analysis["outcome"]}**'
        + (f' ({analysis["fault"]})' if analysis.get('fault') else ''),
        f'- steps: {analysis["steps_run"]} of {analysis["steps_planned"]} at '
        f'{analysis["rate_hz"]:g} Hz',
        f'- bag: `{analysis["bag"]}`',
        '',
        '## Segments',
        '',
        '```',
        table,
        '```',
        '',
        'Delay: Eq. 17 averaged over the input band, from the H1 estimate (Welch, 1 s Hann',
        'segments) of the desired-to-measured response. RMS error: Eq. 18.',
    ]
    comparison = paper_comparison(analysis)
    if comparison:
        lines += ['', '## Against the paper', '', *[f'- {c}' for c in comparison]]
    return '\n'.join(lines) + '\n'
