"""RoDeAC (issue 33): the maRTHS lab baseline, its RLS law, its calibration, its runs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from rths_compensator.compensators.rodeac import (
    RodeacAdaptation,
    butterworth,
    calibrate,
)
from rths_compensator.design.compensator_design import CompensatorError
from rths_compensator.registry import CompensatorSpec, build_design, type_names
from rths_compensator.runtime.compensator import Compensator
from rths_substructure.studies.marths import MarthsError, MarthsTrial, run_marths_trial
from rths_substructure.studies.marths_rodeac import (
    benchmark_rodeac,
    calibrate_rodeac,
)

from helpers import CONFIG, run_rths

DATA = CONFIG.parent / 'data'
B_1024 = (1.213433306582e-05, 4.853733226328e-05, 7.280599839492e-05, 4.853733226328e-05,
          1.213433306582e-05)  # fmt: skip
A_1024 = (1.0, -3.67941825429, 5.088644606369, -3.134517189896, 0.725484987147)
"""The benchmark's noise filter at 1024 Hz as its facts sheet prints it (5.2)."""


def test_the_filter_is_the_benchmarks_butterworth():
    b, a = butterworth(4, 20.0, 1024.0)
    np.testing.assert_allclose(b, B_1024, rtol=1e-10)
    np.testing.assert_allclose(a, A_1024, rtol=1e-10)
    with pytest.raises(CompensatorError, match='Nyquist'):
        butterworth(4, 600.0, 1024.0)


def _law(theta0=(1.0, 0.0, 0.0, 0.0), p0_scale=10.0, forgetting=1.0):
    b, a = butterworth(4, 20.0, 1024.0)
    return RodeacAdaptation(
        theta0=tuple(theta0),
        p0=tuple(tuple(row) for row in p0_scale * np.eye(len(theta0))),
        forgetting=forgetting,
        b=tuple(b),
        a=tuple(a),
    ).start(1024.0)


def _fixed_point_step(state, desired, measured, b, a):
    """One step as the benchmark's Simulink model solves it: iterate the algebraic loop."""
    theta, p, targets, phi, zm, zu = state
    targets = np.r_[desired, targets[:-1]]
    m_filtered, zm = lfilter(b, a, [measured], zi=zm)
    phi = np.r_[m_filtered[0], phi[:-1]]
    gain = p @ phi / (1.0 + phi @ p @ phi)
    command = float(theta @ targets)
    for _ in range(20):  # the loop's gain b0 g^T T is about 1e-5: converged in a few
        u_filtered, _ = lfilter(b, a, [command], zi=zu)
        new_theta = theta + gain * (u_filtered[0] - theta @ phi)
        command = float(new_theta @ targets)
    u_filtered, zu = lfilter(b, a, [command], zi=zu)
    theta = theta + gain * (u_filtered[0] - theta @ phi)
    p = p - np.outer(gain, phi @ p)
    return command, (theta, p, targets, phi, zm, zu)


def test_the_closed_form_command_is_the_algebraic_loops_fixed_point():
    """Commands of the closed form against the loop iterated to convergence, on a lag."""
    b, a = butterworth(4, 20.0, 1024.0)
    law = _law(p0_scale=1e-3)
    t = np.arange(1024) / 1024.0
    desired = 5.0 * np.sin(2 * np.pi * 1.5 * t) * np.minimum(2 * t, 1.0)
    state = (np.array([1.0, 0, 0, 0]), 1e-3 * np.eye(4), np.zeros(4), np.zeros(4),
             np.zeros(4), np.zeros(4))  # fmt: skip
    measured = reference_measured = 0.0
    for x in desired:
        command = law.step(float(x), measured)
        expected, state = _fixed_point_step(state, float(x), reference_measured, b, a)
        assert command == pytest.approx(expected, rel=1e-9, abs=1e-12)
        measured = reference_measured = 0.9 * command  # a gain of 0.9, a step late
    assert law.coefficients == pytest.approx(tuple(state[0]), rel=1e-9)
    assert law.coefficients != (1.0, 0.0, 0.0, 0.0)  # it adapted


