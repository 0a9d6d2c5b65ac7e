"""Bad input, by class: each refused in one line that names the file or option, with exit 2 (or
1 where the system refused a path), no traceback, and nothing started or written.

The classes are those of the bad-input probe (issue 18): binary files where YAML belongs,
output paths that cannot be folders, options the middleware would refuse later, and files of
another kind given to ``rths run``. Each case runs the installed ``rths`` as a user does.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from helpers import CONFIG, run_rths

TRACKING = CONFIG / 'tracking_blwn.yaml'


@pytest.fixture
def binary(tmp_path: Path) -> Path:
    path = tmp_path / 'looks_like.yaml'
    path.write_bytes(bytes([0xAC, 0x00, 0xFF, 0x13]) * 700)
    return path


def assert_one_line_refusal(proc, *, code: int, names: str) -> None:
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert names in lines[0], lines[0]


@pytest.mark.parametrize(
    'command',
    [
        ('run', '{file}', '--out', '{tmp}/out'),
        ('identify', '{file}', '--out', '{tmp}/model.yaml'),
        ('export', '{file}', '--format', 'c', '--out', '{tmp}/c'),
        ('design', '--type', 'fir', '--model', '{file}', '--out', '{tmp}/design.yaml'),
    ],
    ids=['run', 'identify', 'export', 'design'],
)
def test_a_binary_file_where_yaml_belongs_is_named(tmp_path, binary, command):
    args = [a.format(file=binary, tmp=tmp_path) for a in command]
    proc = run_rths(*args)
    assert_one_line_refusal(proc, code=2, names=f'{binary}: not a text file (byte 0xac')
    assert sorted(p.name for p in tmp_path.iterdir()) == [binary.name]  # nothing written


def test_an_output_folder_inside_a_file_is_refused_before_anything_starts(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder\n')
    proc = run_rths('run', TRACKING, '--out', blocker / 'run')
    assert_one_line_refusal(proc, code=2, names=f'--out: {blocker / "run"}: {blocker} is a file')
    proc = run_rths('main', '--out', blocker / 'main')
    assert_one_line_refusal(proc, code=2, names=f'{blocker} is a file, not a folder')


def test_an_output_folder_that_is_a_file_is_one_line(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder\n')
    proc = run_rths('run', TRACKING, '--out', blocker)
    assert_one_line_refusal(proc, code=1, names=f'{blocker}: File exists')
    assert blocker.read_text() == 'not a folder\n'  # untouched


@pytest.mark.parametrize(
    'command',
    [
        ('run', str(TRACKING), '--out', '{tmp}/out'),
        ('main', '--out', '{tmp}/out'),
        ('identify', str(CONFIG / 'identify_model2.yaml'), '--out', '{tmp}/out/m.yaml'),
        ('vrths', '--graph', '--out', '{tmp}/out'),
    ],
    ids=['run', 'main', 'identify', 'vrths'],
)
@pytest.mark.parametrize('domain', ['233', '-1', 'seven'])
def test_a_domain_id_the_middleware_refuses_is_refused_before_anything_starts(
    tmp_path, command, domain
):
    args = [a.format(tmp=tmp_path) for a in command]
    proc = run_rths(*args, '--domain-id', domain)
    assert_one_line_refusal(proc, code=2, names='argument --domain-id:')
    assert ('outside 0-232' in proc.stderr) == (domain != 'seven')
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize(
    'command',
    [
        ('run', str(TRACKING), '--out', '{tmp}/out'),
        ('vrths', '--graph', '--out', '{tmp}/out'),
        ('param', 'list', 'compensator'),
    ],
    ids=['run', 'vrths', 'param'],
)
@pytest.mark.parametrize('domain', ['233', 'seven'])
def test_a_domain_in_the_environment_is_checked_as_the_option_is(tmp_path, command, domain):
    args = [a.format(tmp=tmp_path) for a in command]
    env = {**os.environ, 'ROS_DOMAIN_ID': domain}
    proc = run_rths(*args, env=env)
    assert_one_line_refusal(proc, code=2, names=f"ROS_DOMAIN_ID='{domain}' in the environment:")
    assert ('outside 0-232' in proc.stderr) == (domain != 'seven')
    assert not (tmp_path / 'out').exists()


def test_the_option_overrides_a_refused_domain_in_the_environment(tmp_path):
    """With ``--domain-id`` the environment's value is not used: the run goes on to its file."""
    env = {**os.environ, 'ROS_DOMAIN_ID': '400'}
    missing = tmp_path / 'missing.yaml'
    proc = run_rths('run', missing, '--domain-id', '3', '--out', tmp_path / 'out', env=env)
    assert proc.returncode == 2, proc.stderr
    assert 'ROS_DOMAIN_ID' not in proc.stderr
    assert str(missing) in proc.stderr


