"""The vRTHS benchmark: its transfer system, converters, sample controller, criteria, runner."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from rths_actuator_sim.models.transfer_system import UNCERTAINTY_STD, TransferSystem
from rths_actuator_sim.sensors import Converters
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.identification.model_files import read_continuous_fit, read_model
from rths_compensator.metrics import mean_delay
from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.compensator import Compensator
from rths_msgs_py.models.plants import PlantError
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.experiment.in_process import run_tracking
from rths_substructure.studies.vrths import TrialSpec, design_for, run_trial

from helpers import CONFIG, ROOT, run_rths, write_vrths_model

DATA = ROOT / 'data'
PUBLISHED_CASE_1 = (4.6, 10.4, 11.5, 36.1, 19.0, 32.3, 32.4, 14.8, 14.8)
"""The benchmark paper's Table 3, case 1: the sample controller, nominal plant, El Centro x 0.4."""


def test_the_physical_transfer_system_is_eq_22_in_frequency_response():
    plant = TransferSystem()
    closed = plant.closed_form()
    a, b, c, _d = plant.state_space()
    f = np.array([0.0, 0.5, 3.0, 20.0, 67.0, 150.0, 800.0])
    s = 2j * np.pi * f
    physical = np.array([(c[0] @ np.linalg.solve(si * np.eye(5) - a, b)) for si in s])
    np.testing.assert_allclose(physical, closed.frequency_response(f), rtol=1e-9, atol=0)
    assert abs(closed.frequency_response([0.0])[0] - 1.0075) < 1e-4  # the stated DC gain
    num, _ = plant.discretise(rate_hz=4096.0).transfer_function()
    assert np.count_nonzero(np.abs(np.roots(num)) > 1) == 2  # two zeros outside, as stated


def test_the_specimen_changes_the_plants_dynamics():
    soft = TransferSystem(ke=0.6 * 1190e3)
    f = [10.0, 40.0]
    assert np.all(
        np.abs(soft.closed_form().frequency_response(f))
        != np.abs(TransferSystem().closed_form().frequency_response(f))
    )
    sim = ActuatorSimulator(
        plant=TransferSystem().discretise(rate_hz=4096.0),
        specimen=Specimen(mass_kg=29.13, stiffness_n_per_m=1190e3),
    )
    m = None
    for _ in range(4096):  # one second of a 1 mm command: the force is the actuator's
        m = sim.step(0.001)
    assert m is not None
    # at rest, the actuator's force holds the specimen's spring: ke x
    assert m.force == pytest.approx(1190e3 * m.displacement, rel=1e-3)


def test_trials_draw_the_stated_parameters_with_a_seed():
    nominal = TransferSystem()
    assert nominal.trial(1, seed=7) == nominal
    draws = [nominal.trial(i, seed=7) for i in range(2, 202)]
    assert draws[0] == nominal.trial(2, seed=7)  # reproducible
    assert draws[0] != nominal.trial(2, seed=8)
    for name, std in UNCERTAINTY_STD.items():
        values = np.array([getattr(p, name) for p in draws])
        assert abs(values.mean() - getattr(nominal, name)) < 4 * std / math.sqrt(values.size)
        assert 0.8 * std < values.std(ddof=1) < 1.2 * std
    p = draws[0]
    assert p.ce == pytest.approx(2 * 0.0097 * math.sqrt(p.ke * p.me))  # ce follows ke
    assert set(p.drawn_parameters()) == {'a3', 'b1', 'b2', 'ke', 'ce'}
    with pytest.raises(PlantError, match='trial: must be >= 1'):
        nominal.trial(0, seed=1)


def test_converters_quantise_to_18_bits_and_saturate():
    conv = Converters()
    assert conv.convert(1e-6) == 0.0  # below half a step of 2^-18 = 3.8 um
    assert conv.convert(3e-6) == pytest.approx(2**-18)
    assert conv.convert(10.0) == pytest.approx(3.8, abs=2**-18)
    assert conv.convert(-10.0) == pytest.approx(-3.8, abs=2**-18)


def test_a_feedback_compensator_uses_the_previous_steps_measurement_never_a_later_one():
    design = build_design(CompensatorSpec.of('sample'), rate_hz=4096.0)
    assert design.has_feedback
    sim = ActuatorSimulator(
        plant=TransferSystem().discretise(rate_hz=4096.0),
        specimen=Specimen(mass_kg=29.13, stiffness_n_per_m=1190e3),
    )
    desired = 0.002 * np.sin(2 * np.pi * 2.0 * np.arange(2048) / 4096.0)
    record = run_tracking(desired, compensator=Compensator(design), actuator=sim, rate_hz=4096.0)
    replay = Compensator(design)
    measured = np.r_[0.0, record.displacement[:-1]]  # step k sees the measurement of k - 1
    expected = [replay.step(float(x), float(m)) for x, m in zip(desired, measured, strict=True)]
    np.testing.assert_allclose(record.command, expected, rtol=0, atol=1e-15)
    with pytest.raises(CompensatorError, match='no open-loop command history'):
        Compensator(design).filter(desired)


