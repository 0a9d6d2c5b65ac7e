"""Designs out: a compensator design exported to mat, csv, json and C, read back and run.

The C export is compiled with the system C compiler and run on band-limited white noise; its
output is compared with :func:`scipy.signal.lfilter` on the design's coefficients.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from scipy.signal import lfilter

from rths_compensator.design.compensator_design import CompensatorDesign, read_design, write_design
from rths_compensator.design.export import (
    DEFAULT_NAME,
    ExportError,
    check_c_name,
    export_design,
    read_design_file,
)
from rths_compensator.registry import CompensatorSpec, build_design
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

from helpers import CONFIG, run_rths

RATE_HZ = 1024.0
MODEL = CONFIG / 'models' / 'model2_identified.yaml'
N_SAMPLES = 10_000
C_TOLERANCE = 1e-12
"""The C filter's error, relative to ``max |y|``."""


@pytest.fixture(scope='module')
def fir() -> CompensatorDesign:
    spec = CompensatorSpec.of('fir', model_file=str(MODEL), n_taps=50, fc_hz=32.0)
    return build_design(spec, rate_hz=RATE_HZ)


@pytest.fixture(scope='module')
def npz() -> CompensatorDesign:
    return build_design(CompensatorSpec.of('npz_ignore', model_file=str(MODEL)), rate_hz=RATE_HZ)


@pytest.fixture(scope='module')
def sample() -> CompensatorDesign:
    """The vRTHS sample controller: a lead feedforward and a PI feedback filter."""
    return build_design(CompensatorSpec.of('sample'), rate_hz=RATE_HZ)


@pytest.fixture(scope='module')
def unnormalised() -> CompensatorDesign:
    """A stable IIR whose ``den[0]`` is not 1 (the C export divides by it)."""
    return CompensatorDesign(
        type='file',
        rate_hz=RATE_HZ,
        num=np.array([0.3, 0.2, -0.05]),
        den=np.array([2.0, -0.5, 0.1, 0.03]),
    )


@pytest.fixture(scope='module')
def noise() -> np.ndarray:
    """10 000 samples of BLWN 0-64 Hz, not faded out (the filters' state ends non-zero)."""
    sig = BandLimitedWhiteNoise(
        bandwidth_hz=64.0, peak_m=0.01, duration_s=N_SAMPLES / RATE_HZ, taper_s=0.0, seed=7
    )
    x = sig.generate(RATE_HZ)
    assert x.size == N_SAMPLES
    return x


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return np.pad(a, (0, n - a.size))


# -- mat -------------------------------------------------------------------------------------


@pytest.mark.parametrize('kind', ['fir', 'npz', 'sample'])
def test_mat_reads_back_the_same_coefficients(kind, request, tmp_path):
    design: CompensatorDesign = request.getfixturevalue(kind)
    path = tmp_path / 'comp.mat'
    assert export_design(design, fmt='mat', out=path) == [path]
    mat = scipy.io.loadmat(path)
    n = max(design.num.size, design.den.size)
    numerator, denominator = mat['Numerator'], mat['Denominator']
    assert numerator.shape == denominator.shape == (1, n)  # row vectors of one length
    assert np.array_equal(numerator[0], _pad(design.num, n))
    assert np.array_equal(denominator[0], _pad(design.den, n))
    assert mat['Ts'][0, 0] == 1.0 / RATE_HZ
    assert mat['rate_hz'][0, 0] == RATE_HZ
    assert str(mat['type'][0]) == design.type
    # the same vectors in descending powers of z (Discrete Transfer Fcn) are the same G (to
    # rounding: the FIR's coefficients reach 1e4 where |G| is about 1)
    f = np.array([0.5, 7.0, 31.0, 200.0])
    z = np.exp(2j * np.pi * f / RATE_HZ)
    descending = np.polyval(numerator[0], z) / np.polyval(denominator[0], z)
    expected = design.frequency_response(f)
    assert np.max(np.abs(descending - expected) / np.abs(expected)) < 1e-10
    if kind == 'fir':
        assert np.array_equal(mat['taps'][0], np.asarray(design.report['h']))
        assert mat['taps'].size == 50
    else:
        assert 'taps' not in mat
    if kind == 'sample':
        m = max(design.feedback_num.size, design.feedback_den.size)
        assert np.array_equal(mat['FeedbackNumerator'][0], _pad(design.feedback_num, m))
        assert np.array_equal(mat['FeedbackDenominator'][0], _pad(design.feedback_den, m))
        assert np.array_equal(mat['FeedbackDenominator'][0], [1.0, -1.0])  # the PI's integrator
    else:
        assert 'FeedbackNumerator' not in mat