@pytest.mark.parametrize(
    ('text', 'reason'),
    [
        ((CONFIG / 'identify_model2.yaml').read_text(), 'a campaign file'),
        ('/**:\n  ros__parameters:\n    loop_rate_hz: 1024.0\n', 'no substructure section'),
    ],
    ids=['campaign', 'no-test'],
)
def test_a_file_that_names_no_test_is_not_run_with_a_default_one(tmp_path, text, reason):
    config = tmp_path / 'not_a_run.yaml'
    config.write_text(text)
    proc = run_rths('run', config, '--out', tmp_path / 'out')
    assert_one_line_refusal(proc, code=2, names=f'{config}: not an experiment file for rths run')
    assert reason in proc.stderr
    assert not (tmp_path / 'out').exists()


def test_a_design_file_of_an_unknown_type_is_refused(tmp_path):
    design = tmp_path / 'bogus.yaml'
    design.write_text('type: bogus\nrate_hz: 1024.0\nnum: [1.0]\nden: [1.0]\n')
    proc = run_rths('export', design, '--format', 'json', '--out', tmp_path / 'out')
    assert_one_line_refusal(proc, code=2, names=f"{design}: type: 'bogus' is not a compensator")
    assert 'type: file' in proc.stderr  # what a filter made elsewhere is
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('rate', ['-1024', '0', 'nan', 'fast'])
def test_a_design_at_a_rate_that_is_not_one_is_not_written(tmp_path, rate):
    out = tmp_path / 'design.yaml'
    proc = run_rths('design', '--type', 'none', '--rate', rate, '--out', out)
    assert_one_line_refusal(proc, code=2, names='argument --rate:')
    assert not out.exists()


def _bag_with_run_info(path: Path, run_info: str) -> Path:
    """A short finished run whose ``/rths/run_info`` message is ``run_info`` (raw text)."""
    from rths_msgs_py.contract import (
        TOPIC_COMMAND,
        TOPIC_DESIRED,
        TOPIC_MEASURED,
        TOPIC_RUN_INFO,
        TOPIC_RUN_STATE,
        LoopSample,
    )
    from rths_msgs_py.runtime.wire import encode_loop_sample
    from rths_substructure.recording.bag import TYPESTORE, BagRecorder

    string = TYPESTORE.types['std_msgs/msg/String']

    def text(data: str) -> bytes:
        return bytes(TYPESTORE.serialize_cdr(string(data=data), string.__msgtype__))

    bag = BagRecorder(path)
    t0 = 1_700_000_000_000_000_000
    bag.write(TOPIC_RUN_INFO, t0, text(run_info))
    for k in range(100):
        sample = encode_loop_sample(LoopSample(step=k, position=1e-3 * k), 1024.0)
        for topic in (TOPIC_DESIRED, TOPIC_COMMAND, TOPIC_MEASURED):
            bag.write(topic, t0 + 1000 * (k + 1), sample)
    bag.write(TOPIC_RUN_STATE, t0 + 10**9, text('{"state": "finished", "step": 100}'))
    bag.close()
    return path


GOOD_INFO = (
    '"mode": "tracking", "steps": 100, "pacing": "lockstep", "sampling": "tick", '
    '"signal": {"source": "blwn"}'
)


@pytest.mark.parametrize(
    ('run_info', 'names'),
    [
        ('{"rate_hz": 1024.0, "band_hz": [0, 20], ' + GOOD_INFO[:-1], '/rths/run_info at '),
        ('[1024.0]', 'must be a JSON object'),
        (
            '{"band_hz": [0, 20], ' + GOOD_INFO + '}',
            'rate_hz: must be a finite number, got nothing (missing)',
        ),
        (
            '{"rate_hz": "fast", "band_hz": [0, 20], ' + GOOD_INFO + '}',
            "rate_hz: must be a finite number, got 'fast'",
        ),
        (
            '{"rate_hz": -1024, "band_hz": [0, 20], ' + GOOD_INFO + '}',
            'rate_hz: must be > 0, got -1024',
        ),
        ('{"rate_hz": 1024.0, "band_hz": 20, ' + GOOD_INFO + '}', 'band_hz: must be a band'),
        ('{"rate_hz": 1024.0, "band_hz": [20, 0], ' + GOOD_INFO + '}', 'band_hz: must be a band'),
        (
            '{"rate_hz": 1024.0, "band_hz": [0, 20], ' + GOOD_INFO.replace('100', '"many"') + '}',
            "steps: must be a whole number >= 0, got 'many'",
        ),
    ],
    ids=[
        'not-json',
        'not-an-object',
        'no-rate',
        'rate-text',
        'rate-negative',
        'band-number',
        'band-reversed',
        'steps-text',
    ],
)
def test_a_malformed_run_description_names_its_field(tmp_path, run_info, names):
    bag = _bag_with_run_info(tmp_path / 'bag', run_info)
    assert_one_line_refusal(run_rths('analyze', str(bag)), code=2, names=names)


