"""One FIR for a set of plants (issue 15): the benchmark's plant with its specimen stiffness.

The benchmark's transfer system (its dynamics change with the specimen) at 0.75, 1 and 1.5
times the nominal stiffness: the robust design's worst-case RMS error over 0-20 Hz across
0.75-1.5 times is at most 0.8 times the nominal design's.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml

from rths_actuator_sim.models.transfer_system import TransferSystem
from rths_compensator.design.compensator_design import read_design
from rths_compensator.design.fir_problem import DesignError, FirProblem, design_convex
from rths_compensator.design.robust_fir import RobustFirProblem, design_robust
from rths_compensator.identification.model_files import model_sampling, read_model
from rths_msgs_py.models.arx import ArxModel

from helpers import CONFIG, run_rths

RATE = 1024.0
NOMINAL_KE = 1190e3
BAND = np.linspace(0.0, 20.0, 401)[1:]
JUDGED = (0.75, 0.875, 1.0, 1.25, 1.5)


def plant(factor: float):
    """The transfer system at ``factor`` times the specimen stiffness, measured at the tick."""
    return TransferSystem(ke=NOMINAL_KE * factor).discretise(rate_hz=RATE).as_sampled('tick')


@pytest.fixture(scope='module')
def nominal() -> tuple[FirProblem, ArxModel]:
    """The nominal FIR problem (LS, n = 60, fc = 32 Hz, eps = 0.01) on the exact nominal plant."""
    num, den = plant(1.0).transfer_function()
    delay = int(np.argmax(np.abs(num) > 0))
    model = ArxModel(a=den / den[0], b=num[delay:] / den[0], rate_hz=RATE, delay_steps=delay)
    b_plus, b_minus = model.split_zeros()
    problem = FirProblem(
        b_minus=np.r_[np.zeros(delay), b_minus],
        rate_hz=RATE,
        n_taps=60,
        fc_hz=32.0,
        scheme='ls',
        epsilon=0.01,
        prefix=(model.a, b_plus),
    )
    return problem, model


def rms_error_pct(h: np.ndarray, model: ArxModel, factor: float) -> float:
    """RMS of ``|T G - 1|`` over 0-20 Hz on the plant at ``factor`` (Eq. 18 under BLWN)."""
    zinv = np.exp(-2j * np.pi * BAND / RATE)
    b_plus, _ = model.split_zeros()
    prefix = np.polyval(model.a[::-1], zinv) / np.polyval(b_plus[::-1], zinv)
    error = plant(factor).frequency_response(BAND) * prefix * np.polyval(h[::-1], zinv) - 1
    return float(100 * np.sqrt(np.mean(np.abs(error) ** 2)))


@pytest.mark.slow
def test_the_robust_fir_lowers_the_worst_case_across_the_stiffness_range(nominal):
    problem, model = nominal
    fixed = design_convex(problem)
    fixed_bounded = design_convex(replace(problem, max_gain=1000.0))
    f = problem.freqs_hz
    members = np.array([plant(k).frequency_response(f) for k in (0.75, 1.0, 1.5)])
    robust = design_robust(
        RobustFirProblem(nominal=replace(problem, max_gain=1000.0), responses=members)
    )
    worst = {
        name: max(rms_error_pct(h, model, k) for k in JUDGED)
        for name, h in (('fixed', fixed.h), ('bounded', fixed_bounded.h), ('robust', robust.h))
    }
    assert 9.0 < worst['fixed'] < 10.5  # the nominal design at 1.5 times the stiffness
    assert worst['robust'] <= 0.8 * worst['fixed']
    assert worst['robust'] <= 0.8 * worst['bounded']
    # every member within Eq. 12, the gain within its bound on the fine check grid
    assert robust.residuals['members_eq12_dc_error'] <= 0.01 * (1 + 1e-6)
    assert robust.residuals['compensator_peak_gain_check_grid'] <= 1000.0
    assert robust.residuals['members'] == 3.0
    # the nominal design is best at the nominal plant: robustness costs there
    assert rms_error_pct(robust.h, model, 1.0) > rms_error_pct(fixed.h, model, 1.0)


@pytest.mark.slow
def test_worst_and_mean_each_win_their_own_objective(nominal):
    problem, _ = nominal
    small = replace(problem, n_taps=40, max_gain=1000.0)
    members = np.array([plant(k).frequency_response(small.freqs_hz) for k in (0.75, 1.0, 1.5)])
    worst = design_robust(RobustFirProblem(nominal=small, responses=members, objective='worst'))
    mean = design_robust(RobustFirProblem(nominal=small, responses=members, objective='mean'))
    w, m = worst.residuals, mean.residuals
    assert w['worst_member_passband_rms_error'] <= m['worst_member_passband_rms_error'] * 1.001
    assert m['mean_member_passband_rms_error'] <= w['mean_member_passband_rms_error'] * 1.001
    assert worst.solver == 'clarabel (robust worst)'


def test_a_set_the_constraints_cannot_serve_is_refused_with_what_can(nominal):
    problem, _ = nominal
    members = np.array([plant(k).frequency_response(problem.freqs_hz) for k in (1.0, 1.0)])
    members[1] *= 0.85  # 15 % less gain: no one DC gain serves both within 0.01
    with pytest.raises(DesignError, match=r'differ by a factor 1\.176.*epsilon >= 0\.08108 can'):
        design_robust(
            RobustFirProblem(nominal=replace(problem, max_gain=1000.0), responses=members)
        )
    with pytest.raises(DesignError, match=r'^max_gain: a robust design needs a bound on \|G\|'):
        design_robust(RobustFirProblem(nominal=problem, responses=members[:1]))
    with pytest.raises(DesignError, match=r'^scheme: a robust design minimises LS or WLS'):
        RobustFirProblem(nominal=replace(problem, scheme='mm'), responses=members)
    with pytest.raises(DesignError, match=r'^robust_objective: must be one of worst, mean'):
        RobustFirProblem(nominal=problem, responses=members, objective='median')


@pytest.mark.slow
def test_rths_design_takes_member_model_files(tmp_path):
    doc = yaml.safe_load((CONFIG / 'models' / 'model2_identified.yaml').read_text())
    doc['plant']['b'] = [0.95 * v for v in doc['plant']['b']]
    softer = tmp_path / 'softer.yaml'
    softer.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'robust.yaml'
    args = ['--type', 'fir', '--model', CONFIG / 'models' / 'model2_identified.yaml', '--n', '50']
    args += ['--fc', '32', '--epsilon', '0.05', '--max-gain', '1000', '--out', out]
    result = run_rths('design', *args, '--robust-models', softer)
    assert result.returncode == 0, result.stderr
    report = yaml.safe_load(out.read_text())['report']
    rows = report['robust']['members']
    assert [r['model'] for r in rows] == [
        str(CONFIG / 'models' / 'model2_identified.yaml'),
        str(softer),
    ]
    worst = max(r['predicted_rms_error_pct_0_20hz'] for r in rows)
    assert report['robust_worst_predicted_rms_error_pct_0_20hz'] == pytest.approx(worst)
    assert rows[1]['predicted_rms_error_pct_0_20hz'] > rows[0]['predicted_rms_error_pct_0_20hz']
    refused = run_rths('design', *args, '--robust-models', tmp_path / 'missing.yaml')
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        f'error: robust_models: {tmp_path / "missing.yaml"}: no such model file'
    )


@pytest.mark.slow
def test_one_fir_for_draws_of_the_benchmark_plant(tmp_path):
    """`rths vrths --write-plants` writes the trials' exact plants; a robust FIR over
    that folder has a worst case over the draws no larger than the nominal design's."""
    plants = tmp_path / 'plants'
    wrote = run_rths(
        'vrths', '--write-plants', '--trials', '4', '--seed', '5',
        '--rate', str(RATE), '--out', plants,
    )  # fmt: skip
    assert wrote.returncode == 0, wrote.stderr
    files = sorted(plants.glob('*.yaml'))
    assert [f.name for f in files] == [f'trial_{i:03d}.yaml' for i in range(1, 5)]
    members = [read_model(f) for f in files]
    for index, model in enumerate(members, start=1):  # each the exact draw, measured at the tick
        exact = TransferSystem().trial(index, seed=5).discretise(rate_hz=RATE).as_sampled('tick')
        np.testing.assert_allclose(
            model.frequency_response(BAND), exact.frequency_response(BAND), rtol=1e-9
        )
    assert model_sampling(files[1]) == 'tick'
    assert members[1].dc_gain != pytest.approx(members[0].dc_gain, rel=1e-3)  # a draw

    common = ['--type', 'fir', '--rate', str(RATE), '--model', files[0], '--n', '60']
    common += ['--fc', '32', '--epsilon', '0.02', '--max-gain', '1000']
    designs = {}
    for name, extra in (('nominal', []), ('robust', ['--robust-models', plants])):
        out = tmp_path / f'{name}.yaml'
        made = run_rths('design', *common, *extra, '--out', out)
        assert made.returncode == 0, made.stderr
        designs[name] = read_design(out, rate_hz=RATE)
    rows = designs['robust'].report['robust']['members']
    assert [r['model'] for r in rows] == [str(f) for f in files]  # the nominal counted once

    def worst_rms_pct(design) -> float:
        g = design.frequency_response(BAND)
        return max(
            100 * float(np.sqrt(np.mean(np.abs(m.frequency_response(BAND) * g - 1) ** 2)))
            for m in members
        )

    robust, nominal = worst_rms_pct(designs['robust']), worst_rms_pct(designs['nominal'])
    assert robust == pytest.approx(
        designs['robust'].report['robust_worst_predicted_rms_error_pct_0_20hz'], rel=1e-2
    )
    assert robust < nominal


