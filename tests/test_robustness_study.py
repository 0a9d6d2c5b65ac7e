"""``rths study robustness`` (issue 15): every compensator on specimens that change."""

from __future__ import annotations

import numpy as np
import pytest

from rths_substructure.studies.robustness import (
    CASES,
    RobustnessError,
    run_study,
    write_figures,
    write_tables,
)

from helpers import CONFIG, run_rths

JUDGED = ('x0.75', 'x1', 'x1.5')


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    """The benchmark bed with the FIR, the robust FIR and the lab's baselines (16 s tests)."""
    work = tmp_path_factory.mktemp('robustness')
    rows, design_s = run_study(
        CONFIG,
        work / 'work',
        bed_names=('benchmark',),
        only={'fir', 'fir-robust', 'ats', 'extrapolation', 'amb'},
        duration_s=16.0,
    )  # in this process: the suite's workers keep the cores busy, a pool would only add its start
    paper, paper_s = run_study(
        CONFIG, work / 'work', bed_names=('paper',), only={'fir'}, duration_s=16.0
    )
    return rows + paper, design_s | paper_s, work


def table(rows, bed: str) -> dict[tuple[str, str], object]:
    return {(r.compensator, r.case): r for r in rows if r.bed == bed}


@pytest.mark.slow
def test_every_compensator_runs_every_case(study):
    rows, design_s, _ = study
    bench = table(rows, 'benchmark')
    for comp in ('fir', 'fir-robust', 'ats', 'extrapolation', 'amb'):
        for case in CASES:
            row = bench[comp, case.label]
            assert row.note == ''  # no trip, every metric estimated
            assert row.rmse_percent is not None
            assert row.command_noise_ratio is not None
            assert row.judged_s == (5.0 if case.stepped else 16.0)
    assert 'paper/fir-robust' not in design_s  # no member plants where the plant never changes
    assert design_s['benchmark/fir-robust'] > design_s['benchmark/fir']


@pytest.mark.slow
def test_the_robust_fir_lowers_the_worst_case_over_075_to_15(study):
    """Issue 15: at most 0.8 times the nominal design's worst case over 0.75-1.5 times."""
    bench = table(study[0], 'benchmark')
    worst = {c: max(bench[c, k].rmse_percent for k in JUDGED) for c in ('fir', 'fir-robust')}
    assert worst['fir-robust'] <= 0.8 * worst['fir']
    assert 9.0 < worst['fir'] < 11.0  # the nominal FIR at 1.5 times: 9.8 %
    assert bench['fir', 'x1'].rmse_percent < 1.5  # on its own plant: 1 %
    assert bench['fir', 'x0.5'].delay_ms < -0.8 < 1.8 < bench['fir', 'x2'].delay_ms


@pytest.mark.slow
def test_on_the_paper_bed_the_specimen_changes_nothing_the_compensator_sees(study):
    paper = table(study[0], 'paper')
    values = [paper['fir', c.label].rmse_percent for c in CASES if not c.stepped]
    assert max(values) - min(values) < 0.05 * min(values)


@pytest.mark.slow
def test_tables_and_figures(study, saved_figures):
    rows, _, work = study
    md = write_tables(rows, work)
    text = md.read_text()
    assert '## benchmark: RMS error % / delay ms' in text
    assert '| fir-robust |' in text
    assert (work / 'robustness.csv').read_text().count('\n') == len(rows) + 1
    (step,) = [
        r for r in rows if r.bed == 'benchmark' and r.compensator == 'fir' and r.case[0] == 's'
    ]
    assert len(step.error_trace) == 16 * 4
    before, after = np.mean(step.error_trace[20:36]), np.mean(step.error_trace[44:])
    assert after > 3 * before  # the fixed FIR's error grows when the specimen softens
    figures = write_figures(rows, work)
    assert [f.name for f in figures] == [
        'robustness_benchmark.png',
        'robustness_benchmark_step.png',
        'robustness_paper.png',
        'robustness_paper_step.png',
    ]
    # each compensator's RMS error and delay against the stiffness factor; the step's trace
    rms, delay = saved_figures['robustness_benchmark.png']
    for comp in ('fir', 'fir-robust'):
        steady = [r for r in rows if (r.bed, r.compensator) == ('benchmark', comp)]
        steady = [r for r in steady if not r.case.startswith('step')]
        x, y = rms.lines[comp]
        assert list(x) == [float(r.case[1:]) for r in steady] == [0.5, 0.75, 1.0, 1.5, 2.0]
        assert list(y) == [r.rmse_percent for r in steady]
        assert list(delay.lines[comp][1]) == [r.delay_ms for r in steady]
    (trace,) = saved_figures['robustness_benchmark_step.png']
    assert list(trace.lines['fir'][1]) == list(step.error_trace)


def test_bad_requests_are_named(tmp_path):
    with pytest.raises(RobustnessError, match="--beds: unknown test bed 'lab'"):
        run_study(CONFIG, tmp_path, bed_names=('lab',))
    with pytest.raises(RobustnessError, match="--only: unknown compensator 'fir-x'"):
        run_study(CONFIG, tmp_path, bed_names=('paper',), only={'fir-x'})
    with pytest.raises(RobustnessError, match='--duration: must exceed 15 s'):
        run_study(CONFIG, tmp_path, bed_names=('paper',), duration_s=12.0)
    proc = run_rths('study', 'robustness', '--beds', 'lab', '--out', tmp_path / 'o')
    assert proc.returncode == 2
    assert "--beds: unknown test bed 'lab'" in proc.stderr


def test_every_design_of_the_paper_bed_is_within_its_gain_limit():
    """The whole default study designs on the paper's bed: no design above the bed's guard
    (ZMETC's inverse of the identified model, the largest, reaches 1.01e5; the FIR 6.0e4)."""
    from rths_compensator.design.compensator_design import peak_gain
    from rths_substructure.studies.robustness import beds, design_all

    bed = beds(CONFIG)['paper']
    designed = {label: design for _, label, design, _ in design_all([bed])}
    assert set(designed) == {
        'none', 'fir', 'fir-bounded', 'fir-adaptive', 'npz_ignore', 'zpetc', 'zmetc',
        'model_ff', 'ats', 'extrapolation', 'amb',
    }  # fmt: skip
    peaks = {label: peak_gain(design)[0] for label, design in designed.items()}
    assert max(peaks, key=peaks.__getitem__) == 'zmetc'
    assert 1e5 < peaks['zmetc'] < bed.gain_limit