@pytest.mark.slow
def test_the_sample_controller_reproduces_the_published_table_for_case_1():
    result = run_trial(
        TrialSpec(case=1),
        design=design_for('sample', CompensatorSpec.of('sample')),
        config_dir=CONFIG,
        data_dir=DATA,
    )
    assert result.valid
    assert result.steps == result.planned_steps
    j = list(result.criteria.as_json().values())
    assert abs(j[0] - PUBLISHED_CASE_1[0]) <= 0.2  # J1 within 0.2 ms
    for ours, published in zip(j[1:], PUBLISHED_CASE_1[1:], strict=True):
        assert abs(ours - published) <= 1.0  # J2-J9 within 1 percentage point
    assert 3000 < result.peak_force_n < 8900


def test_a_run_that_reaches_the_force_capacity_is_invalid_and_keeps_its_data():
    bad = CompensatorDesign(type='gain', rate_hz=4096.0, num=np.array([40.0]), den=np.array([1.0]))
    result = run_trial(
        TrialSpec(case=1, compensator='gain'),
        design=bad,
        config_dir=CONFIG,
        data_dir=DATA,
        keep_series=True,
    )
    assert not result.valid
    assert 'force' in result.outcome
    assert 'capacity 8900' in result.outcome
    assert 0 < result.steps < result.planned_steps
    assert result.series['measured'].size == result.steps  # every sample up to the trip
    assert result.row()['valid'] is False


@pytest.mark.slow
def test_rths_vrths_writes_its_tables_and_figures(tmp_path, saved_figures):
    out = tmp_path / 'bench'
    done = run_rths(
        'vrths',
        '--case',
        '2',
        '--trials',
        '2',
        '--workers',
        '1',
        '--duration',
        '10',  # the motion's first 10 s: every criterion, both trials valid
        '--config-dir',
        CONFIG,
        '--data-dir',
        DATA,
        '--out',
        out,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / 'benchmark.csv').open()))
    assert [r['trial'] for r in rows] == ['1', '2']
    assert rows[0]['ke'] == '1190000.0'
    assert rows[1]['ke'] != rows[0]['ke']  # the perturbed trial's drawn stiffness is recorded
    assert {f'j{i}_pct' for i in range(2, 10)} | {'j1_ms', 'peak_force_n', 'valid'} <= set(rows[0])
    assert '| sample | 2 | elcentro | 2 | 2 |' in (out / 'benchmark.md').read_text()
    # the J bars are each criterion's mean over the two trials; the time histories the whole
    # 10 s of floor 1 (mm), and the zoom the window around the reference's peak
    bars = {ax.title: ax.bars for ax in saved_figures['criteria_bars.png']}
    for key in ('j1_ms', *(f'j{i}_pct' for i in range(2, 10))):
        assert bars[key] == pytest.approx([np.mean([float(r[key]) for r in rows])], rel=1e-9)
    full, zoom = saved_figures['time_histories_floor1.png']
    assert set(full.lines) == {'reference x_r1', 'target y1', 'measured x_m'}
    assert {y.size for _, y in full.lines.values()} == {10 * 4096}
    reference = full.lines['reference x_r1'][1]
    assert np.max(np.abs(zoom.lines['reference x_r1'][1])) == np.max(np.abs(reference)) > 0
    refused = run_rths('vrths', '--compensator', 'pid', '--out', out)
    assert refused.returncode == 2
    assert "unknown compensator type 'pid'" in refused.stderr


def test_the_benchmark_refuses_a_design_for_another_rate(tmp_path: Path):
    design = build_design(CompensatorSpec.of('sample'), rate_hz=1024.0)
    with pytest.raises(ValueError, match='designed for 1024 Hz'):
        run_trial(TrialSpec(case=1), design=design, config_dir=CONFIG, data_dir=DATA)


