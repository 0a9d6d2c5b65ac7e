"""The short Markdown report ``rths run`` leaves beside the bag."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rths_substructure.analysis.paper import FIR_WORDING, rths_paper_row, table4_row

if TYPE_CHECKING:
    from collections.abc import Mapping

    from rths_substructure.analysis.results import RunAnalysis
    from rths_substructure.recording.recorded_run import RecordedRun


def ground_name(signal: Mapping[str, Any]) -> str:
    """``elcentro``, ``blwn`` or the record's file name, for a structure-mode run."""
    ground = signal.get('ground', {})
    if ground.get('source') == 'blwn':
        return 'blwn'
    name = Path(str(ground.get('file', ''))).name.lower()
    return 'elcentro' if 'elcentro' in name or 'elc' in name else name


def _structure_kind(structure: Mapping[str, Any]) -> str:
    """Whose frequencies a structure's description gives."""
    return 'numerical substructure' if 'opensees_model' in structure else 'whole frame'


def _rths_comparison(analysis: RunAnalysis) -> list[str]:
    ground = ground_name(analysis.signal)
    lines = []
    for seg in analysis.segments:
        row = rths_paper_row(ground, seg.compensator)
        m = seg.metrics
        if row is None or m.delay_ms is None:
            continue
        fir = seg.compensator.startswith('fir')

        def paper(metric: str, unit: str, row: dict[str, float] = row, fir: bool = fir) -> str:
            words = f'{FIR_WORDING[metric]} ' if fir else ''
            return f'(paper: {words}{row[metric]:g} {unit})'

        parts = [f'delay {m.delay_ms:.2f} ms {paper("delay_ms", "ms")}']
        if 'rmse_percent' in row:
            parts.append(f'RMS error {m.rmse_percent:.2f} % {paper("rmse_percent", "%")}')
        if 'rmse_rths_percent' in row:
            parts.append(
                f'RTHS error {m.rmse_rths_percent:.2f} % {paper("rmse_rths_percent", "%")}'
            )
        lines.append(f'RTHS, {ground}, {seg.compensator}: ' + ', '.join(parts))
    return lines


PAPER_PLANTS = frozenset({'model1', 'model2'})
"""The simulator's plants of the paper's actuator (Models #1 and #2), which its tables describe."""


def paper_comparison(analysis: RunAnalysis) -> list[str]:
    """Lines comparing a run with the paper: Table 4 (BLWN tracking) or Section 6.2 (RTHS).

    Only for the paper's plants (:data:`PAPER_PLANTS`, or a bag that does not name its plant):
    a user's own plant is not the paper's actuator, and its figures are not the paper's; nor is
    a user's OpenSees model the paper's frame file.
    """
    if analysis.plant and analysis.plant not in PAPER_PLANTS:
        return []
    signal = analysis.signal
    if signal.get('source') == 'structure':
        return [] if 'opensees_model' in signal else _rths_comparison(analysis)
    if signal.get('source') != 'blwn':
        return []
    row = table4_row(signal.get('bandwidth_hz', -1))
    lines = []
    for seg in analysis.segments:
        m = seg.metrics
        if seg.compensator != 'none' or row is None or m.delay_ms is None:
            continue
        lines.append(
            f'BLWN 0-{signal["bandwidth_hz"]:g} Hz, no compensation: delay '
            f'{m.delay_ms:.1f} ms (paper, Table 4: {row["delay_ms"]} ms), fitted-line '
            f'{m.fitted_delay_ms:.1f} ms (paper: {row["fitted_delay_ms"]} ms), RMS error '
            f'{m.rmse_percent:.1f} % (paper: {row["rmse_percent"]} %)'
        )
    return lines


def markdown_report(
    analysis: RunAnalysis, *, config: str, table: str, figures: dict[str, str] | None = None
) -> str:
    """The run's report: what ran, how it ended, the segment table, the paper's figures.

    ``figures`` is ``caption -> file name``; ``None``: the figures were not drawn, and the
    report says how to draw them.
    """
    lines = [
        '# rths run report',
        '',
        f'- configuration: `{config}`',
        f'- outcome: **{analysis.outcome}**' + (f' ({analysis.fault})' if analysis.fault else ''),
        f'- steps: {analysis.steps_run} of {analysis.steps_planned} at {analysis.rate_hz:g} Hz',
        f'- bag: `{analysis.bag}`',
        '',
        '## Segments',
        '',
        '```',
        table,
        '```',
        '',
        'Delay: Eq. 17 averaged over the input band, from the H1 estimate (Welch, Hann',
        'segments of 1 s, longer for a narrow band) of the desired-to-measured response. RMS',
        'error: Eq. 18. RTHS error: Eq. 19, measured interface displacement against the',
        'reference simulation of the whole frame.',
    ]
    structure = analysis.signal
    if structure.get('source') == 'structure':
        lines += [
            '',
            '## Structure',
            '',
            f'- {"OpenSees model" if "opensees_model" in structure else "frame"}: '
            f'`{structure.get("opensees_model", structure.get("frame_file"))}`, '
            f'integrator {structure.get("integrator")}, '
            f'interface DOF `{structure.get("interface")}`',
            f'- natural frequencies of the {_structure_kind(structure)}: '
            + ', '.join(f'{f:.3f} Hz' for f in structure.get('frequencies_hz', [])),
            f'- ground motion: {structure.get("ground")}',
        ]
    if structure.get('source') == 'partitioned':
        lines += [
            '',
            '## Partitioned structure (vRTHS benchmark)',
            '',
            f'- case: `{structure.get("case_file")}`, experimental DOF '
            f'{structure.get("experimental_dof")}, specimen {structure.get("specimen")}',
            f'- ground motion: `{structure.get("ground_file")}` x {structure.get("ground_scale")}',
            "- J1-J9 (the benchmark's criteria; the measurement at tick k is the measurement of "
            'step k - 1): see the table above and `analysis.json` (`vrths_criteria`)',
        ]
    if figures is None:
        lines += [
            '',
            '## Figures',
            '',
            f'Not drawn (`rths run --no-figures`); `rths analyze {analysis.bag} --report DIR` '
            'draws them.',
        ]
    for caption, name in (figures or {}).items():
        lines += ['', f'## {caption}', '', f'![{caption}]({name})']
    comparison = paper_comparison(analysis)
    if comparison:
        lines += ['', '## Against the paper', '', *[f'- {c}' for c in comparison]]
    return '\n'.join(lines) + '\n'


