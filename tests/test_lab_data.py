"""A lab's recordings in: CSV, MATLAB .mat (v5 and v7.3), bags of other tools (issue 16).

Each format, written here from the same series, gives the metrics of the equivalent rths bag
and the model identified from the equivalent rths bags, to 1e-9; each kind of damage is
handled as docs/with_your_lab.md states or refused naming the file, the column and the row.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
import yaml
from rosbags.rosbag2 import Writer

from rths_msgs_py.contract import (
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
    TOPIC_MEASURED,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    LoopSample,
    encode_status,
)
from rths_msgs_py.runtime.wire import encode_loop_sample
from rths_substructure.analysis.run import analyze_run, power_band_hz, run_from_recording
from rths_substructure.experiment.config import load_experiment
from rths_substructure.lab_data import (
    Channels,
    LabDataError,
    read_recording,
    recording_format,
)
from rths_substructure.recording.bag import TYPESTORE, BagRecorder
from rths_substructure.recording.recorded_run import read_run
from rths_substructure.studies.characterisation import (
    campaign_of,
    records_from_lab_files,
    run_in_process,
    with_campaign,
)

from helpers import CONFIG, run_rths

RATE = 1024.0
BAND = (0.0, 20.0)
METRICS = ('delay_ms', 'fitted_delay_ms', 'rmse_percent')
CSV = Channels(desired='x_des', measured='x_meas', time='t')
STRING = TYPESTORE.types['std_msgs/msg/String']
FLOAT64 = TYPESTORE.types['std_msgs/msg/Float64']
POINT = TYPESTORE.types['geometry_msgs/msg/PointStamped']
HEADER = TYPESTORE.types['std_msgs/msg/Header']
STAMP = TYPESTORE.types['builtin_interfaces/msg/Time']
VECTOR = TYPESTORE.types['geometry_msgs/msg/Point']


def write_rths_bag(
    path: Path, desired: np.ndarray, measured: np.ndarray, *, rate_hz: float = RATE
) -> Path:
    """A finished tracking run as the rths recorder writes it (tick sampling)."""

    def status(payload: dict) -> bytes:
        return bytes(
            TYPESTORE.serialize_cdr(STRING(data=encode_status(payload)), STRING.__msgtype__)
        )

    bag = BagRecorder(path)
    t0 = 1_700_000_000_000_000_000
    info = {
        'mode': 'tracking',
        'rate_hz': rate_hz,
        'steps': desired.size,
        'band_hz': list(BAND),
        'pacing': 'lockstep',
        'sampling': 'tick',
    }
    bag.write(TOPIC_RUN_INFO, t0, status(info))
    bag.write(TOPIC_COMPENSATOR_STATE, t0 + 1, status({'type': 'none', 'step': 0}))
    for k, (d, m) in enumerate(zip(desired, measured, strict=True)):
        now = t0 + 1000 + k * 1000
        bag.write(TOPIC_DESIRED, now, encode_loop_sample(LoopSample(step=k, position=d), rate_hz))
        bag.write(TOPIC_COMMAND, now, encode_loop_sample(LoopSample(step=k, position=d), rate_hz))
        sample = LoopSample(step=k, position=m, effort=0.0)
        bag.write(TOPIC_MEASURED, now + 10, encode_loop_sample(sample, rate_hz))
    end = {'state': 'finished', 'step': int(desired.size), 'reason': ''}
    bag.write(TOPIC_RUN_STATE, t0 + 10**9, status(end))
    bag.close()
    return path


def write_csv(path: Path, desired: np.ndarray, measured: np.ndarray, *, time: bool = True) -> Path:
    head = 't,x_des,x_meas' if time else 'x_des,x_meas'
    rows = [
        (f'{k / RATE!r},' if time else '') + f'{float(d)!r},{float(m)!r}'
        for k, (d, m) in enumerate(zip(desired, measured, strict=True))
    ]
    path.write_text('# exported by a lab controller\n' + head + '\n' + '\n'.join(rows) + '\n')
    return path


def write_mat73(path: Path, variables: dict[str, np.ndarray]) -> Path:
    """A MATLAB v7.3 file: HDF5 behind MATLAB's 512-byte header, vectors stored as columns."""
    with h5py.File(path, 'w', userblock_size=512) as handle:
        for name, values in variables.items():
            handle.create_dataset(name.replace('.', '/'), data=np.asarray(values)[None, :])
    header = (
        b'MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Dec 17 2026 HDF5 schema 1.00 .'
    )
    with path.open('r+b') as handle:
        handle.write(header.ljust(116, b' ') + b'\0' * 8 + b'\x00\x02' + b'IM')
    return path