def test_calibration_recovers_taps_that_make_the_target_exactly():
    rng = np.random.default_rng(4)
    measured = rng.standard_normal(4000)
    taps = np.array([3.0, -1.0, 0.5, -1.6])
    target = np.convolve(measured, taps)[: measured.size]  # x_t,i = taps . (x_m,i, .., x_m,i-3)
    theta0, p0 = calibrate([(target, measured)], n_taps=4, covariance_scale=1e6)
    np.testing.assert_allclose(theta0, taps, rtol=1e-10)
    rows = np.lib.stride_tricks.sliding_window_view(measured, 4)[:, ::-1]
    np.testing.assert_allclose(p0, 1e6 * np.linalg.inv(rows.T @ rows), rtol=1e-10)
    with pytest.raises(CompensatorError, match='too short'):
        calibrate([(target[:10], measured[:10])], n_taps=4, covariance_scale=1.0)
    with pytest.raises(CompensatorError, match='too little motion'):
        calibrate([(target, np.zeros_like(measured))], n_taps=4, covariance_scale=1.0)


def test_the_stored_parameters_are_read_and_a_bad_file_names_its_field(tmp_path):
    stored = benchmark_rodeac(CONFIG)
    assert [round(sum(t), 5) for t in stored.theta0] == [0.91492, 1.04489]  # the facts sheet's
    assert stored.p0[0][0][0] == pytest.approx(83906.42815747605)
    (tmp_path / 'marths').mkdir()
    (tmp_path / 'marths' / 'rodeac_initial.yaml').write_text(
        'actuators:\n  - {theta0: [1, 2, 3], p0: [[1]]}\n  - {theta0: [1, 2, 3, 4], p0: [[1]]}\n'
    )
    with pytest.raises(MarthsError, match=r'actuators\[0\]\.theta0: expected 4 finite'):
        benchmark_rodeac(tmp_path)


@pytest.mark.slow
def test_a_calibration_on_the_nominal_plant_gives_the_packages_dc_gains():
    """One run of the package's calibration (El Centro x 0.4, nominal plant): the fit's DC
    gains are those of the package's mean over 99 runs within 0.5 %."""
    ours = calibrate_rodeac(
        config_dir=CONFIG, data_dir=DATA, records=('elcentro',), scales=(0.4,), draws=0
    )
    stored = benchmark_rodeac(CONFIG)
    for mine, theirs in zip(ours.theta0, stored.theta0, strict=True):
        assert sum(mine) == pytest.approx(sum(theirs), rel=5e-3)
    assert '1 runs' in ours.source or '1 run' in ours.source


@pytest.mark.slow
def test_the_registered_type_is_calibrated_on_the_model(identified_model2):
    assert 'rodeac' in type_names()
    built = build_design(
        CompensatorSpec.of('rodeac', model_file=str(identified_model2)), rate_hz=1024.0
    )
    assert built.adaptive
    assert built.needs_measurement
    assert not built.has_feedback
    assert built.report['theta0_dc_gain'] == pytest.approx(float(np.sum(built.num)))
    # on the plant the model was identified from, the adapted taps remove most of the lag (four
    # taps at 1024 Hz are short for Model #2's 18 ms: the benchmark's actuators lag far less)
    from rths_actuator_sim.parameters import build_simulator
    from rths_substructure.analysis.run import tracking_metrics
    from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
    from rths_substructure.experiment.in_process import run_tracking

    desired = BandLimitedWhiteNoise(
        bandwidth_hz=20.0, peak_m=0.005, duration_s=20.0, seed=3
    ).generate(1024.0)
    errors = {}
    for kind, design in (('none', build_design(CompensatorSpec.of('none'), rate_hz=1024.0)),
                         ('rodeac', built)):  # fmt: skip
        actuator = build_simulator({'plant': 'model2', 'loop_rate_hz': 1024.0})
        record = run_tracking(
            desired, compensator=Compensator(design), actuator=actuator, rate_hz=1024.0
        )
        errors[kind] = tracking_metrics(
            record.desired, record.displacement, rate_hz=1024.0, band_hz=(0.0, 20.0)
        ).values
    assert errors['none']['delay_ms'] > 15.0
    assert 0.0 < errors['rodeac']['delay_ms'] < 0.3 * errors['none']['delay_ms']
    assert errors['rodeac']['rmse_percent'] < 0.4 * errors['none']['rmse_percent']
    compensator = Compensator(built)
    first = [compensator.step(v, 0.0) for v in (0.0, 0.0, 0.0, 0.0)]
    assert first == [0.0] * 4
    with pytest.raises(Exception, match='below Nyquist'):
        build_design(
            CompensatorSpec.of(
                'rodeac', model_file=str(identified_model2), **{'rodeac.filter_hz': 600.0}
            ),
            rate_hz=1024.0,
        )


