"""Compensator designs: the optimal FIR (Eqs. 6-14) and the baselines of Table 2."""

from __future__ import annotations

import csv
import functools

import numpy as np
import pytest
import yaml
from scipy.signal import lfilter

from rths_compensator.design.compensator_design import CompensatorError, read_design, write_design
from rths_compensator.design.fir_problem import (
    DesignError,
    FirProblem,
    design_convex,
    design_slsqp,
)
from rths_compensator.identification.model_files import read_model
from rths_compensator.metrics import mean_delay
from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.compensator import Compensator

from helpers import ROOT, run_rths

RATE = 1024.0
EQ16_B_MINUS = np.array([-5.508e-5, 9.164e-5])  # the paper's B-* (zero at z = 1.664)


@pytest.mark.parametrize('scheme', ['ls', 'wls', 'mm'])
@pytest.mark.slow
def test_eq16_designs_meet_their_constraints_and_beat_slsqp(scheme):
    problem = FirProblem(
        b_minus=EQ16_B_MINUS, rate_hz=RATE, n_taps=50, fc_hz=32.0, scheme=scheme, epsilon=0.05
    )
    convex = design_convex(problem)
    assert convex.status == 'optimal'
    res = convex.residuals
    assert res['max_passband_error'] <= 0.05 * (1 + 1e-6)
    assert res['eq12_dc_error'] <= 0.05
    assert res['eq14_passband_phase'] / np.sqrt(problem.passband.sum()) < np.arcsin(0.05)
    t_com = problem.matrix() @ (convex.h * problem.scale)
    assert np.max(np.abs(t_com[problem.passband] - 1)) <= 0.05 * (1 + 1e-6)  # independent check
    local = design_slsqp(problem, formulation='pointwise')  # the same problem, same start
    local_feasible = local.residuals['max_passband_error'] <= 0.05 * (1 + 1e-6)
    if local_feasible:
        assert convex.objective <= local.objective * (1 + 1e-4)
    literal = design_slsqp(problem, formulation='literal')
    assert literal.solve_time_s > 0
    assert set(literal.residuals) >= {'eq12_dc_error', 'eq13_passband_magnitude'}


def _eq16_delay_ms(n_taps: int, fc_hz: float) -> tuple[float, float]:
    """Delay over 0-20 Hz of the Eq. 16 LS optimum and its largest passband |T_com - 1|."""
    problem = FirProblem(
        b_minus=EQ16_B_MINUS, rate_hz=RATE, n_taps=n_taps, fc_hz=fc_hz, scheme='ls', epsilon=0.05
    )
    solution = design_convex(problem)
    f = np.linspace(0.0, 20.0, 201)
    zinv = np.exp(-2j * np.pi * f / RATE)
    t_com = np.polyval(EQ16_B_MINUS[::-1], zinv) * np.polyval(solution.h[::-1], zinv)
    return 1e3 * mean_delay(f, t_com, (0.0, 20.0)), solution.residuals['max_passband_error']


def test_eq16_optimum_sits_on_the_tolerance_so_the_papers_trends_do_not_appear():
    """At the global optimum the passband error is eps at the band's points, whatever n and fc.

    The paper (Figs. 4-5) has the delay fall as n grows and as fc falls. On its own Eq. 16
    numerator the optimum does the opposite (README, The study): the least-squares objective
    is dominated by the stopband, so the passband sits on the tolerance and its phase error,
    which is the delay, is set by eps and fc, not reduced by more taps.
    """
    d25, e25 = _eq16_delay_ms(25, 64.0)
    d300, e300 = _eq16_delay_ms(300, 64.0)
    assert e25 == pytest.approx(0.05, rel=1e-3)
    assert e300 == pytest.approx(0.05, rel=1e-3)
    assert d300 > d25 + 0.02  # 0.410 against 0.368 ms: more taps, slightly more delay
    d32, _ = _eq16_delay_ms(50, 32.0)
    d128, _ = _eq16_delay_ms(50, 128.0)
    assert d32 > d128 + 0.1  # 0.533 against 0.326 ms: a lower fc, more delay
    assert 0.3 < d25 < 0.6
    assert 0.3 < d300 < 0.6