def write_foreign_bag(
    path: Path, desired: np.ndarray, measured: np.ndarray, *, kind: str, rate_hz: float = RATE
) -> Path:
    """A bag another tool wrote: ``/lab/desired`` and ``/lab/measured`` of one message type."""
    period_ns = round(1e9 / rate_hz)
    with Writer(path, version=9) as writer:
        msgtype = FLOAT64.__msgtype__ if kind == 'float64' else POINT.__msgtype__
        conns = {
            t: writer.add_connection(t, msgtype, typestore=TYPESTORE)
            for t in ('/lab/desired', '/lab/measured')
        }
        for k, (d, m) in enumerate(zip(desired, measured, strict=True)):
            stamp = 5_000_000_000 + k * period_ns
            for topic, value in (('/lab/desired', d), ('/lab/measured', m)):
                if kind == 'float64':
                    msg = FLOAT64(data=float(value))
                else:
                    header = HEADER(
                        stamp=STAMP(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id='lab'
                    )
                    msg = POINT(header=header, point=VECTOR(x=float(value), y=0.0, z=0.0))
                raw = TYPESTORE.serialize_cdr(msg, msgtype)
                writer.write(conns[topic], stamp + 7919 * (k % 5), raw)  # received with jitter
    return path


@pytest.fixture(scope='module')
def series() -> tuple[np.ndarray, np.ndarray]:
    """Desired and measured of a 0-20 Hz BLWN test on the simulated Model #2 (tick)."""
    from rths_actuator_sim.sensors import SensorNoise
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_msgs_py.models.plants import MODEL_2, discretise
    from rths_msgs_py.models.specimen import Specimen
    from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

    desired = BandLimitedWhiteNoise(bandwidth_hz=20.0, peak_m=0.005, duration_s=6.0, seed=4)
    u = desired.generate(RATE)
    sim = ActuatorSimulator(
        plant=discretise(MODEL_2, rate_hz=RATE),
        specimen=Specimen(),
        noise=SensorNoise(displacement_std_m=1e-6, seed=2),
    )
    return u, sim.run(u).displacement


def metrics_of(analysis) -> list[float]:
    seg = analysis.segments[0].metrics
    return [getattr(seg, name) for name in METRICS]


def test_every_format_gives_the_metrics_of_the_equivalent_rths_bag(tmp_path, series):
    desired, measured = series
    bag = read_run(write_rths_bag(tmp_path / 'rths_bag', desired, measured))
    expected = metrics_of(analyze_run(bag))
    assert 19.0 < expected[0] < 22.0  # Model #2, 0-20 Hz, tick: about 20.2 ms (Table 4)
    files = {
        'csv with time': (write_csv(tmp_path / 'a.csv', desired, measured), CSV),
        'csv with rate': (
            write_csv(tmp_path / 'b.csv', desired, measured, time=False),
            Channels(desired='x_des', measured='x_meas', rate_hz=RATE),
        ),
        'mat v5, a struct': (
            tmp_path / 'c.mat',
            Channels(desired='rec.x_des', measured='rec.x_meas', time='rec.t'),
        ),
        'mat v7.3': (
            write_mat73(tmp_path / 'd.mat', {'x_des': desired, 'x_meas': measured}),
            Channels(desired='x_des', measured='x_meas', rate_hz=RATE),
        ),
        'mat v7.3, a struct': (
            write_mat73(tmp_path / 'e.mat', {'rec.x_des': desired, 'rec.x_meas': measured}),
            Channels(desired='rec.x_des', measured='rec.x_meas', rate_hz=RATE),
        ),
        'bag of Float64': (
            write_foreign_bag(tmp_path / 'f_bag', desired, measured, kind='float64'),
            Channels(desired='/lab/desired', measured='/lab/measured', rate_hz=RATE),
        ),
        'bag of PointStamped': (
            write_foreign_bag(tmp_path / 'g_bag', desired, measured, kind='point'),
            Channels(desired='/lab/desired', measured='/lab/measured', rate_hz=RATE),
        ),
        'the rths bag read as a lab bag': (
            tmp_path / 'rths_bag',
            Channels(desired=TOPIC_DESIRED, measured=TOPIC_MEASURED, rate_hz=RATE),
        ),
    }
    t = np.arange(desired.size) / RATE
    scipy.io.savemat(tmp_path / 'c.mat', {'rec': {'t': t, 'x_des': desired, 'x_meas': measured}})
    for label, (path, channels) in files.items():
        recording = read_recording(path, channels=channels)
        assert recording.rate_hz == RATE, label
        np.testing.assert_array_equal(recording.desired, desired, err_msg=label)
        np.testing.assert_array_equal(recording.measured, measured, err_msg=label)
        got = metrics_of(analyze_run(run_from_recording(recording, band_hz=BAND)))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9, err_msg=label)
    assert {recording_format(p) for p, _ in files.values()} == {'csv', 'mat', 'rosbag2'}