# -- csv and json ----------------------------------------------------------------------------


def _read_csv(path: Path) -> tuple[list[str], dict[str, list[tuple[int, float]]]]:
    with path.open(newline='', encoding='utf-8') as handle:
        reader = csv.reader(handle)
        header = next(reader)
        arrays: dict[str, list[tuple[int, float]]] = {}
        for array, index, value in reader:
            arrays.setdefault(array, []).append((int(index), float(value)))
    return header, arrays


@pytest.mark.parametrize('kind', ['fir', 'npz', 'sample'])
def test_csv_reads_back_exactly(kind, request, tmp_path):
    design: CompensatorDesign = request.getfixturevalue(kind)
    path = tmp_path / 'comp.csv'
    export_design(design, fmt='csv', out=path)
    header, arrays = _read_csv(path)
    assert header == ['array', 'index', 'value']
    assert arrays['Ts'] == [(0, 1.0 / RATE_HZ)]
    assert arrays['rate_hz'] == [(0, RATE_HZ)]
    expected = {'num': design.num, 'den': design.den}
    if kind == 'fir':
        expected['taps'] = np.asarray(design.report['h'])
    if kind == 'sample':
        expected |= {'feedback_num': design.feedback_num, 'feedback_den': design.feedback_den}
    assert set(arrays) == {'Ts', 'rate_hz', *expected}
    for name, values in expected.items():
        indices, read = zip(*arrays[name], strict=True)
        assert list(indices) == list(range(values.size))
        assert np.array_equal(read, values), name


@pytest.mark.parametrize('kind', ['fir', 'npz', 'sample'])
def test_json_reads_back_exactly(kind, request, tmp_path):
    design: CompensatorDesign = request.getfixturevalue(kind)
    path = tmp_path / 'comp.json'
    export_design(design, fmt='json', out=path)
    doc = json.loads(path.read_text(encoding='utf-8'))
    assert doc['type'] == design.type
    assert doc['rate_hz'] == RATE_HZ
    assert doc['Ts'] == 1.0 / RATE_HZ
    assert np.array_equal(doc['num'], design.num)
    assert np.array_equal(doc['den'], design.den)
    assert ('taps' in doc) == (kind == 'fir')
    assert ('feedback_num' in doc) == (kind == 'sample')
    if kind == 'fir':
        assert doc['taps'] == design.report['h']
        assert doc['parameters']['n_taps'] == 50
    if kind == 'sample':
        assert np.array_equal(doc['feedback_num'], design.feedback_num)
        assert np.array_equal(doc['feedback_den'], design.feedback_den)
    scalars = {k: v for k, v in design.report.items() if isinstance(v, (int, float, str))}
    assert doc['report'] == scalars  # every scalar figure, exactly, and nothing else
    if kind != 'sample':
        assert doc['report']['noise_gain'] == design.report['noise_gain'] > 0


# -- C ---------------------------------------------------------------------------------------

DRIVER = r"""
#include <stdio.h>
#include <string.h>
#include "NAME.h"

#define N 10000
static double x[N];
static double m[N];

static void run(NAME_state *s, NAME_feedback_state *fb)
{
    int k;
    (void)fb;
    for (k = 0; k < N; ++k) {
        printf("%.17g\n", FILTER);
    }
}

int main(int argc, char **argv)
{
    NAME_state s;
    NAME_feedback_state fb;
    FILE *in = fopen(argv[1], "r");
    int k;
    (void)argc;
    for (k = 0; k < N; ++k) {
        if (fscanf(in, "%lf %lf", &x[k], &m[k]) != 2) {
            return 1;
        }
    }
    fclose(in);
    memset(&s, 0x7f, sizeof s); /* garbage: reset must clear it */
    memset(&fb, 0x7f, sizeof fb);
    NAME_reset(&s);
    RESET_FB;
    run(&s, &fb); /* pass 1 */
    NAME_reset(&s);
    RESET_FB;
    run(&s, &fb); /* pass 2: after reset, the same */
    run(&s, &fb); /* pass 3: no reset, the state pass 2 left */
    return 0;
}
"""