def test_the_well_formed_description_of_those_bags_is_analysed(tmp_path):
    """The control: the same bag with every field right is analysed (exit 0)."""
    bag = _bag_with_run_info(
        tmp_path / 'bag', '{"rate_hz": 1024.0, "band_hz": [0, 20], ' + GOOD_INFO + '}'
    )
    proc = run_rths('analyze', str(bag))
    assert proc.returncode == 0, proc.stderr
    assert 'finished, 100/100 steps' in proc.stdout


@pytest.mark.parametrize(
    ('content', 'names'),
    [
        (b'', 'bag_0.mcap: not an MCAP file (it is empty)'),
        (bytes(range(256)) * 20, 'bag_0.mcap: not an MCAP file (it does not begin with the MCAP'),
    ],
    ids=['empty', 'random-bytes'],
)
def test_a_bag_file_that_is_no_mcap_is_named(tmp_path, content, names):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(content)
    assert_one_line_refusal(run_rths('analyze', str(bag)), code=2, names=names)


def test_a_bag_file_that_is_a_folder_is_one_line(tmp_path):
    """What the system refuses to read is one line with the path (exit 1, as for --out)."""
    bag = tmp_path / 'bag'
    (bag / 'bag_0.mcap').mkdir(parents=True)
    proc = run_rths('analyze', str(bag))
    assert_one_line_refusal(proc, code=1, names='bag_0.mcap: Is a directory')


def test_a_design_too_large_for_the_memory_is_refused_before_it_starts():
    """A design the checks allow (n <= 2000, N <= 16384) can still need more memory than the
    machine has (mm at 2000 x 16384: more than 12 GiB when it was stopped): refused up front,
    by the solve's measured cost per tap and point, against the memory available."""
    import numpy as np

    from rths_compensator.design.fir_problem import (
        SOLVE_BYTES_PER_TAP_POINT,
        DesignError,
        FirProblem,
        check_solve_memory,
        solve_memory_bytes,
    )

    big = FirProblem(
        b_minus=np.array([-5.508e-5, 9.164e-5]),
        rate_hz=1024.0,
        n_taps=2000,
        fc_hz=32.0,
        scheme='mm',
        n_freq=16384,
    )
    need = solve_memory_bytes(big)
    assert need == SOLVE_BYTES_PER_TAP_POINT['mm'] * 2000 * 16384
    with pytest.raises(DesignError, match=r'2000 x 16384 \(mm\) needs about 17\.1 GiB') as err:
        check_solve_memory(big, available=16 * 2**30)
    assert 'of the 16.0 GiB available: lower n_taps or n_freq' in str(err.value)
    check_solve_memory(big, available=32 * 2**30)  # enough: no refusal
    with pytest.raises(DesignError, match='for 3 plants'):  # a robust set costs per member
        check_solve_memory(big, members=3, available=32 * 2**30)


def _lab_csv(path, bad: str):
    """A lab recording (time, desired, measured) with ``bad`` as the measurement on line 702."""
    import numpy as np

    t = np.arange(2000) / 1024.0
    desired = 0.005 * np.sin(2 * np.pi * t)
    measured = [repr(float(v)) for v in np.r_[0.0, desired[:-1]]]
    measured[700] = bad
    rows = [f'{float(a)!r},{float(b)!r},{c}' for a, b, c in zip(t, desired, measured, strict=True)]
    path.write_text('time,desired,measured\n' + '\n'.join(rows) + '\n')
    return path


@pytest.mark.parametrize(
    ('bad', 'said'),
    [
        ('1e300', 'is 1e+300, beyond +-1e+150'),
        ('inf', 'is infinite'),
        ('-1.7e308', 'is -1.7e+308, beyond'),
    ],
)
def test_a_lab_value_that_would_overflow_is_refused_with_its_column_and_line(tmp_path, bad, said):
    recording = _lab_csv(tmp_path / 'lab.csv', bad)
    json_out = tmp_path / 'a.json'
    proc = run_rths(
        'analyze', recording, '--desired', 'desired', '--measured', 'measured',
        '--time', 'time', '--json', json_out,
    )  # fmt: skip
    assert_one_line_refusal(proc, code=2, names=f"{recording}: 'measured' at line 702 {said}")
    assert not json_out.exists()