def test_a_model_with_a_transport_delay_is_compensated_for_it(tmp_path):
    """A model file's ``delay_steps`` belongs with B-* (Eq. 3): the FIR on the benchmark's
    exact plant (one step of delay) leaves about half a step of delay and 5 % RMS error over
    0-20 Hz (1.46 ms and 10.9 % when the delay was dropped), and ZPETC counts the step."""
    from rths_compensator.identification.model_files import write_model
    from rths_compensator.registry import CompensatorSpec, build_design

    model = plant(1.0).as_arx()
    assert model.delay_steps == 1
    path = tmp_path / 'plant.yaml'
    write_model(path, model, sampling='tick')
    fir = build_design(
        CompensatorSpec.of('fir', model_file=str(path), n_taps=200, fc_hz=32.0), rate_hz=RATE
    )
    t = model.frequency_response(BAND) * fir.frequency_response(BAND)
    assert 0.3 < fir.report['predicted_delay_ms_0_20hz'] < 0.7
    assert 100 * np.sqrt(np.mean(np.abs(t - 1) ** 2)) < 6.0
    zpetc = build_design(CompensatorSpec.of('zpetc', model_file=str(path)), rate_hz=RATE)
    assert zpetc.report['zpetc_delay_steps'] == 3  # two unstable zeros and the transport step