@pytest.mark.slow
def test_rths_marths_runs_rodeac_on_the_nominal_trial_without_delay(tmp_path):
    """The first 12 s of the nominal trial: J1 = 0 on both actuators and J2 under 5 % (without
    compensation the strokes lag 40 and 23 ms, J2 53 and 33 %), within the volt limit."""
    import csv

    done = run_rths(
        'marths', '--compensator', 'rodeac', '--duration', '12', '--no-figures',
        '--out', tmp_path, '--config-dir', CONFIG, '--data-dir', DATA,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'RoDeAC from the benchmark package' in done.stdout
    assert 'DC gain 0.9149 / 1.0449' in done.stdout
    (row,) = csv.DictReader((tmp_path / 'marths.csv').open())
    assert (float(row['J1_1']), float(row['J1_2'])) == (0.0, 0.0)
    assert 0.5 < float(row['J2_1']) < 5.0
    assert 0.5 < float(row['J2_2']) < 5.0
    assert row['realisable'] == 'True'


@pytest.mark.slow
def test_adaptive_loops_before_the_mimo_fir_take_up_what_a_drawn_plant_leaves():
    """A drawn plant (trial 4 of seed 1, the first 20 s) on which the MIMO FIR designed for the
    nominal plant leaves the strokes one and three samples late: with a RoDeAC loop per
    actuator before it (calibrated through it on one nominal run), J1 = 0 on both and J2 lower
    on both."""
    from rths_compensator.compensators.rodeac_channels import RodeacDesign
    from rths_compensator.design.mimo_fir import MimoFirFilter, design_mimo_fir
    from rths_msgs_py.models.marths_plant import NOMINAL

    design = design_mimo_fir(
        NOMINAL.discretise(rate_hz=1024.0).frequency_response,
        n_taps=200,
        fc_hz=20.0,
        rate_hz=1024.0,
        stopband_weight=1e-4,
    )
    calibration = calibrate_rodeac(
        config_dir=CONFIG,
        data_dir=DATA,
        records=('elcentro',),
        scales=(0.4,),
        draws=0,
        shaping=lambda targets: MimoFirFilter.commands(design, targets),
        covariance_scale=1e3,
    )
    spec = MarthsTrial(trial=4, duration_s=20.0)
    fixed = run_marths_trial(
        spec, config_dir=CONFIG, data_dir=DATA, compensator=lambda: MimoFirFilter(design)
    )
    adapted = run_marths_trial(
        spec,
        config_dir=CONFIG,
        data_dir=DATA,
        compensator=RodeacDesign(calibration=calibration, rate_hz=1024.0, mimo=design).running,
    )
    assert fixed.criteria.j1_ms == (0.9765625, 2.9296875)
    assert adapted.criteria.j1_ms == (0.0, 0.0)
    for i in range(2):
        assert adapted.criteria.j2_pct[i] < 0.8 * fixed.criteria.j2_pct[i]
