"""The compensator study: designs, both evaluations, tables and figures (a reduced grid)."""

from __future__ import annotations

import csv

import pytest

from rths_substructure.studies.sweep import SweepGrid, run_sweep, specs, write_figures, write_tables


def test_the_papers_study_has_72_fir_designs_and_the_baselines(tmp_path):
    labels = [label for label, _ in specs(tmp_path / 'm.yaml', epsilon=0.05)]
    assert sum(label.startswith('fir-') for label in labels) == 72
    assert {'none', 'npz_ignore', 'zpetc', 'zmetc', 'model_ff-model2-a7'} <= set(labels)


@pytest.mark.slow
def test_reduced_sweep_evaluates_and_writes_its_outputs(identified_model2, tmp_path):
    grid = SweepGrid(schemes=('ls', 'wls'), taps=(50, 200), cutoffs_hz=(32.0, 64.0))
    rows = run_sweep(identified_model2, grid=grid, duration_s=8.0)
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
    for name in (
        'surface_delay_ms.png',
        'surface_rmse_pct.png',
        'bode_fig3.png',
        'bars_fig7.png',
        'sweep.md',
    ):
        assert (tmp_path / name).stat().st_size > 1000