def test_a_ground_motion_value_that_would_overflow_is_refused_with_its_line(tmp_path):
    import yaml

    record = tmp_path / 'ground.csv'
    record.write_text('time_s,accel_g\n0.0,0.0\n0.02,0.01\n0.04,1.7e308\n0.06,0.0\n')
    doc = yaml.safe_load((CONFIG / 'rths_elcentro.yaml').read_text())
    sub = doc['substructure']['ros__parameters']
    sub['ground']['file'] = str(record)
    sub['structure']['frame_file'] = str(CONFIG / 'frames' / 'paper_frame.yaml')
    config = tmp_path / 'run.yaml'
    config.write_text(yaml.safe_dump(doc))
    proc = run_rths('run', config, '--out', tmp_path / 'out')
    assert_one_line_refusal(proc, code=2, names=f'{record}:4: column 2: 1.7e308 is beyond +-1e+150')
    assert not (tmp_path / 'out').exists()


def test_json_is_written_without_infinity_or_nan(tmp_path):
    """A figure that could not be computed is null: strict JSON readers take the file."""
    import json

    from rths_msgs_py.files import finite_json

    data = {'rmse': float('inf'), 'rows': [1.0, float('nan'), {'x': -float('inf')}], 'n': 3}
    assert finite_json(data) == {'rmse': None, 'rows': [1.0, None, {'x': None}], 'n': 3}
    recording = _lab_csv(tmp_path / 'lab.csv', '0.0')
    json_out = tmp_path / 'a.json'
    proc = run_rths(
        'analyze', recording, '--desired', 'desired', '--measured', 'measured',
        '--time', 'time', '--json', json_out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr

    def refuse(token: str) -> None:
        raise ValueError(token)

    json.loads(json_out.read_text(), parse_constant=refuse)  # no NaN / Infinity in it


@pytest.mark.parametrize(
    ('file', 'said'),
    [
        (CONFIG / 'models' / 'model2_identified.yaml', 'it is an identified model file'),
        ('design', 'it is a compensator design file'),
    ],
)
def test_a_model_or_design_file_given_to_rths_run_is_named_as_what_it_is(tmp_path, file, said):
    if file == 'design':
        file = tmp_path / 'design.yaml'
        proc = run_rths(
            'design', '--type', 'fir', '--scheme', 'ls', '--n', '50', '--fc', '20',
            '--model', CONFIG / 'models' / 'model2_identified.yaml', '--out', file,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    proc = run_rths('run', file, '--out', tmp_path / 'out')
    assert_one_line_refusal(proc, code=2, names=f'{file}: not an experiment file')
    assert said in proc.stderr
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('out', ['/proc/rths_out', '/sys/kernel/rths_out'])
def test_an_output_under_a_pseudo_filesystem_is_refused_naming_it(out):
    proc = run_rths('run', TRACKING, '--out', out)
    assert_one_line_refusal(proc, code=2, names=f'--out: {out}: /')
    assert 'pseudo-filesystem' in proc.stderr


class _FieldError(ValueError):
    pass


@pytest.mark.parametrize(
    ('value', 'bounds', 'message'),
    [
        (True, {}, 'f.k: must be a finite number, got True'),
        ('3', {}, "f.k: must be a finite number, got '3'"),
        (float('nan'), {}, 'f.k: must be a finite number, got nan'),
        (None, {}, 'f.k: must be a finite number, got None'),
        (0.0, {'minimum': 0.0, 'above': True}, 'f.k: must be > 0, got 0.0'),
        (-1, {'minimum': 0.0}, 'f.k: must be >= 0, got -1'),
    ],
)
def test_a_number_field_names_the_field_and_the_bound(value, bounds, message):
    from rths_msgs_py.files import number_field

    with pytest.raises(_FieldError) as refused:
        number_field({'k': value}, 'k', where='f', error=_FieldError, **bounds)
    assert str(refused.value) == message
    assert number_field({'k': 0}, 'k', where='f', error=_FieldError, minimum=0.0) == 0.0
    assert number_field({'k': -2.5}, 'k', where='f', error=_FieldError) == -2.5


def test_flag_and_mapping_fields_name_the_field():
    from rths_msgs_py.files import flag_field, mapping_field

    assert flag_field({}, 'rigid', where='frame.slab', error=_FieldError, default=True) is True
    with pytest.raises(_FieldError, match=r"^frame.slab.rigid: expected true or false, got 'yes'$"):
        flag_field({'rigid': 'yes'}, 'rigid', where='frame.slab', error=_FieldError, default=False)
    assert mapping_field({'m': {'a': 1}}, 'm', where='frame', error=_FieldError) == {'a': 1}
    for bad in ({}, {'m': {}}, {'m': [1]}):
        with pytest.raises(_FieldError, match=r'^frame.m: expected a mapping$'):
            mapping_field(bad, 'm', where='frame', error=_FieldError)