def run_figures(run: RecordedRun, out_dir: Path) -> dict[str, str]:
    """Write a run's figures beside its report; ``caption -> file name``.

    Every run: the measured frequency response with the delay curve per segment (Fig. 3 from
    data) and the time histories with a zoom (Fig. 6), the switches marked. Structure mode:
    Fig. 9 (restoring force, displacement, a zoom, force against displacement with the fitted
    stiffness) of the RTHS against the reference. An OpenSees model that records responses
    against each other: those curves (a column's hysteresis).
    """
    from rths_compensator.metrics import MetricError, estimate_frequency_response, welch_segment_s
    from rths_substructure.analysis.plots import (
        response_with_delay,
        rths_time_histories,
        tracking_time_histories,
    )
    from rths_substructure.analysis.run import split_segments
    from rths_substructure.recording.recorded_run import loop_arrays

    arrays = loop_arrays(run)
    figures: dict[str, str] = {}
    if run.steps_run < 2:
        return figures
    band = (float(run.run_info['band_hz'][0]), float(run.run_info['band_hz'][1]))
    segments = split_segments(run)
    responses = {}
    for seg in segments:
        d = arrays['desired'][seg.start : seg.stop]
        m = arrays['displacement'][seg.start : seg.stop]
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(m))):
            continue
        try:
            est = estimate_frequency_response(
                d, m, rate_hz=run.rate_hz, segment_s=welch_segment_s(band, d.size / run.rate_hz)
            )
        except MetricError:
            continue
        responses[f'{seg.compensator} (steps {seg.start}-{seg.stop - 1})'] = (
            est.freqs_hz,
            est.response,
        )
    if responses:
        response_with_delay(out_dir / 'fig3_response.png', responses, band_hz=band)
        figures['Fig. 3: measured response and delay per frequency'] = 'fig3_response.png'
    tracking_time_histories(
        out_dir / 'fig6_time_histories.png',
        rate_hz=run.rate_hz,
        desired=arrays['desired'],
        measured=arrays['displacement'],
        switches=[seg.start for seg in segments[1:]],
    )
    figures['Fig. 6: desired and measured displacement'] = 'fig6_time_histories.png'
    if 'reference_displacement' in arrays:
        name = 'fig9_time_histories.png'
        rths_time_histories(
            out_dir / name,
            rate_hz=run.rate_hz,
            runs={'RTHS': (arrays['displacement'], arrays['force'])},
            reference=(arrays['reference_displacement'], arrays['reference_force']),
            title=f'RTHS at the interface DOF ({run.path})',
        )
        figures['Fig. 9: time histories at the interface DOF'] = name
    pairs = run.run_info.get('signal', {}).get('hysteresis', [])
    records = run.records_on_grid() if pairs else {}
    curves = {
        f'{y} against {x}': (records[x], records[y])
        for x, y in pairs
        if x in records and y in records
    }
    if curves:
        from rths_substructure.analysis.plots import hysteresis

        hysteresis(out_dir / 'substructure_hysteresis.png', curves=curves, title=str(run.path))
        figures['The numerical substructure: recorded responses'] = 'substructure_hysteresis.png'
    return figures


def write_report(
    run: RecordedRun,
    analysis: RunAnalysis,
    out_dir: Path,
    *,
    config: str = '',
    draw_figures: bool = True,
) -> Path:
    """Write ``report.md`` and (unless ``draw_figures`` is false) its figures into ``out_dir``.

    Returns:
        The report's path.

    """
    from rths_substructure.analysis.run import format_table

    out_dir.mkdir(parents=True, exist_ok=True)
    # a multi-actuator run's figures are the benchmark's (rths marths --graph draws them)
    figures = run_figures(run, out_dir) if draw_figures and not run.multi_axial else None
    report = out_dir / 'report.md'
    report.write_text(
        markdown_report(
            analysis, config=config or str(run.path), table=format_table(analysis), figures=figures
        ),
        encoding='utf-8',
    )
    return report
