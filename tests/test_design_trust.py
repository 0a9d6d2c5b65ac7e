"""FIR designs a lab can trust: predictions on the true plant, the node's gain guard, zeros."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rths_compensator.design.compensator_design import (
    CompensatorError,
    check_gain_limit,
    peak_gain,
    predicted_performance,
)
from rths_compensator.identification.model_files import read_model
from rths_compensator.parameters import GAIN_LIMIT, design_from_parameters
from rths_compensator.registry import CompensatorSpec, build_design
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.models.plants import MODEL_2, discretise
from rths_substructure.analysis.results import CommandNoise
from rths_substructure.experiment.config import ExperimentError, load_experiment

from helpers import ROOT, run_rths

MODEL = ROOT / 'config' / 'models' / 'model2_identified.yaml'
RATE = 1024.0
FIR = {'type': 'fir', 'scheme': 'ls', 'n_taps': 200, 'epsilon': 0.005}


@pytest.mark.parametrize('fc_hz', [32.0, 64.0])
def test_predictions_on_the_model_hold_on_the_true_plant(fc_hz):
    """The main job's design (fc 32) and the paper's (fc 64): model against simulated plant.

    The simulator's plant (Model #2, measured at the tick, as the model's data were) gives the
    report's delay within 0.1 ms, RMS error within 0.5 points, stopband peak within a factor 2.
    """
    values = {k: v for k, v in FIR.items() if k != 'type'}
    design = build_design(
        CompensatorSpec.of('fir', **values, fc_hz=fc_hz, model_file=str(MODEL)), rate_hz=RATE
    )
    truth = discretise(MODEL_2, rate_hz=RATE).as_sampled('tick')
    on_model = design.report
    on_plant = predicted_performance(design, truth.frequency_response)
    for bw in (10, 20, 30):
        key = f'predicted_delay_ms_0_{bw}hz'
        assert on_plant[key] == pytest.approx(on_model[key], abs=0.1), key
        key = f'predicted_rms_error_pct_0_{bw}hz'
        assert on_plant[key] == pytest.approx(on_model[key], abs=0.5), key
    ratio = on_plant['compensated_peak_gain'] / on_model['compensated_peak_gain']
    assert 0.5 <= ratio <= 2.0
    assert on_plant['predicted_delay_ms_0_20hz'] < 0.2  # the lag removed on the real plant
    # the zeros the design inverts, stated in its report
    parts = [z['part'] for z in design.report['zeros']]
    assert parts.count('B-*') == design.report['unstable_zeros']


def test_the_node_guard_refuses_a_design_above_gain_limit_and_names_one_accepted():
    values = {**FIR, 'fc_hz': 32.0, 'model_file': str(MODEL)}
    with pytest.raises(CompensatorError) as refused:
        design_from_parameters(values)
    text = str(refused.value)
    assert f'above gain_limit {GAIN_LIMIT.default:g}; refused' in text
    design = design_from_parameters({**values, 'gain_limit': 0.0})  # no limit: the same design
    peak, at_hz = peak_gain(design)
    assert peak > GAIN_LIMIT.default
    assert f'reaches {peak:.4g} at {at_hz:.4g} Hz' in text
    suggested = float(text.split('set gain_limit to ')[1].split(' ', maxsplit=1)[0])
    assert peak <= suggested <= 1.1 * peak
    assert design_from_parameters({**values, 'gain_limit': suggested}).num.size == design.num.size
    # the grid the guard looks at is fine enough: no sample of a 16x finer one is above it
    fine = np.linspace(0.0, RATE / 2, 16 * (1 << 14) + 1)
    assert np.max(np.abs(design.frequency_response(fine))) <= peak * (1 + 1e-3)
    # the benchmark's sample controller (peak 50.8, its lead at high frequency) passes the default
    sample = design_from_parameters(
        {'type': 'sample', 'loop_rate_hz': 4096.0, 'sampling': 'end_of_hold'}
    )
    check_gain_limit(sample, GAIN_LIMIT.default)
    assert peak_gain(sample)[0] == pytest.approx(50.83, abs=0.05)


def test_a_design_predicted_worse_than_none_is_refused_with_both_figures(tmp_path):
    """fc 2 Hz: the model predicts more error over 0-10 Hz than the plant alone gives; the
    node's design refuses it, and so does rths design (nothing written); fc 32 Hz passes."""
    values = {**FIR, 'fc_hz': 2.0, 'model_file': str(MODEL), 'gain_limit': 0.0}
    given = {k: v for k, v in values.items() if k not in ('type', 'gain_limit')}
    unchecked = build_design(CompensatorSpec.of('fir', **given), rate_hz=RATE)
    worse = unchecked.report['predicted_rms_error_pct_0_10hz']
    alone = unchecked.report['uncompensated_rms_error_pct_0_10hz']
    assert worse > alone > 50.0  # the plant alone: about 72 % over 0-10 Hz
    with pytest.raises(CompensatorError) as refused:
        design_from_parameters(values)
    assert f'an RMS tracking error of {worse:.3g} % over 0-10 Hz, above the {alone:.3g} %' in str(
        refused.value
    )
    good = design_from_parameters({**values, 'fc_hz': 32.0})
    assert good.report['predicted_rms_error_pct_0_10hz'] < 1.0
    out = tmp_path / 'low.yaml'
    proc = run_rths(
        'design', '--type', 'fir', '--scheme', 'ls', '--n', '200', '--fc', '2',
        '--epsilon', '0.005', '--model', MODEL, '--out', out,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f'above the {alone:.3g} % of no compensation; refused' in proc.stderr
    assert not out.exists()


def _above_the_limit(tmp_path):
    """The paper's unbounded FIR (peak gain 7.6e4) under the node's default gain_limit."""
    doc = yaml.safe_load((ROOT / 'config' / 'rths_elcentro_fir.yaml').read_text())
    params = doc['compensator']['ros__parameters']
    params.pop('gain_limit')
    params['model_file'] = str(MODEL)
    doc['substructure']['ros__parameters']['structure']['frame_file'] = str(
        ROOT / 'config' / 'frames' / 'paper_frame.yaml'
    )
    doc['substructure']['ros__parameters']['ground']['file'] = str(
        ROOT / 'data' / 'ground_motions' / 'elcentro_ns.csv'
    )
    path = tmp_path / 'fir.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_loading_an_experiment_checks_it_without_designing(tmp_path, monkeypatch):
    """The file is checked (values, files); the design is made once, when first asked for."""
    from rths_compensator import parameters

    path = _above_the_limit(tmp_path)
    made = []
    real = parameters.build_design
    monkeypatch.setattr(parameters, 'build_design', lambda *a, **k: made.append(1) or real(*a, **k))
    experiment = load_experiment(path)
    assert made == []
    with pytest.raises(ExperimentError, match=r'compensator: fir: .* above gain_limit 1000'):
        _ = experiment.compensator
    assert made == [1]
    bad = tmp_path / 'bad.yaml'
    bad.write_text(path.read_text().replace(str(MODEL), str(tmp_path / 'gone.yaml')))
    with pytest.raises(ExperimentError, match=r'compensator.model_file: no such file: .*gone'):
        load_experiment(bad)  # a file named and not there is found without designing


@pytest.mark.ros
def test_a_config_above_the_limit_is_refused_before_the_test_starts(tmp_path):
    """Through the graph the node designs, refuses, and says why: no step runs."""
    from helpers import isolated_env

    out = tmp_path / 'out'
    proc = run_rths(
        'run', _above_the_limit(tmp_path), '--out', out, '--no-figures', env=isolated_env()
    )
    assert proc.returncode == 2  # refused before anything ran: no analysis to write
    said = proc.stdout + proc.stderr
    assert 'loop_container refused its configuration: fir: ' in said  # composed: lock-step
    assert 'above gain_limit 1000' in said


def test_the_zero_table_places_each_zero_against_the_data():
    """Frequency from the angle, B+*/B-* from the radius, the band from the data."""
    zeros = [0.5, -1.2, 0.9 * np.exp(1j * np.pi / 4), 0.9 * np.exp(-1j * np.pi / 4)]
    model = ArxModel(a=np.array([1.0, -0.5]), b=np.real(np.poly(zeros)), rate_hz=1024.0)
    table = {round(r['frequency_hz'], 6): r for r in model.zero_table(excited_band_hz=128.0)}
    assert table[0.0]['part'] == 'B+*'
    assert table[0.0]['in_excited_band']
    assert table[512.0]['part'] == 'B-*'
    assert not table[512.0]['in_excited_band']
    assert table[128.0]['magnitude'] == pytest.approx(0.9)
    assert table[128.0]['in_excited_band']  # on the band's edge
    shipped = read_model(MODEL)  # Model #2's: one real zero in band (the sampling), a pair beyond
    rows = yaml.safe_load(MODEL.read_text())['identified']['zero_support']
    assert len(rows) == shipped.zeros.size
    assert sum(r['in_excited_band'] for r in rows) == 1


def test_command_noise_is_the_content_above_fc():
    """Sines of known amplitude: the RMS above fc is a / sqrt(2), the ratio theirs."""
    t = np.arange(8192) / RATE
    low = 0.01 * np.sin(2 * np.pi * 1.0 * t)
    command = low + 2e-5 * np.sin(2 * np.pi * 100.0 * t)
    desired = low + 1e-7 * np.sin(2 * np.pi * 100.0 * t)
    noise = CommandNoise.of(command, desired, rate_hz=RATE, above_hz=32.0)
    assert noise.command_rms_m == pytest.approx(2e-5 / np.sqrt(2), rel=1e-6)
    assert noise.desired_rms_m == pytest.approx(1e-7 / np.sqrt(2), rel=1e-6)
    assert noise.ratio == pytest.approx(200.0, rel=1e-6)
    assert CommandNoise.of(command, low, rate_hz=RATE, above_hz=32.0).ratio is None
    gap = command.copy()
    gap[5] = np.nan
    assert CommandNoise.of(gap, desired, rate_hz=RATE, above_hz=32.0).note


@pytest.mark.slow
def test_the_expected_command_noise_is_what_the_simulated_rths_carries():
    """The design report's RTHS command noise (on the model) against the simulated actuator.

    The main job's design under El Centro with 1 um / 10 N of sensor noise: the noise's share
    of the command, measured as the noisy run's command minus the clean run's on the true
    plant (Model #2 measured at the tick), within 5 % of the prediction, in total and above fc.
    """
    from rths_actuator_sim.sensors import SensorNoise
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_compensator.runtime.compensator import Compensator
    from rths_substructure.experiment.in_process import run_structure
    from rths_substructure.studies.noise_cost import NoiseCostError, expected_command_noise

    experiment = load_experiment(ROOT / 'config' / 'rths_elcentro.yaml')
    values = {k: v for k, v in FIR.items() if k != 'type'}
    design = build_design(
        CompensatorSpec.of('fir', **values, fc_hz=32.0, model_file=str(MODEL)), rate_hz=RATE
    )
    expected = expected_command_noise(
        design, experiment, displacement_std_m=1e-6, force_std_n=10.0, seed=3
    )

    def command(noise: SensorNoise) -> np.ndarray:
        sim = experiment.actuator  # the experiment's simulated actuator, with this noise
        actuator = ActuatorSimulator(
            plant=sim.plant,
            specimen=sim.specimen,
            limits=sim.limits,
            noise=noise,
            sampling=sim.sampling,
        )
        record = run_structure(
            experiment.plan.substructure(), compensator=Compensator(design), actuator=actuator
        )
        return record.command

    share = command(SensorNoise(displacement_std_m=1e-6, force_std_n=10.0, seed=3)) - command(
        SensorNoise()
    )
    measured = CommandNoise.of(share, share, rate_hz=RATE, above_hz=32.0)
    assert float(np.sqrt(np.mean(share**2))) == pytest.approx(expected.command_rms_m, rel=0.05)
    assert measured.command_rms_m == pytest.approx(expected.command_rms_above_fc_m, rel=0.05)
    assert expected.command_rms_m > 1e-8  # the force noise does reach the command
    tracking = load_experiment(ROOT / 'config' / 'tracking_blwn.yaml')
    with pytest.raises(NoiseCostError, match='an RTHS'):
        expected_command_noise(design, tracking, displacement_std_m=1e-6, force_std_n=10.0)


@pytest.mark.slow
def test_rths_design_noise_in_writes_the_expected_command_noise(tmp_path):
    out = tmp_path / 'fir.yaml'
    args = ['design', '--type', 'fir', '--model', MODEL, '--n', '200', '--fc', '32']
    args += ['--epsilon', '0.005', '--out', out]
    proc = run_rths(*args, '--noise-in', ROOT / 'config' / 'rths_elcentro.yaml', timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'expected command noise in' in proc.stdout
    noise = yaml.safe_load(out.read_text())['report']['expected_command_noise']
    assert noise['force_std_n'] == 10.0
    assert 1e-8 < noise['command_rms_above_fc_m'] <= noise['command_rms_m']
    bad = run_rths(
        *args, '--noise-in', ROOT / 'config' / 'rths_elcentro.yaml', '--sensor-noise', 'x'
    )
    assert bad.returncode == 2
    assert '--sensor-noise: expected DISP_M,FORCE_N' in bad.stderr


def _elcentro(tmp_path, **shared):
    """``config/rths_elcentro.yaml`` with absolute paths and ``/**`` values replaced."""
    doc = yaml.safe_load((ROOT / 'config' / 'rths_elcentro.yaml').read_text())
    sub = doc['substructure']['ros__parameters']
    sub['structure']['frame_file'] = str(ROOT / 'config' / 'frames' / 'paper_frame.yaml')
    sub['ground']['file'] = str(ROOT / 'data' / 'ground_motions' / 'elcentro_ns.csv')
    doc['/**']['ros__parameters'].update(shared)
    path = tmp_path / 'elcentro.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_prediction_in_another_convention_than_the_models_is_refused(tmp_path):
    from rths_compensator.identification.model_files import model_sampling
    from rths_substructure.studies.noise_cost import NoiseCostError, expected_command_noise

    assert model_sampling(MODEL) == 'tick'
    legacy = tmp_path / 'legacy.yaml'  # a model file from before the convention was recorded
    doc = yaml.safe_load(MODEL.read_text())
    del doc['identified']['sampling']
    legacy.write_text(yaml.safe_dump(doc))
    assert model_sampling(legacy) == 'end_of_hold'
    values = {k: v for k, v in FIR.items() if k != 'type'}
    design = build_design(
        CompensatorSpec.of('fir', **values, fc_hz=32.0, model_file=str(MODEL)), rate_hz=RATE
    )
    at_hold = load_experiment(_elcentro(tmp_path, sampling='end_of_hold'))
    with pytest.raises(
        NoiseCostError, match='identified from tick data .* measures in end_of_hold'
    ):
        expected_command_noise(design, at_hold, displacement_std_m=1e-6, force_std_n=10.0)
    ok = load_experiment(_elcentro(tmp_path))
    with pytest.raises(NoiseCostError, match='^force_std_n: the sensor noise must be'):
        expected_command_noise(design, ok, displacement_std_m=1e-6, force_std_n=-1.0)
    args = ['design', '--type', 'fir', '--model', MODEL, '--fc', '32', '--out', tmp_path / 'd.yaml']
    mismatch = run_rths(*args, '--noise-in', _elcentro(tmp_path, sampling='end_of_hold'))
    assert mismatch.returncode == 2
    assert '--noise-in: the model was identified from tick data' in mismatch.stderr
    assert not (tmp_path / 'd.yaml').exists()  # refused before anything was designed