def test_too_few_taps_is_refused_as_infeasible():
    problem = FirProblem(
        b_minus=EQ16_B_MINUS, rate_hz=RATE, n_taps=3, fc_hz=128.0, scheme='ls', epsilon=0.001
    )
    with pytest.raises(DesignError, match='infeasible|no accurate optimum'):
        design_convex(problem)


def test_stopband_bound_is_kept():
    free = design_convex(
        FirProblem(
            b_minus=EQ16_B_MINUS, rate_hz=RATE, n_taps=100, fc_hz=64.0, scheme='ls', epsilon=0.05
        )
    )
    bound = 0.6 * free.residuals['stopband_peak_gain']
    bounded = design_convex(
        FirProblem(
            b_minus=EQ16_B_MINUS,
            rate_hz=RATE,
            n_taps=100,
            fc_hz=64.0,
            scheme='ls',
            epsilon=0.05,
            stopband_bound=bound,
        )
    )
    assert bounded.residuals['stopband_peak_gain'] <= bound * (1 + 1e-6)
    assert bounded.objective >= free.objective  # the bound costs objective


def fir(model, n, fc, scheme='ls'):
    return build_design(
        CompensatorSpec.of(
            'fir', model_file=str(model), scheme=scheme, n_taps=n, fc_hz=fc, epsilon=0.05
        ),
        rate_hz=RATE,
    )


def compensated_delay_ms(model_file, design, bw=30.0):
    model = read_model(model_file)
    f = np.arange(0.0, bw + 1)
    t_g = model.frequency_response(f) * design.frequency_response(f)
    return 1e3 * mean_delay(f, t_g, (0.0, bw))


def test_ls_fir_on_identified_model2_removes_the_delay(identified_model2):
    design = fir(identified_model2, 200, 64.0)
    delay = compensated_delay_ms(identified_model2, design)
    assert abs(delay) < 1.0  # the paper: 0.342 ms
    assert design.report['predicted_delay_ms_0_30hz'] == pytest.approx(delay, abs=1e-9)
    assert design.report['noise_gain'] > 1.0
    assert design.report['optimisation']['max_passband_error'] <= 0.05 * (1 + 1e-6)


def test_every_ls_design_brings_the_delay_under_a_step(identified_model2):
    """The pointwise tolerance bounds the passband phase, so every feasible design is < 1 ms."""
    for n in (50, 200):
        for fc in (32.0, 64.0):
            design = fir(identified_model2, n, fc)
            delay = compensated_delay_ms(identified_model2, design, bw=20.0)
            assert abs(delay) < 1.0
            # |arg T| <= asin(eps) at every passband point bounds the delay of Eq. 17
            assert design.report['optimisation']['max_passband_error'] <= 0.05 * (1 + 1e-6)


def test_predicted_rms_error_is_what_a_blwn_test_on_the_model_measures(identified_model2):
    """The report's Eq. 18 prediction against the model driven by a 20 s BLWN, 0-20 Hz."""
    from rths_compensator.metrics import relative_rms_error
    from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

    model = read_model(identified_model2)
    desired = BandLimitedWhiteNoise(
        bandwidth_hz=20.0, peak_m=0.00508, duration_s=20.0, seed=3
    ).generate(RATE)
    npz_ignore = build_design(
        CompensatorSpec.of('npz_ignore', model_file=str(identified_model2)), rate_hz=RATE
    )
    predicted = {}
    for design in (fir(identified_model2, 200, 64.0), npz_ignore):
        measured = lfilter(model.b, model.a, lfilter(design.num, design.den, desired))
        simulated = relative_rms_error(measured, desired)
        predicted[design.type] = design.report['predicted_rms_error_pct_0_20hz']
        assert predicted[design.type] == pytest.approx(simulated, rel=0.03)  # 4.98, 48.0 %
    assert predicted['fir'] < 5.5  # the passband bound: |T G - 1| <= 0.05
    assert predicted['npz_ignore'] > 10.0  # NPZ-Ignore: tens of %