def test_the_cli_analyses_a_lab_file_and_states_its_defaults(tmp_path, series):
    desired, measured = series
    path = write_csv(tmp_path / 'lab.csv', desired, measured)
    out = tmp_path / 'analysis.json'
    result = run_rths(
        'analyze', path, '--desired', 'x_des', '--measured', 'x_meas', '--time', 't',
        '--json', out, '--report', tmp_path / 'report',
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    doc = json.loads(out.read_text())
    assert doc['sampling'] == 'tick'
    assert doc['steps_run'] == desired.size
    segment = doc['segments'][0]
    assert segment['compensator'] == 'lab recording'
    assert segment['band_hz'] == [0.0, 20.0]
    assert 'command_noise_ratio' not in segment  # no command column given
    expected = metrics_of(analyze_run(read_run(write_rths_bag(tmp_path / 'b', desired, measured))))
    assert segment['delay_ms'] == pytest.approx(expected[0], abs=1e-9)
    assert (tmp_path / 'report' / 'fig3_response.png').is_file()
    # the default band: 0 to where 99 % of the desired's power lies (a 0-20 Hz BLWN: 20 Hz)
    assert power_band_hz(desired, rate_hz=RATE) == (0.0, 20.0)
    # --band is for lab files only; a missing measured column is named with the columns there
    refused = run_rths('analyze', path, '--desired', 'x_des', '--measured', 'y', '--rate', '1024')
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        f"error: {path}: --measured: no column 'y' (columns: t, x_des, x_meas)"
    )
    only_one = run_rths('analyze', path, '--desired', 'x_des')
    assert only_one.returncode == 2
    assert '--desired and --measured' in only_one.stderr


