"""ARX identification by BIC, model files, continuous fits, Table 4 (paper, Section 4)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.signal import lfilter

from rths_actuator_sim.simulator import ActuatorSimulator, SensorNoise, Specimen
from rths_compensator.identification.arx_fit import (
    IdentificationError,
    IoRecord,
    fit_all,
    identify,
    model_responses,
    read_model,
    score_bic,
    simulation_mse,
    write_model,
)
from rths_compensator.identification.continuous_fit import FitError, fit_all_pole
from rths_compensator.metrics import estimate_frequency_response_many, mean_delay
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.models.plants import MODEL_1, MODEL_2, discretise
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.studies.characterisation import Campaign, CampaignError
from rths_substructure.studies.table4 import table4_rows

RATE = 1024.0
PEAKS = (0.00254, 0.00508, 0.0127, 0.0254, 0.0381)


def records(plant, *, count, duration_s, noise_m, seed0):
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
        )
        out.append(IoRecord(u=u, y=sim.run(u).displacement, rate_hz=RATE, label=str(i)))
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
    from rths_msgs_py.models.plants import load_plant_file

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
    est = records(plant, count=4, duration_s=10.0, noise_m=1e-6, seed0=3)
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


def test_table4_in_simulation_follows_the_models():
    rows = table4_rows(duration_s=10.0)
    assert len(rows) == 6
    for row in rows:
        plant = MODEL_1 if row['model'] == 'model1' else MODEL_2
        f = np.arange(1.0, row['bandwidth_hz'] + 1)
        model_delay = 1e3 * mean_delay(
            f, discretise(plant, rate_hz=RATE).frequency_response(f), (0.0, row['bandwidth_hz'])
        )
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
