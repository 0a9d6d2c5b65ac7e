"""The compensator study: designs, both evaluations, tables and figures (a reduced grid)."""

from __future__ import annotations

import csv

import pytest

from rths_substructure.studies.executor import LocalExecutor
from rths_substructure.studies.sweep import SweepGrid, run_sweep, specs, write_figures, write_tables


def test_the_papers_study_has_72_fir_designs_and_the_baselines(tmp_path):
    labels = [label for label, _ in specs(tmp_path / 'm.yaml', epsilon=0.05)]
    assert sum(label.startswith('fir-') for label in labels) == 72
    assert {'none', 'npz_ignore', 'zpetc', 'zmetc', 'model_ff-model2-a7'} <= set(labels)


@pytest.mark.slow
def test_reduced_sweep_evaluates_and_writes_its_outputs(identified_model2, tmp_path, saved_figures):
    grid = SweepGrid(schemes=('ls', 'wls'), taps=(50, 200), cutoffs_hz=(32.0, 64.0))
    # in this process: the suite's workers keep the cores busy, a pool would only add its start
    rows = run_sweep(
        identified_model2, grid=grid, duration_s=8.0, executor=LocalExecutor(workers=1)
    )
    by = {r.label: r for r in rows}
    none = by['none'].results
    assert 15 < none['delay_ms_exp_20hz'] < 25  # the uncompensated plant
    for scheme in grid.schemes:
        r = by[f'fir-{scheme}-n200-fc64']
        assert abs(r.results['delay_ms_num_30hz']) < 1.0
        assert abs(r.results['delay_ms_exp_30hz']) < 1.0
        assert r.results['rmse_pct_exp_30hz'] < none['rmse_pct_exp_30hz'] / 5
    zpetc = by['zpetc'].results
    q = by['zpetc'].design.report['zpetc_delay_steps']
    assert abs(zpetc['delay_ms_num_20hz'] - 1e3 * q / 1024) < 0.1  # q steps exactly
    write_tables(rows, tmp_path)
    write_figures(rows, identified_model2, tmp_path, true_plant='model2')
    table = list(csv.DictReader((tmp_path / 'sweep.csv').open()))
    assert len(table) == len(rows)
    assert (tmp_path / 'sweep.md').stat().st_size > 1000
    assert {'surface_delay_ms.png', 'surface_rmse_pct.png', 'bode_fig3.png'} <= set(saved_figures)
    # Fig. 7: a bar per compensator (the FIRs at fc = 64 Hz) of its delay and RMS error
    delay, error = saved_figures['bars_fig7.png']
    shown = [r for r in rows if r.results and (r.spec.type != 'fir' or r.spec['fc_hz'] == 64.0)]
    assert len(shown) > 3
    assert delay.bars == pytest.approx([r.results['delay_ms_exp_30hz'] for r in shown], rel=1e-12)
    assert error.bars == pytest.approx([r.results['rmse_pct_exp_30hz'] for r in shown], rel=1e-12)