@pytest.mark.slow
def test_identify_from_csv_files_gives_the_model_of_the_equivalent_bags(tmp_path):
    """The standard identification campaign (shortened), as rths bags and as a lab's CSVs."""
    experiment = load_experiment(CONFIG / 'identify_model2.yaml')
    campaign = with_campaign(
        campaign_of(experiment),
        bandwidths_hz=(64.0,),
        peaks_m=(0.00254, 0.0127),
        validation_sets=2,
        duration_s=4.0,
    )
    data = run_in_process(experiment, campaign)
    for which in ('estimation', 'validation'):
        for rec in getattr(data, which):
            write_rths_bag(tmp_path / 'bags' / which / rec.label / 'run' / 'bag', rec.u, rec.y)
            folder = tmp_path / 'lab' / which
            folder.mkdir(parents=True, exist_ok=True)
            write_csv(folder / f'{rec.label}.csv', rec.u, rec.y)
    # the same tests as .mat (v5, v7.3) and foreign bags: the same records, so the same model
    lab_csv = records_from_lab_files([tmp_path / 'lab'], channels=CSV)
    for kind in ('mat5', 'mat73', 'bag'):
        for which in ('estimation', 'validation'):
            folder = tmp_path / kind / which
            folder.mkdir(parents=True)
            for rec in getattr(data, which):
                if kind == 'mat5':
                    scipy.io.savemat(folder / f'{rec.label}.mat', {'xd': rec.u, 'xm': rec.y})
                elif kind == 'mat73':
                    write_mat73(folder / f'{rec.label}.mat', {'xd': rec.u, 'xm': rec.y})
                else:
                    write_foreign_bag(folder / rec.label, rec.u, rec.y, kind='float64')
        names = ('/lab/desired', '/lab/measured') if kind == 'bag' else ('xd', 'xm')
        other = records_from_lab_files(
            [tmp_path / kind], channels=Channels(desired=names[0], measured=names[1], rate_hz=RATE)
        )
        for which in ('estimation', 'validation'):
            for a, b in zip(getattr(lab_csv, which), getattr(other, which), strict=True):
                np.testing.assert_array_equal(a.u, b.u, err_msg=kind)
                np.testing.assert_array_equal(a.y, b.y, err_msg=kind)
                assert (a.label, a.rate_hz) == (b.label, b.rate_hz)
    settings = ['--estimator', 'steiglitz_mcbride', '--max-na', '5', '--max-nb', '5']
    from_bags = run_rths('identify', tmp_path / 'bags', '--out', tmp_path / 'bags.yaml', *settings)
    assert from_bags.returncode == 0, from_bags.stderr
    from_csv = run_rths(
        'identify', tmp_path / 'lab', '--out', tmp_path / 'csv.yaml', *settings,
        '--desired', 'x_des', '--measured', 'x_meas', '--time', 't',
    )  # fmt: skip
    assert from_csv.returncode == 0, from_csv.stderr
    a = yaml.safe_load((tmp_path / 'bags.yaml').read_text())
    b = yaml.safe_load((tmp_path / 'csv.yaml').read_text())
    assert (a['identified']['na'], a['identified']['nb']) == (
        b['identified']['na'],
        b['identified']['nb'],
    )
    assert a['identified']['na'] >= 3  # the plant's three poles at least
    np.testing.assert_allclose(b['plant']['a'], a['plant']['a'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b['plant']['b'], a['plant']['b'], rtol=0, atol=1e-9)
    # a flat list of files is split in turn; settings are refused with a campaign file
    flat = sorted((tmp_path / 'lab').rglob('*.csv'))
    listed = run_rths(
        'identify', *flat, '--out', tmp_path / 'flat.yaml', *settings,
        '--desired', 'x_des', '--measured', 'x_meas', '--rate', '1024',
    )  # fmt: skip
    assert listed.returncode == 0, listed.stderr
    refused = run_rths(
        'identify', CONFIG / 'identify_model2.yaml', '--out', tmp_path / 'x.yaml', *settings
    )
    assert refused.returncode == 2
    assert 'a campaign file sets the identification in its rths section' in refused.stderr


# --- damage: handled as stated, or refused naming the file, the column and the row ----------


def _csv(tmp_path: Path, rows: list[str], head: str = 't,x_des,x_meas') -> Path:
    path = tmp_path / 'damaged.csv'
    path.write_text(head + '\n' + '\n'.join(rows) + '\n')
    return path


def _rows(n: int = 200, *, dt: float = 1 / RATE) -> list[list[float]]:
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.standard_normal(n)) * 1e-4
    return [[k * dt, float(x[k]), float(0.9 * x[k - 1] if k else 0.0)] for k in range(n)]