def _compiler() -> str:
    cc = shutil.which('cc') or shutil.which('gcc')
    if cc is None:
        pytest.skip('no C compiler (cc or gcc) on PATH to compile the C export with')
    return cc


def _run_c(
    design: CompensatorDesign, x: np.ndarray, folder: Path, *, name: str = DEFAULT_NAME
) -> tuple[np.ndarray, ...]:
    """Export ``design`` to C, compile it with a driver, run it on ``x``: the three passes.

    With a feedback filter the driver runs ``feedback(G(x) - m)`` with ``m = x / 2`` reversed
    as the measurement.
    """
    cc = _compiler()
    written = export_design(design, fmt='c', out=folder, name=name)
    assert written == [folder / f'{name}.h', folder / f'{name}.c']
    driver = DRIVER
    if design.has_feedback:
        driver = driver.replace(
            'FILTER', 'NAME_feedback_step(fb, NAME_step(s, x[k]) - m[k])'
        ).replace('RESET_FB', 'NAME_feedback_reset(&fb)')
    else:
        driver = (
            driver.replace('FILTER', 'NAME_step(s, x[k])')
            .replace('RESET_FB', '(void)fb')
            .replace('NAME_feedback_state *fb', 'void *fb')
            .replace('NAME_feedback_state fb', 'int fb')
        )
    (folder / 'driver.c').write_text(driver.replace('NAME', name), encoding='utf-8')
    measured = x[::-1] / 2
    (folder / 'input.txt').write_text(
        ''.join(f'{float(a)!r} {float(b)!r}\n' for a, b in zip(x, measured, strict=True)),
        encoding='utf-8',
    )
    exe = folder / 'driver'
    build = subprocess.run(
        [cc, '-std=c99', '-O2', '-Wall', '-Wextra', '-pedantic', '-Werror', '-Wshadow',
         '-o', str(exe), str(folder / 'driver.c'), str(folder / f'{name}.c')],
        capture_output=True, text=True, check=False, timeout=120,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    run = subprocess.run(
        [str(exe), str(folder / 'input.txt')],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    y = np.array([float(v) for v in run.stdout.split()])
    assert y.size == 3 * N_SAMPLES
    return y[:N_SAMPLES], y[N_SAMPLES : 2 * N_SAMPLES], y[2 * N_SAMPLES :]


def _reference(design: CompensatorDesign, x: np.ndarray) -> np.ndarray:
    y = lfilter(design.num, design.den, x)
    if design.has_feedback:
        y = lfilter(design.feedback_num, design.feedback_den, y - x[::-1] / 2)
    return y


def _relative_error(y: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(y - ref)) / np.max(np.abs(ref)))


@pytest.mark.parametrize('kind', ['fir', 'npz', 'unnormalised', 'sample'])
def test_c_filter_equals_lfilter_and_reset_restores_rest(kind, request, tmp_path, noise):
    design: CompensatorDesign = request.getfixturevalue(kind)
    first, second, third = _run_c(design, noise, tmp_path)
    ref = _reference(design, noise)
    error = _relative_error(first, ref)
    print(f'{kind}: C vs lfilter, max |error| / max |y| = {error:.3g}')
    assert error < C_TOLERANCE
    assert np.array_equal(first, second)  # reset restored the state at rest
    # without a reset the state pass 2 left (non-zero: the input is not faded out) shows
    assert _relative_error(third, ref) > 1e-6


def _c_array(source: str, name: str) -> np.ndarray:
    match = re.search(rf'static const double {name}\[(\d+)\] = \{{(.*?)\}};', source, re.S)
    assert match, name
    values = [float(v) for v in match.group(2).split(',') if v.strip()]
    assert len(values) == int(match.group(1))
    return np.array(values)


@pytest.mark.parametrize('kind', ['fir', 'unnormalised', 'sample'])
def test_c_coefficients_are_printed_exactly_divided_by_den0(kind, request, tmp_path):
    design: CompensatorDesign = request.getfixturevalue(kind)
    export_design(design, fmt='c', out=tmp_path)
    source = (tmp_path / 'rths_compensator.c').read_text(encoding='utf-8')
    header = (tmp_path / 'rths_compensator.h').read_text(encoding='utf-8')
    n = max(design.num.size, design.den.size)
    b = _c_array(source, 'rths_compensator_b')
    a = _c_array(source, 'rths_compensator_a')
    assert np.array_equal(b, _pad(design.num / design.den[0], n))
    assert np.array_equal(a, _pad(design.den / design.den[0], n))
    assert a[0] == 1.0
    assert f'#define RTHS_COMPENSATOR_ORDER {n - 1}\n' in header
    assert 'void rths_compensator_reset(rths_compensator_state *s);' in header
    assert 'double rths_compensator_step(rths_compensator_state *s, double x);' in header
    assert 'malloc' not in source
    if kind == 'unnormalised':
        assert np.array_equal(b, [0.15, 0.1, -0.025, 0.0])
    if kind == 'sample':
        assert np.array_equal(_c_array(source, 'rths_compensator_feedback_a'), [1.0, -1.0])
        assert 'rths_compensator_feedback_step(rths_compensator_feedback_state *s' in header


def test_name_changes_the_prefix(fir, tmp_path, noise):
    first, _, _ = _run_c(fir, noise, tmp_path, name='lab_ff2')
    assert sorted(p.name for p in tmp_path.glob('lab_ff2.*')) == ['lab_ff2.c', 'lab_ff2.h']
    assert not (tmp_path / 'rths_compensator.h').exists()
    header = (tmp_path / 'lab_ff2.h').read_text(encoding='utf-8')
    assert 'double lab_ff2_step(lab_ff2_state *s, double x);' in header
    assert '#ifndef LAB_FF2_H' in header
    assert _relative_error(first, _reference(fir, noise)) < C_TOLERANCE


@pytest.mark.parametrize('bad', ['1abc', 'lab-ff', 'my name', 'int', '_lab', '', 'a.b'])
def test_a_name_that_is_not_a_c_identifier_is_refused(bad, fir, tmp_path):
    with pytest.raises(ExportError, match='--name'):
        export_design(fir, fmt='c', out=tmp_path, name=bad)
    assert not list(tmp_path.iterdir())  # nothing written
    assert check_c_name('Lab_FF_2') == 'Lab_FF_2'


def test_unknown_format_and_bad_targets_are_refused(fir, tmp_path):
    with pytest.raises(ExportError, match='--format'):
        export_design(fir, fmt='xlsx', out=tmp_path / 'comp.xlsx')
    with pytest.raises(ExportError, match='is a folder'):
        export_design(fir, fmt='json', out=tmp_path)
    blocker = tmp_path / 'file'
    blocker.write_text('')
    with pytest.raises(ExportError, match='cannot write'):
        export_design(fir, fmt='csv', out=blocker / 'comp.csv')
    with pytest.raises(ExportError, match='is a file'):
        export_design(fir, fmt='c', out=blocker)


def test_read_design_file_takes_the_rate_it_states(tmp_path):
    design = build_design(CompensatorSpec.of('sample'), rate_hz=4096.0)
    write_design(tmp_path / 'comp.yaml', design)
    read = read_design_file(tmp_path / 'comp.yaml')
    assert read.rate_hz == 4096.0
    assert np.array_equal(read.feedback_num, design.feedback_num)
    assert np.array_equal(read.num, design.num)


# -- the CLI ---------------------------------------------------------------------------------


def _one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert 'error:' in lines[0]
    assert 'Traceback' not in result.stderr
    return lines[0]


def test_rths_design_export_json_and_rths_export_mat(tmp_path):
    comp = tmp_path / 'comp.yaml'
    result = run_rths(
        'design', '--type', 'fir', '--model', MODEL, '--n', '50', '--fc', '32',
        '--out', comp, '--export', 'json',
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert f'export: {tmp_path / "comp.json"}' in result.stdout
    design = read_design(comp, rate_hz=RATE_HZ)
    doc = json.loads((tmp_path / 'comp.json').read_text(encoding='utf-8'))
    assert np.array_equal(doc['num'], design.num)
    assert doc['taps'] == design.report['h']
    assert len(doc['taps']) == 50

    result = run_rths('export', comp, '--format', 'mat')
    assert result.returncode == 0, result.stderr
    mat = scipy.io.loadmat(tmp_path / 'comp.mat')
    n = max(design.num.size, design.den.size)
    assert np.array_equal(mat['Numerator'][0], _pad(design.num, n))
    assert np.array_equal(mat['Denominator'][0], _pad(design.den, n))
    assert mat['Ts'][0, 0] == 1.0 / RATE_HZ

    out = tmp_path / 'lab'
    result = run_rths('export', comp, '--format', 'c', '--name', 'lab_ff', '--out', out)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ['lab_ff.c', 'lab_ff.h']
    b = _c_array((out / 'lab_ff.c').read_text(encoding='utf-8'), 'lab_ff_b')
    assert np.array_equal(b, _pad(design.num / design.den[0], n))


def test_rths_design_export_c_writes_beside_the_design_file(tmp_path):
    comp = tmp_path / 'designs' / 'npz.yaml'
    result = run_rths(
        'design', '--type', 'npz_ignore', '--model', MODEL, '--out', comp,
        '--export', 'c', '--name', 'npz_ff',
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in comp.parent.iterdir()) == ['npz.yaml', 'npz_ff.c', 'npz_ff.h']


def test_rths_export_refuses_bad_input_in_one_line(tmp_path, npz):
    comp = tmp_path / 'comp.yaml'
    write_design(comp, npz)
    assert 'xls' in _one_error_line(run_rths('export', comp, '--format', 'xls'))
    missing = _one_error_line(run_rths('export', tmp_path / 'nope.yaml', '--format', 'mat'))
    assert missing.startswith('error: ')
    assert 'nope.yaml' in missing
    assert '--name' in _one_error_line(
        run_rths('export', comp, '--format', 'c', '--name', 'bad-name')
    )
    assert '--name' in _one_error_line(run_rths('export', comp, '--format', 'csv', '--name', 'x'))
    assert 'is a folder' in _one_error_line(
        run_rths('export', comp, '--format', 'json', '--out', tmp_path)
    )
    assert 'overwrite' in _one_error_line(
        run_rths('export', comp, '--format', 'json', '--out', comp)
    )
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    assert f'--out: {blocker / "c.csv"}: {blocker} is a file, not a folder' in _one_error_line(
        run_rths('export', comp, '--format', 'csv', '--out', blocker / 'c.csv')
    )  # checked by rths before the export starts
    bad = tmp_path / 'bad.yaml'
    bad.write_text('type: file\nrate_hz: 1024\nnum: [1.0]\nden: [1.0, -1.5]\n')
    assert 'unstable' in _one_error_line(run_rths('export', bad, '--format', 'csv'))
    assert not (tmp_path / 'bad.csv').exists()
    # design with a bad --export: refused by the parser before anything is designed
    assert 'xls' in _one_error_line(
        run_rths('design', '--type', 'sample', '--out', tmp_path / 's.yaml', '--export', 'xls')
    )
    assert not (tmp_path / 's.yaml').exists()


@pytest.mark.skipif(os.geteuid() == 0, reason='root writes to a read-only folder')
def test_rths_export_to_a_read_only_folder_is_one_line(tmp_path, npz):
    comp = tmp_path / 'comp.yaml'
    write_design(comp, npz)
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        line = _one_error_line(
            run_rths('export', comp, '--format', 'csv', '--out', locked / 'c.csv')
        )
    finally:
        locked.chmod(0o700)
    assert 'cannot write' in line
