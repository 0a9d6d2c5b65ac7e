"""ARX identification by BIC, model files, continuous fits, Table 4 (paper, Section 4)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.signal import butter, lfilter

from rths_actuator_sim.sensors import SensorNoise
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.identification.arx_fit import (
    ESTIMATORS,
    IdentificationError,
    IoRecord,
    fit_all,
    fit_one,
    identify,
    model_responses,
    score_bic,
    simulation_mse,
    steiglitz_mcbride,
)
from rths_compensator.identification.continuous_fit import (
    FitError,
    fit_all_pole,
    zoh_all_pole_response,
)
from rths_compensator.identification.model_files import read_model, write_model
from rths_compensator.metrics import estimate_frequency_response_many, mean_delay
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.models.plants import MODEL_1, MODEL_2, discretise
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.studies.characterisation import Campaign, CampaignError
from rths_substructure.studies.table4 import table4_rows

RATE = 1024.0
PEAKS = (0.00254, 0.00508, 0.0127, 0.0254, 0.0381)


def records(plant, *, count, duration_s, noise_m, seed0, sampling='end_of_hold'):
    disc = discretise(plant, rate_hz=RATE)
    out = []
    for i in range(count):
        bw = (64.0, 128.0)[i % 2]
        sig = BandLimitedWhiteNoise(
            bandwidth_hz=bw, peak_m=PEAKS[(i // 2) % 5], duration_s=duration_s, seed=seed0 + i
        )
        u = sig.generate(RATE)
        sim = ActuatorSimulator(
            plant=disc,
            specimen=Specimen(),
            noise=SensorNoise(displacement_std_m=noise_m, seed=seed0 + 7 * i),
            sampling=sampling,
        )
        y = sim.run(u, whole_record=True).displacement
        out.append(IoRecord(u=u, y=y, rate_hz=RATE, label=str(i)))
    return out


@pytest.fixture(scope='module')
def model2_noisy():
    est = records(MODEL_2, count=10, duration_s=10.0, noise_m=1e-6, seed0=1)
    val = records(MODEL_2, count=12, duration_s=10.0, noise_m=1e-6, seed0=500)
    return est, val


def test_noise_free_data_is_fitted_exactly_by_the_true_orders():
    est = records(MODEL_2, count=4, duration_s=4.0, noise_m=0.0, seed0=1)
    val = records(MODEL_2, count=6, duration_s=4.0, noise_m=0.0, seed0=90)
    f = np.linspace(0.5, 200, 40)
    truth = discretise(MODEL_2, rate_hz=RATE).frequency_response(f)
    for criterion in ('simulation', 'prediction'):
        result = identify(est, val, max_na=10, max_nb=10, criterion=criterion)
        np.testing.assert_allclose(result.models[4, 4].frequency_response(f), truth, rtol=1e-7)
        # no smaller model reaches the round-off floor, so none wins
        assert all(na >= 4 and nb >= 4 for na, nb in result.winners)
        assert np.all(result.bic[:, 3, 3] < result.bic[:, 2, 3] - 10)


def test_tick_data_are_fitted_exactly_with_one_more_input_lag_and_no_direct_term():
    """Noise-free tick records: the (4, 5) model is exact and its direct term b1 vanishes."""
    est = records(MODEL_2, count=4, duration_s=4.0, noise_m=0.0, seed0=1, sampling='tick')
    val = records(MODEL_2, count=6, duration_s=4.0, noise_m=0.0, seed0=90, sampling='tick')
    f = np.linspace(0.5, 200, 40)
    truth = discretise(MODEL_2, rate_hz=RATE).as_sampled('tick').frequency_response(f)
    result = identify(est, val, max_na=6, max_nb=6)
    model = result.models[4, 5]
    np.testing.assert_allclose(model.frequency_response(f), truth, rtol=1e-7)
    assert abs(model.b[0]) < 1e-9 * np.max(np.abs(model.b))
    np.testing.assert_allclose(result.model.frequency_response(f), truth, rtol=1e-6)


def test_identified_model2_matches_the_plant_and_is_non_minimum_phase(model2_noisy):
    est, val = model2_noisy
    result = identify(est, val)  # all 841 models
    assert len(result.models) == 841
    assert result.bic.shape == (12, 29, 29)
    assert sum(result.histogram.values()) == 12
    assert result.histogram[result.best] == max(result.histogram.values())
    model = result.model
    f = np.linspace(0.25, 30.0, 120)
    h = model.frequency_response(f)
    t = discretise(MODEL_2, rate_hz=RATE).frequency_response(f)
    assert np.max(np.abs(np.abs(h) / np.abs(t) - 1)) < 0.02
    assert np.max(np.abs(np.degrees(np.angle(h / t)))) < 1.0
    assert np.any(np.abs(model.zeros) > 1.0)  # an unstable zero, as the paper found


def test_simulation_error_by_fft_equals_time_domain_simulation(model2_noisy):
    est, val = model2_noisy
    models = fit_all(est[:4], max_na=6, max_nb=6)
    keys = sorted(models)
    rec = val[0]
    length = 2 * rec.y.size
    responses = model_responses([models[k] for k in keys], length)
    mse = simulation_mse(responses, np.abs(responses) ** 2, rec, length)
    pad = np.zeros(rec.y.size)
    for j in (0, 7, 20, 35):
        m = models[keys[j]]
        err = np.r_[rec.y, pad] - lfilter(m.b, m.a, np.r_[rec.u, pad])  # record and its decay
        assert mse[j] == pytest.approx(np.sum(err**2) / rec.y.size, rel=1e-9)
        in_record = np.mean(err[: rec.y.size] ** 2)
        assert mse[j] == pytest.approx(in_record, rel=1e-3)  # the decay adds next to nothing


def test_sensor_noise_drives_the_prediction_criterion_to_larger_models(model2_noisy):
    est, val = model2_noisy
    models = fit_all(est)
    sim = score_bic(models, val[:4], criterion='simulation')
    pred = score_bic(models, val[:4], criterion='prediction')
    size = lambda bic: np.mean([sum(np.unravel_index(np.argmin(b), b.shape)) for b in bic])  # noqa: E731
    assert size(pred) > size(sim)


def test_b_plus_b_minus_split_of_eq16():
    model = ArxModel(a=np.array([1.0, -0.9]), b=np.array([-5.508e-5, 9.164e-5]), rate_hz=RATE)
    b_plus, b_minus = model.split_zeros()
    np.testing.assert_array_equal(b_plus, [1.0])
    np.testing.assert_allclose(b_minus, [-5.508e-5, 9.164e-5])
    assert model.zeros[0].real == pytest.approx(1.664, abs=1e-3)
    mixed = ArxModel(a=np.array([1.0]), b=np.array([1.0, -1.2, -0.8]), rate_hz=RATE)
    b_plus, b_minus = mixed.split_zeros()
    np.testing.assert_allclose(np.convolve(b_plus, b_minus), mixed.b)
    assert np.all(np.abs(np.roots(b_plus)) < 1)
    assert np.all(np.abs(np.roots(b_minus)) > 1)


def test_model_file_round_trip_runs_as_a_plant(tmp_path):
    from rths_msgs_py.models.plant_files import load_plant_file

    num, den = discretise(MODEL_1, rate_hz=RATE).transfer_function()
    model = ArxModel(a=den, b=num, rate_hz=RATE)
    path = tmp_path / 'm.yaml'
    write_model(path, model, histogram=[{'na': 3, 'nb': 3, 'count': 5}])
    back = read_model(path)
    np.testing.assert_array_equal(back.a, model.a)
    doc = yaml.safe_load(path.read_text())
    assert doc['identified']['na'] == 3
    assert doc['identified']['b_plus'][0] == 1.0
    plant = load_plant_file(path, rate_hz=RATE)  # the actuator simulator can run it
    f = np.linspace(1, 100, 10)
    np.testing.assert_allclose(plant.frequency_response(f), model.frequency_response(f), rtol=1e-9)


@pytest.mark.parametrize(
    ('edit', 'message'),
    [
        (
            lambda d: d['plant'].update(a=[1.0, -0.5, 0.1]),
            'plant.a: has 3 coefficients but identified.na = 1 needs 2',
        ),
        (
            lambda d: d['plant'].update(b=[float('nan')]),
            'plant.b: must be a non-empty list of finite',
        ),
        (lambda d: d['plant'].update(a=[1.0, -1.2]), 'plant.a: A(z^-1) has poles on or outside'),
        (lambda d: d['plant'].update(a=[[1.0], [0.5]]), 'plant.a and plant.b: must be non-empty'),
        (lambda d: d.pop('plant'), 'plant: expected an ARX section'),
    ],
)
def test_bad_model_files_are_refused_naming_the_field(tmp_path, edit, message):
    path = tmp_path / 'm.yaml'
    write_model(path, ArxModel(a=np.array([1.0, -0.5]), b=np.array([0.5]), rate_hz=RATE))
    doc = yaml.safe_load(path.read_text())
    edit(doc)
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(IdentificationError) as err:
        read_model(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(('plant', 'poles'), [(MODEL_1, 3), (MODEL_2, 4)])
def test_continuous_fit_recovers_table3_poles(plant, poles):
    """From tick records (the default convention the fit assumes): the Table 3 poles to 5 %."""
    est = records(plant, count=4, duration_s=10.0, noise_m=1e-6, seed0=3, sampling='tick')
    measured = estimate_frequency_response_many([(r.u, r.y) for r in est], rate_hz=RATE)
    fit = fit_all_pole(
        measured.freqs_hz, measured.response, poles=poles, rate_hz=RATE, weights=measured.coherence
    )
    true = np.asarray(plant.poles)
    for p in true:
        nearest = fit.poles[np.argmin(np.abs(fit.poles - p))]
        assert abs(nearest - p) / abs(p) < 0.05
    with pytest.raises(FitError, match='only 3 or 4'):
        fit_all_pole(measured.freqs_hz, measured.response, poles=5, rate_hz=RATE)


def test_a_fit_of_more_poles_than_the_data_hold_says_so_without_warnings():
    """Four poles fitted to a one-pair plant: the extra pair runs to the imaginary axis. The
    fit ends (no exact discretisation thousands of times where poles merge), warns nothing on
    the console, and its note says the data do not support 4 poles; the 4 poles of Model #2
    carry no note."""
    import warnings

    from rths_msgs_py.models.plants import ContinuousPlant, discretise

    f = np.linspace(0.5, 100.0, 200)
    pair = ContinuousPlant.all_pole('pair', (-30 + 50j, -30 - 50j), 3400.0)
    h = discretise(pair, rate_hz=RATE).as_sampled('tick').frequency_response(f)
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # an overflow warning would fail here
        fit = fit_all_pole(f, h, poles=4, rate_hz=RATE, sampling='tick')
    assert fit.note.startswith('a pole pair on the imaginary axis')
    assert 'the data do not support 4 poles' in fit.note
    assert fit.as_dict()['note'] == fit.note
    nearest = fit.poles[np.argmin(np.abs(fit.poles - (-30 + 50j)))]
    assert abs(nearest - (-30 + 50j)) < 1e-3  # the pair the data hold is still found
    h2 = discretise(MODEL_2, rate_hz=RATE).as_sampled('tick').frequency_response(f)
    good = fit_all_pole(f, h2, poles=4, rate_hz=RATE, sampling='tick')
    assert good.note == ''
    assert 'note' not in good.as_dict()


def test_table4_in_simulation_follows_the_models():
    rows = table4_rows(duration_s=10.0)
    assert len(rows) == 6
    for row in rows:
        plant = MODEL_1 if row['model'] == 'model1' else MODEL_2
        f = np.arange(1.0, row['bandwidth_hz'] + 1)
        truth = discretise(plant, rate_hz=RATE).as_sampled('tick')  # the paper's convention
        model_delay = 1e3 * mean_delay(f, truth.frequency_response(f), (0.0, row['bandwidth_hz']))
        assert row['delay_ms'] == pytest.approx(model_delay, abs=0.3)
        assert 10 < row['delay_ms'] < 25
        assert row['rmse_percent'] > 50  # an uncompensated 15-20 ms lag, as Table 4
    by = {(r['model'], r['bandwidth_hz']): r for r in rows}
    assert by['model1', 10.0]['delay_ms'] < by['model1', 20.0]['delay_ms']


def test_campaign_is_the_papers_and_refuses_bad_fields():
    campaign = Campaign()
    signals = list(campaign.signals())
    assert len(signals) == 82
    est = [s for w, _, s in signals if w == 'estimation']
    assert {(s.bandwidth_hz, round(s.peak_m, 5)) for s in est} == {
        (bw, p) for bw in (64.0, 128.0) for p in PEAKS
    }
    assert len({s.seed for _, _, s in signals}) == 82
    with pytest.raises(CampaignError, match='identification.peak_m: unknown field'):
        Campaign.from_mapping({'peak_m': [0.1]})
    with pytest.raises(CampaignError, match='identification.criterion'):
        Campaign.from_mapping({'criterion': 'aic'})
    with pytest.raises(CampaignError, match='identification.max_na'):
        Campaign.from_mapping({'max_na': 40})


# -- Steiglitz-McBride: the output-error refinement of an ARX fit -------------------------------
FAST_RATE = 4096.0
LOW_PASS = butter(2, 20.0, fs=FAST_RATE)  # (b, a): B has 3 coefficients, A 2 poles
BAND = np.linspace(0.25, 30.0, 120)
Split = tuple[list[IoRecord], list[IoRecord]]  # estimation and validation records


def low_pass_records(*, count: int, noise: float, seed: int) -> list[IoRecord]:
    """Records of the 20 Hz low-pass driven by noise low-passed at 60 Hz (4 s each).

    White noise of ``noise`` times the output's standard deviation is added to the output only.
    """
    b, a = LOW_PASS
    input_filter = butter(4, 60.0, fs=FAST_RATE)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        u = lfilter(*input_filter, rng.normal(size=int(4 * FAST_RATE)))
        y = lfilter(b, a, u)
        y = y + noise * np.std(y) * rng.normal(size=y.size)
        out.append(IoRecord(u=u, y=y, rate_hz=FAST_RATE, label=str(i)))
    return out


def low_pass_error(model: ArxModel) -> float:
    """Largest relative error of ``model``'s frequency response to the plant's over 0-30 Hz."""
    b, a = LOW_PASS
    truth = ArxModel(a=a, b=b, rate_hz=FAST_RATE).frequency_response(BAND)
    return float(np.max(np.abs(model.frequency_response(BAND) / truth - 1)))


@pytest.fixture(scope='module')
def low_pass_noisy() -> Split:
    return (
        low_pass_records(count=4, noise=0.03, seed=1),
        low_pass_records(count=6, noise=0.03, seed=100),
    )


def test_equation_error_arx_is_biased_by_white_output_noise(low_pass_noisy: Split) -> None:
    """3 % white noise on y: the ARX fit of the true orders is off by > 30 % (measured 48 %).

    The noise enters the regressors; the fit trades the complex pole pair for two real poles
    (measured 0.989 and -0.404, 0.024 from the nearest true pole).
    """
    est, _ = low_pass_noisy
    arx = fit_one(est, na=2, nb=3)
    assert (arx.na, arx.nb) == (2, 3)
    assert low_pass_error(arx) > 0.3
    true_poles = np.roots(LOW_PASS[1])
    assert np.all(np.abs(true_poles.imag) > 0.005)
    assert np.max(np.abs(arx.poles.imag)) < 1e-12  # a real pair, not the true complex one
    assert min(abs(p - q) for p in arx.poles for q in true_poles) > 0.005


def test_steiglitz_mcbride_removes_the_bias_and_recovers_the_poles(low_pass_noisy: Split) -> None:
    """From the biased ARX start, SM comes within 0.3 % of the plant (measured 0.039 %).

    Its poles are within 1e-4 of the true pair (measured 5.5e-6; the pair is 0.030 from z = 1).
    """
    est, _ = low_pass_noisy
    start = fit_one(est, na=2, nb=3)
    sm = steiglitz_mcbride(est, start)
    assert (sm.na, sm.nb, sm.rate_hz) == (2, 3, FAST_RATE)
    assert sm.is_stable
    assert low_pass_error(sm) < 0.003
    assert low_pass_error(sm) < 0.01 * low_pass_error(start)
    true_poles = np.roots(LOW_PASS[1])
    for p in true_poles:
        assert np.min(np.abs(sm.poles - p)) < 1e-4
    np.testing.assert_allclose(sm.a, LOW_PASS[1], rtol=0, atol=1e-4)
    # no iteration at all leaves the start as it was
    np.testing.assert_array_equal(steiglitz_mcbride(est, start, iterations=0).a, start.a)


def test_identify_with_steiglitz_mcbride_picks_an_unbiased_model(low_pass_noisy: Split) -> None:
    """Orders 1..3: SM's winner is within 0.5 % (measured 0.041 %, (2, 2)); ARX's off by 40 %."""
    est, val = low_pass_noisy
    sm = identify(est, val, max_na=3, max_nb=3, estimator='steiglitz_mcbride')
    assert len(sm.models) == 9
    assert sum(sm.histogram.values()) == 6
    assert sm.model.na >= 2  # the pole pair is there
    assert low_pass_error(sm.model) < 0.005
    arx = identify(est, val, max_na=3, max_nb=3, estimator='arx')
    assert low_pass_error(arx.model) > 0.2
    assert ESTIMATORS == ('arx', 'steiglitz_mcbride')


def test_an_unknown_estimator_is_refused_naming_it(low_pass_noisy: Split) -> None:
    """``identify`` and a campaign file refuse an estimator that is not one of ESTIMATORS."""
    est, val = low_pass_noisy
    with pytest.raises(IdentificationError, match=r"^estimator: .*got 'bogus'"):
        identify(est, val, max_na=2, max_nb=2, estimator='bogus')
    with pytest.raises(CampaignError, match=r'identification\.estimator'):
        Campaign.from_mapping({'estimator': 'bogus'})
    assert Campaign.from_mapping({'estimator': 'steiglitz_mcbride'}).estimator == (
        'steiglitz_mcbride'
    )


def test_steiglitz_mcbride_keeps_an_exact_arx_fit() -> None:
    """Noise-free data: ARX is the plant (to 1e-13), and SM returns it unchanged (to 1e-11)."""
    est = low_pass_records(count=2, noise=0.0, seed=3)
    b, a = LOW_PASS
    arx = fit_one(est, na=2, nb=3)
    sm = steiglitz_mcbride(est, arx)
    np.testing.assert_allclose(arx.a, a, rtol=0, atol=1e-10)
    np.testing.assert_allclose(arx.b, b, rtol=1e-8)
    np.testing.assert_allclose(sm.a, arx.a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sm.b, arx.b, rtol=1e-10)
    assert low_pass_error(sm) < 1e-8


@pytest.mark.parametrize('plant', [MODEL_1, MODEL_2], ids=['model1', 'model2'])
def test_the_fits_hand_written_zoh_equals_the_exact_discretisation(plant):
    """The fit's fast ZOH response is the tick-sampled exact discretisation, to round-off."""
    f = np.linspace(0.0, 512.0, 700)
    z_inv = np.exp(-2j * np.pi * f / 1024.0)
    poles = np.roots(plant.den)
    gain = plant.num[-1]
    fast = zoh_all_pole_response(poles, gain, rate_hz=1024.0, z_inv=z_inv)
    exact = discretise(plant, rate_hz=1024.0).as_sampled('tick').frequency_response(f)
    assert np.max(np.abs(fast - exact)) < 1e-12
    # a repeated pole has no partial fractions: the caller discretises exactly
    assert (
        zoh_all_pole_response(np.array([-50.0, -50.0]), 2500.0, rate_hz=1024.0, z_inv=z_inv) is None
    )