def _text(rows: list[list[float | str]]) -> list[str]:
    return [','.join(str(v) for v in row) for row in rows]


def test_nan_at_the_ends_is_cut_inside_is_refused_with_its_line(tmp_path):
    rows = _rows()
    rows[0][2] = rows[-1][1] = rows[-2][1] = ''
    recording = read_recording(_csv(tmp_path, _text(rows)), channels=CSV)
    assert recording.steps == 197
    assert recording.desired[0] == rows[1][1]
    assert recording.notes == ('cut to line 3..line 199: channels not numbers outside it',)
    rows = _rows()
    rows[50][2] = 'nan'
    with pytest.raises(LabDataError) as err:
        read_recording(_csv(tmp_path, _text(rows)), channels=CSV)
    assert str(err.value).endswith("'x_meas' is not a number at line 52 (inside the record; "
                                   'fill or cut the file there)')  # fmt: skip
    rows = _rows()
    rows[10][1] = '1.2.3'
    with pytest.raises(LabDataError, match=r"column 'x_des', line 12: '1.2.3' is not a number"):
        read_recording(_csv(tmp_path, _text(rows)), channels=CSV)


def test_time_that_jitters_is_resampled_and_a_gap_or_a_step_back_is_refused(tmp_path):
    rows = _rows(400)
    rng = np.random.default_rng(5)
    for k, row in enumerate(rows[1:-1], 1):
        row[0] = k / RATE + rng.uniform(-0.05, 0.05) / RATE  # 5 % jitter
    recording = read_recording(_csv(tmp_path, _text(rows)), channels=CSV)
    assert recording.rate_hz == pytest.approx(RATE, rel=2e-3)
    assert recording.steps == 400
    assert 'resampled linearly' in recording.notes[0]
    t = np.array([r[0] for r in rows])
    np.testing.assert_allclose(
        recording.desired[:50],
        np.interp(t[0] + np.arange(50) / recording.rate_hz, t, [r[1] for r in rows]),
        rtol=0, atol=1e-15,
    )  # fmt: skip
    rows = _rows(400)
    for row in rows[300:]:
        row[0] += 3 / RATE  # three samples missing before data row 301 (line 302)
    with pytest.raises(LabDataError, match=r'gap of 0.00390625 s \(about 3 samples missing\) '
                                           r'before line 302; split the file there'):  # fmt: skip
        read_recording(_csv(tmp_path, _text(rows)), channels=CSV)
    rows = _rows(400)
    rows[100][0] = rows[99][0]
    with pytest.raises(LabDataError, match=r"time column 't' does not increase at line 102"):
        read_recording(_csv(tmp_path, _text(rows)), channels=CSV)


def test_a_rate_that_disagrees_with_the_time_column_is_refused(tmp_path):
    path = _csv(tmp_path, _text(_rows()))
    with pytest.raises(LabDataError, match=r"--rate 1000 Hz disagrees with time column 't' "
                                           r'\(1024 Hz from its mean step\)'):  # fmt: skip
        read_recording(path, channels=Channels(desired='x_des', measured='x_meas', time='t',
                                               rate_hz=1000.0))  # fmt: skip
    ok = read_recording(path, channels=Channels(desired='x_des', measured='x_meas', time='t',
                                                rate_hz=1024.5))  # fmt: skip
    assert ok.rate_hz == 1024.5  # within 0.1 %: the stated rate is used
    with pytest.raises(LabDataError, match=r'no rate: give --time COLUMN or --rate HZ'):
        read_recording(path, channels=Channels(desired='x_des', measured='x_meas'))
    with pytest.raises(LabDataError, match=r'--rate: must be a positive rate in Hz, got -5'):
        Channels(desired='a', measured='b', rate_hz=-5.0)