@pytest.mark.parametrize(
    ('kind', 'extra'),
    [
        ('npz_ignore', []),
        ('zpetc', []),
        ('zmetc', []),
        ('model_ff', ['--plant-model', 'model2', '--alpha', '3', '--discretisation', 'matched']),
        ('none', []),
    ],
)
def test_rths_design_writes_every_type(identified_model2, tmp_path, kind, extra):
    out = tmp_path / f'{kind}.yaml'
    model = [] if kind in ('model_ff', 'none') else ['--model', str(identified_model2)]
    proc = run_rths('design', '--type', kind, *model, *extra, '--out', out)
    assert proc.returncode == 0, proc.stderr
    design = read_design(out, rate_hz=RATE)
    assert design.type == kind
    doc = yaml.safe_load(out.read_text())
    assert doc['rate_hz'] == RATE
    assert len(doc['num']) >= 1
    assert len(doc['den']) >= 1
    if kind != 'none':
        assert abs(design.report['predicted_delay_ms_0_30hz']) < 15.0  # from about 20 ms
        assert 'predicted_rms_error_pct_0_30hz' in design.report
    if kind == 'model_ff':
        assert design.parameters['plant_model'] == 'model2'
        assert design.parameters['discretisation'] == 'matched'


def test_rths_design_cross_check_reports_slsqp_beside_the_convex_optimum(
    identified_model2, tmp_path
):
    out = tmp_path / 'fir.yaml'
    proc = run_rths(
        'design', '--model', identified_model2, '--type', 'fir', '--scheme', 'ls',
        '--n', '50', '--fc', '32', '--cross-check', '--out', out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert 'slsqp (literal)' in proc.stdout
    report = yaml.safe_load(out.read_text())['report']
    convex = report['optimisation']
    cross = report['cross_check']
    assert set(cross) == {'literal', 'pointwise'}
    for form, local in cross.items():
        for key in ('objective', 'solve_time_s', 'eq12_dc_error', 'eq13_passband_magnitude'):
            assert np.isfinite(local[key]), (form, key)
    pointwise = cross['pointwise']
    if pointwise['max_passband_error'] <= 0.05 * (1 + 1e-6):  # a feasible local solution
        assert convex['objective'] <= pointwise['objective'] * (1 + 1e-4)


def test_baselines_have_their_defining_property(identified_model2):
    model = read_model(identified_model2)
    f = np.linspace(0.0, RATE / 2, 513)
    _b_plus, b_minus = model.split_zeros()
    q = b_minus.size - 1
    zmetc = build_design(
        CompensatorSpec.of('zmetc', model_file=str(identified_model2)), rate_hz=RATE
    )
    t_z = model.frequency_response(f) * zmetc.frequency_response(f)
    np.testing.assert_allclose(np.abs(t_z), 1.0, rtol=1e-6)  # unit magnitude everywhere
    zpetc = build_design(
        CompensatorSpec.of('zpetc', model_file=str(identified_model2)), rate_hz=RATE
    )
    t_p = model.frequency_response(f[1:256]) * zpetc.frequency_response(f[1:256])
    phase = np.unwrap(np.angle(t_p))
    w = 2 * np.pi * f[1:256] / RATE
    np.testing.assert_allclose(phase, -q * w, atol=1e-6)  # linear phase: q steps
    assert zpetc.report['zpetc_delay_steps'] == q
    npz = build_design(
        CompensatorSpec.of('npz_ignore', model_file=str(identified_model2)), rate_hz=RATE
    )
    dc = model.frequency_response([0.0])[0] * npz.frequency_response([0.0])[0]
    assert dc == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize('method', ['zoh', 'tustin', 'matched'])
def test_model_based_feedforward(method):
    design = build_design(
        CompensatorSpec.of('model_ff', alpha=5.0, plant_model='model1', discretisation=method),
        rate_hz=RATE,
    )
    assert design.frequency_response([0.0])[0] == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.abs(np.roots(design.den)) < 1)
    if method != 'zoh':  # tustin and matched keep the continuous response at low frequency
        assert design.report['predicted_delay_ms_0_20hz'] < 6.0
    with pytest.raises(CompensatorError, match=r'alpha, loop_rate_hz: .*alpha 60 times'):
        build_design(CompensatorSpec.of('model_ff', alpha=60.0), rate_hz=RATE)
    # a loop rate too low for a sound alpha: both named, and what to change
    with pytest.raises(CompensatorError, match=r'at a loop rate of 20 Hz .*raise the loop rate'):
        build_design(CompensatorSpec.of('model_ff', alpha=1.5), rate_hz=20.0)