def test_model_ff_on_the_identified_fit_cancels_its_poles_alpha_times_out(tmp_path: Path):
    """``plant_model: identified``: the 3-pole fit of the model file, moved alpha times out
    (Tustin), checked on the identified ARX model; a model file without the fit is refused."""
    model = write_vrths_model(tmp_path / 'model.yaml')
    spec = CompensatorSpec.of(
        'model_ff', plant_model='identified', model_file=str(model), alpha=5.0
    )
    design = build_design(spec, rate_hz=4096.0)
    fit = read_continuous_fit(model)
    prewarp = 2 * 4096.0
    expected = (prewarp + 5.0 * np.asarray(fit.poles)) / (prewarp - 5.0 * np.asarray(fit.poles))
    np.testing.assert_allclose(
        np.sort_complex(np.roots(design.den)), np.sort_complex(expected), rtol=1e-9
    )
    assert abs(design.frequency_response([0.0])[0] - 1) < 1e-9  # unit DC gain
    f = np.arange(0.0, 31.0)
    plant_delay_ms = 1e3 * mean_delay(f, read_model(model).frequency_response(f), (0.0, 10.0))
    assert plant_delay_ms > 20.0  # the benchmark's transfer system lags by 22 ms
    assert design.report['predicted_delay_ms_0_10hz'] < plant_delay_ms / 3
    bare = tmp_path / 'bare.yaml'
    text = model.read_text().split('  continuous_fits:')[0]
    bare.write_text(text)
    with pytest.raises(CompensatorError, match=r'identified\.continuous_fits\.3_poles: missing'):
        build_design(
            CompensatorSpec.of('model_ff', plant_model='identified', model_file=str(bare)),
            rate_hz=4096.0,
        )
    with pytest.raises(CompensatorError, match='model_file: plant_model identified needs'):
        build_design(CompensatorSpec.of('model_ff', plant_model='identified'), rate_hz=4096.0)


@pytest.mark.slow
def test_the_adaptive_fir_takes_up_a_drawn_plant_the_fixed_one_misses(tmp_path: Path):
    """Case 1, trial 15 (the fixed FIR's worst of 20), the first 12 s: the FIR redesigned every
    2 s on the loop's data (as the compensator node runs it) lowers the delay and the floor-1
    error J4 that the same FIR left fixed gives (17.1 -> 13.3 % measured); on the nominal
    trial it stays the fixed one (no redesign explains the data better)."""
    model = write_vrths_model(tmp_path / 'model.yaml')
    fir = {'scheme': 'ls', 'n_taps': 200, 'fc_hz': 32.0, 'epsilon': 0.01, 'model_file': str(model)}
    fixed = build_design(CompensatorSpec.of('fir', **fir), rate_hz=4096.0)
    adaptive = build_design(CompensatorSpec.of('fir', **fir, adapt_interval_s=2.0), rate_hz=4096.0)
    common = {'config_dir': CONFIG, 'data_dir': DATA}
    drawn = TrialSpec(case=1, trial=15, duration_s=12.0)
    before = run_trial(drawn, design=fixed, **common).criteria
    after = run_trial(drawn, design=adaptive, **common).criteria
    assert after.j4_pct < 0.85 * before.j4_pct
    assert after.j1_ms < before.j1_ms
    nominal = TrialSpec(case=1, duration_s=12.0)
    same = run_trial(nominal, design=fixed, **common).criteria
    assert run_trial(nominal, design=adaptive, **common).criteria.j4_pct == pytest.approx(
        same.j4_pct, rel=1e-9
    )


@pytest.mark.slow
def test_the_campaign_runs_the_eight_compensators_on_an_identified_model(tmp_path: Path):
    """``--all --model``: the sample controller, two FIRs, the adaptive FIR, NPZ-Ignore, ZPETC,
    ZMETC, model-based feedforward, all valid; the FIRs' delay and tracking error below the
    sample controller's."""
    model = write_vrths_model(tmp_path / 'model.yaml')
    out = tmp_path / 'all'
    done = run_rths(
        'vrths', '--all', '--model', model, '--case', '1', '--trials', '1', '--workers', '1',
        '--duration', '8', '--config-dir', CONFIG, '--data-dir', DATA, '--out', out,
        timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    rows = {r['compensator']: r for r in csv.DictReader((out / 'benchmark.csv').open())}
    assert list(rows) == [
        'sample', 'fir_ls_n200_fc32', 'fir_ls_n200_fc64', 'fir_ls_n200_fc32_adaptive',
        'npz_ignore', 'zpetc', 'zmetc', 'model_ff',
    ]  # fmt: skip
    assert all(r['valid'] == 'True' for r in rows.values())
    for fir in ('fir_ls_n200_fc32', 'fir_ls_n200_fc64', 'fir_ls_n200_fc32_adaptive'):
        assert float(rows[fir]['j1_ms']) < float(rows['sample']['j1_ms']) - 2.0
        assert float(rows[fir]['j2_pct']) < float(rows['sample']['j2_pct']) / 2
    refused = run_rths('vrths', '--all', '--compensator', 'sample', '--out', out)
    assert refused.returncode == 2
    assert '--all runs its own compensators' in refused.stderr