def test_unequal_mat_variables_are_cut_and_wrong_names_list_what_is_there(tmp_path):
    rng = np.random.default_rng(2)
    path = tmp_path / 'lab.mat'
    scipy.io.savemat(
        path,
        {'xd': rng.standard_normal(300), 'xm': rng.standard_normal(280), 'grid': np.eye(3)},
    )
    channels = Channels(desired='xd', measured='xm', rate_hz=RATE)
    recording = read_recording(path, channels=channels)
    assert recording.steps == 280
    assert recording.notes == ('cut to 280 samples, the shortest (xd: 300, xm: 280)',)
    with pytest.raises(LabDataError) as err:
        read_recording(path, channels=Channels(desired='x', measured='xm', rate_hz=RATE))
    assert str(err.value) == f"{path}: --desired: no variable 'x' (variables: grid, xd, xm)"
    with pytest.raises(
        LabDataError, match=r"variable 'grid' has shape \(3, 3\); expected a vector"
    ):
        read_recording(path, channels=Channels(desired='grid', measured='xm', rate_hz=RATE))
    v73 = write_mat73(tmp_path / 'v73.mat', {'xd': rng.standard_normal(100)})
    with pytest.raises(LabDataError, match=r"no variable 'xm' \(variables: xd\)"):
        read_recording(v73, channels=channels)
    binary = tmp_path / 'noise.mat'
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(LabDataError, match=rf'^{binary}: not a MATLAB .mat file'):
        read_recording(binary, channels=channels)


def test_files_that_are_not_what_they_claim_are_refused_by_name(tmp_path, series):
    desired, measured = series
    binary = tmp_path / 'data.csv'
    binary.write_bytes(b'\0\1\2' * 100)
    with pytest.raises(LabDataError, match=rf'^{binary}: a binary file, not a CSV text file$'):
        read_recording(binary, channels=CSV)
    other = tmp_path / 'data.xlsx'
    other.write_text('x')
    with pytest.raises(LabDataError, match=r"unknown format '.xlsx'"):
        read_recording(other, channels=CSV)
    short = _csv(tmp_path, _text(_rows(20)))
    with pytest.raises(LabDataError, match=r'20 samples; need at least 64'):
        read_recording(short, channels=CSV)
    bag = write_foreign_bag(tmp_path / 'bag', desired[:100], measured[:100], kind='float64')
    with pytest.raises(LabDataError) as err:
        read_recording(bag, channels=Channels(desired='/x', measured='/lab/measured', rate_hz=RATE))
    assert str(err.value) == (
        f"{bag}: --desired: no topic '/x' (topics: /lab/desired (std_msgs/msg/Float64), "
        '/lab/measured (std_msgs/msg/Float64))'
    )
    with pytest.raises(LabDataError, match=r'--time: a bag has no time column'):
        read_recording(bag, channels=Channels(desired='/lab/desired', measured='/m', time='t'))


def test_a_bag_without_a_rate_takes_its_header_stamps(tmp_path, series):
    desired, measured = series
    bag = write_foreign_bag(tmp_path / 'bag', desired, measured, kind='point', rate_hz=1000.0)
    recording = read_recording(
        bag, channels=Channels(desired='/lab/desired', measured='/lab/measured')
    )
    assert recording.rate_hz == 1000.0  # header stamps every 1 ms, whatever the receive jitter
    assert recording.notes[0].startswith('rate 1000 Hz from the stamps of /lab/desired')


def test_a_foreign_bag_without_its_topics_named_says_how_to_read_it(tmp_path, series):
    from rths_substructure.recording.salvage import BagReadError

    desired, measured = series
    bag = write_foreign_bag(tmp_path / 'bag', desired[:100], measured[:100], kind='float64')
    with pytest.raises(BagReadError) as err:
        read_run(bag)
    assert str(err.value) == (
        f'{bag}: not an rths bag (no /rths topics); to read a bag of another tool, name its '
        'topics with --desired and --measured'
    )