def test_design_file_round_trip_runs_as_lfilter(identified_model2, tmp_path):
    design = build_design(
        CompensatorSpec.of('npz_ignore', model_file=str(identified_model2)), rate_hz=RATE
    )
    path = tmp_path / 'comp.yaml'
    write_design(path, design)
    back = read_design(path, rate_hz=RATE)
    np.testing.assert_array_equal(back.num, design.num)
    x = np.random.default_rng(0).standard_normal(3000) * 1e-3
    comp = Compensator(back)
    stepwise = np.array([comp.step(float(v)) for v in x])
    ref = lfilter(back.num, back.den, x)
    np.testing.assert_allclose(stepwise, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    with pytest.raises(CompensatorError, match='rate_hz: designed for 1024 Hz'):
        read_design(path, rate_hz=2048.0)


def test_unstable_or_missing_designs_are_refused(tmp_path):
    with pytest.raises(CompensatorError, match='model_file: fir is designed from an identified'):
        CompensatorSpec.of('fir')
    with pytest.raises(CompensatorError, match='no such model file'):
        build_design(CompensatorSpec.of('fir', model_file=str(tmp_path / 'x.yaml')), rate_hz=RATE)
    path = tmp_path / 'bad.yaml'
    path.write_text('type: fir\nrate_hz: 1024\nnum: [1.0]\nden: [1.0, -1.5]\n')
    with pytest.raises(CompensatorError, match='unstable compensator'):
        read_design(path, rate_hz=RATE)


def test_a_hand_written_design_of_an_unknown_type_is_refused_where_the_types_are_known(tmp_path):
    """The ``file`` type knows the registry's types; a file rths wrote (a report) runs anyway."""
    hand = tmp_path / 'hand.yaml'
    hand.write_text('type: fri\nrate_hz: 1024\nnum: [0.5, 0.5]\nden: [1.0]\n')
    spec = CompensatorSpec.of('file', design_file=str(hand))
    with pytest.raises(CompensatorError, match=r"type: 'fri' is not a compensator type \(known: "):
        build_design(spec, rate_hz=RATE)
    np.testing.assert_array_equal(read_design(hand, rate_hz=RATE).num, [0.5, 0.5])  # no types
    written = tmp_path / 'written.yaml'
    written.write_text(hand.read_text() + 'report: {made_by: a plugin not installed here}\n')
    design = build_design(CompensatorSpec.of('file', design_file=str(written)), rate_hz=RATE)
    assert design.type == 'fri'
    np.testing.assert_array_equal(design.num, [0.5, 0.5])


MODEL2_FILE = ROOT / 'config' / 'models' / 'model2_identified.yaml'


@functools.cache
def bounded_fir(max_gain: float):
    """The FIR on the identified Model #2 under a gain bound (each bound designed once)."""
    return build_design(
        CompensatorSpec.of(
            'fir',
            model_file=str(MODEL2_FILE),
            n_taps=200,
            fc_hz=32.0,
            epsilon=0.005,
            max_gain=max_gain,
        ),
        rate_hz=RATE,
    )


def test_max_gain_bounds_the_compensator_everywhere_and_relaxes_the_tolerance():
    """``max_gain 100`` on the identified Model #2 (n = 200, fc = 32 Hz, eps = 0.005): |G| at
    most 100 on a grid 20 times the design's, the tolerance relaxed to what the bound allows
    and reported; the unbounded design's peak gain is 7.6e4."""
    free = bounded_fir(0.0)
    assert free.report['compensator_peak_gain'] > 3e4
    bounded = bounded_fir(100.0)
    grid = np.linspace(0.0, RATE / 2, 20_001)
    assert np.max(np.abs(bounded.frequency_response(grid))) <= 100.0 * (1 + 1e-6)
    optimisation = bounded.report['optimisation']
    assert optimisation['epsilon_requested'] == 0.005
    reached = optimisation['epsilon_reached']
    assert 0.15 < reached < 0.25  # |G| <= 100 leaves a best passband error near 0.2
    model = read_model(MODEL2_FILE)
    f = np.linspace(0.0, RATE / 2, 1024)  # the design grid's passband
    f = f[f <= 32.0]
    t_g = model.frequency_response(f) * bounded.frequency_response(f)
    assert np.max(np.abs(t_g - 1)) <= reached * (1 + 1e-3)  # the passband within it
    assert np.max(np.abs(t_g - 1)) > 0.9 * reached  # and no better: the bound binds
    assert 'leaves a best passband error' in optimisation['epsilon_note']


def test_an_inactive_gain_bound_changes_nothing_and_an_impossible_one_is_refused():
    free = bounded_fir(0.0)
    loose = bounded_fir(1e6)  # above the unbounded design's 7.6e4
    assert 'epsilon_reached' not in loose.report['optimisation']
    np.testing.assert_allclose(loose.num, free.num, rtol=1e-4, atol=1e-6 * np.abs(free.num).max())
    with pytest.raises(
        CompensatorError, match=r'max_gain >= [0-9.]+ meets 0.5; the unbounded'
    ) as err:
        bounded_fir(0.5)
    smallest = float(str(err.value).split('max_gain >= ')[1].split()[0])
    assert 1.0 < smallest < 100.0  # a bound that can be met (below the 100 of the test above)


@pytest.mark.slow
def test_rths_design_pareto_prices_the_gain_bound(tmp_path, saved_figures):
    """``--pareto`` on Model #2 (n = 100, fc = 32 Hz): the unbounded design, a bound of 100
    (kept, less noise gain, more tolerance and RMS error) and an impossible bound of 0.5
    (refused, with its reason, in its row); the CSV and the plot are written."""
    out = tmp_path / 'pareto'
    done = run_rths(
        'design', '--type', 'fir', '--model', MODEL2_FILE, '--n', '100', '--fc', '32',
        '--epsilon', '0.005', '--pareto', '--bounds', '100,0.5', '--out', out, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    free, bounded, impossible = csv.DictReader((out / 'pareto.csv').open())
    assert float(free['max_gain']) == 0.0
    assert float(free['peak_gain']) > 3e4
    assert float(bounded['peak_gain']) <= 100 * (1 + 1e-3)
    assert float(bounded['noise_gain']) < float(free['noise_gain']) / 1000
    assert float(free['epsilon_reached']) == 0.005 < float(bounded['epsilon_reached'])
    assert float(free['rms_error_pct']) < float(bounded['rms_error_pct'])
    assert float(free['delay_ms']) < float(bounded['delay_ms'])
    assert 'max_gain >=' in impossible['refused']
    assert not impossible['peak_gain']
    # the plot: delay and RMS error against peak and noise gain, the refused bound left out
    (by_peak, by_noise, error_by_peak, _) = saved_figures['pareto.png']
    made = (free, bounded)
    for ax, gain, metric in (
        (by_peak, 'peak_gain', 'delay_ms'),
        (by_noise, 'noise_gain', 'delay_ms'),
        (error_by_peak, 'peak_gain', 'rms_error_pct'),
    ):
        ((x, y),) = ax.lines.values()
        np.testing.assert_allclose(x, [float(r[gain]) for r in made], rtol=1e-9)
        np.testing.assert_allclose(y, [float(r[metric]) for r in made], rtol=1e-9)
