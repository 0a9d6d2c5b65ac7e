"""The fast identification (tall-skinny QR, batched filtering, processes) against plain references.

The data: a few short records of Model #2 (4th order), discretised at 512 Hz and driven by
low-passed noise, with 2 % white noise on the output; the records differ in length, so that
the batched filter pads and the last leaves are partial. The references are written out here
the plain way: the regressors by ``numpy.column_stack``, ``numpy.linalg.lstsq`` for every
model and every Steiglitz-McBride iteration, each record filtered on its own, and the
iteration's stopping rule as it was.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from rths_compensator.identification import arx_fit
from rths_compensator.identification.arx_fit import (
    IdentificationError,
    IoRecord,
    fit_all,
    fit_one,
    identify,
    naive_fit_all,
    naive_steiglitz_mcbride,
    refine_all,
    regressors,
    score_bic,
    steiglitz_mcbride,
    triangle,
)
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.models.plants import MODEL_2, discretise

RATE = 512.0
MAX_ORDER = 5
PLANT = discretise(MODEL_2, rate_hz=RATE).as_arx()
Models = dict[tuple[int, int], ArxModel]


def plant_records(lengths: list[int], *, seed: int) -> list[IoRecord]:
    """Records of the plant driven by noise low-passed at 100 Hz, 2 % output noise."""
    rng = np.random.default_rng(seed)
    input_filter = butter(4, 100.0, fs=RATE)
    out = []
    for i, n in enumerate(lengths):
        u = 0.01 * lfilter(*input_filter, rng.standard_normal(n))
        y = lfilter(PLANT.b, PLANT.a, u)
        y = y + 0.02 * np.std(y) * rng.standard_normal(n)
        out.append(IoRecord(u=u, y=y, rate_hz=RATE, label=str(i)))
    return out


def coefficients(model: ArxModel) -> np.ndarray:
    return np.r_[model.a, model.b]


def lagged(u: np.ndarray, y: np.ndarray, *, na: int, nb: int, start: int) -> np.ndarray:
    """Rows ``[-y(t-1) .. -y(t-na), u(t) .. u(t-nb+1), y(t)]`` for ``t >= start``."""
    n = y.size
    cols = [-y[start - i : n - i] for i in range(1, na + 1)]
    cols += [u[start - j : n - j] for j in range(nb)]
    return np.column_stack([*cols, y[start:]])


def lstsq_fit(
    signals: list[tuple[np.ndarray, np.ndarray]], *, na: int, nb: int, start: int
) -> ArxModel:
    phi = np.vstack([lagged(u, y, na=na, nb=nb, start=start) for u, y in signals])
    theta = np.linalg.lstsq(phi[:, :-1], phi[:, -1], rcond=None)[0]
    return ArxModel(a=np.r_[1.0, theta[:na]], b=theta[na:], rate_hz=RATE)


def plain_steiglitz_mcbride(records: list[IoRecord], start: ArxModel) -> ArxModel:
    """The iteration as it was: 30 at most, stop below a change of 1e-9, or before instability."""
    model, theta = start, coefficients(start)[1:]
    for _ in range(30):
        if not model.is_stable:
            break
        filtered = [(lfilter([1.0], model.a, r.u), lfilter([1.0], model.a, r.y)) for r in records]
        first = max(start.na, start.nb - 1)
        candidate = lstsq_fit(filtered, na=start.na, nb=start.nb, start=first)
        if not candidate.is_stable:
            break
        new_theta = coefficients(candidate)[1:]
        model = candidate
        change = np.linalg.norm(new_theta - theta) / max(np.linalg.norm(new_theta), 1e-300)
        theta = new_theta
        if change < 1e-9:
            break
    return model


def assert_same_models(models: Models, reference: Models, *, rtol: float) -> None:
    """The same orders, and every coefficient within ``rtol`` (relative) of the reference."""
    assert sorted(models) == sorted(reference)
    for key in sorted(reference):
        np.testing.assert_allclose(
            coefficients(models[key]), coefficients(reference[key]), rtol=rtol, atol=0, err_msg=key
        )


@pytest.fixture(scope='module')
def estimation() -> list[IoRecord]:
    return plant_records([1024, 900, 1150], seed=1)


@pytest.fixture(scope='module')
def validation() -> list[IoRecord]:
    return plant_records([1024, 1100, 950, 1024], seed=2)


ORDERS = [(na, nb) for na in range(1, MAX_ORDER + 1) for nb in range(1, MAX_ORDER + 1)]


@pytest.fixture(scope='module')
def reference_starts(estimation: list[IoRecord]) -> Models:
    """The ARX fits by lstsq, all on the rows of the largest orders."""
    signals = [(r.u, r.y) for r in estimation]
    start = max(MAX_ORDER, MAX_ORDER - 1)
    return {(na, nb): lstsq_fit(signals, na=na, nb=nb, start=start) for na, nb in ORDERS}


@pytest.fixture(scope='module')
def reference_models(estimation: list[IoRecord], reference_starts: Models) -> Models:
    """Steiglitz-McBride, the plain iteration, from the lstsq ARX fits."""
    return {k: plain_steiglitz_mcbride(estimation, m) for k, m in reference_starts.items()}


def test_regressors_are_the_lagged_signals_in_fortran_order() -> None:
    rng = np.random.default_rng(3)
    u, y = rng.standard_normal(50), rng.standard_normal(50)
    phi = regressors(u, y, max_na=3, max_nb=5)
    np.testing.assert_array_equal(phi, lagged(u, y, na=3, nb=5, start=4))  # max(na, nb - 1)
    assert phi.flags.f_contiguous


@pytest.mark.parametrize('leaf_elements', [64, 600, arx_fit.LEAF_ELEMENTS])
@pytest.mark.parametrize(('na', 'nb'), [(1, 1), (4, 4), (2, 5), (5, 2)])
def test_the_triangle_is_the_qr_of_all_the_stacked_regressors(
    estimation: list[IoRecord],
    monkeypatch: pytest.MonkeyPatch,
    leaf_elements: int,
    na: int,
    nb: int,
) -> None:
    """Any leaf size (64: leaves of a few rows and a tree of levels): R as numpy's QR gives it.

    R is unique up to the signs of its rows; compared row by row against each column's norm.
    """
    monkeypatch.setattr(arx_fit, 'LEAF_ELEMENTS', leaf_elements)
    r = triangle([(rec.u, rec.y) for rec in estimation], na=na, nb=nb)
    stacked = np.vstack([regressors(rec.u, rec.y, max_na=na, max_nb=nb) for rec in estimation])
    expected = np.linalg.qr(stacked, mode='r')
    assert r.shape == expected.shape == (na + nb + 1, na + nb + 1)
    np.testing.assert_array_equal(r, np.triu(r))
    signs = np.sign(np.diag(r)) * np.sign(np.diag(expected))
    scale = np.linalg.norm(stacked, axis=0)
    np.testing.assert_allclose(signs[:, None] * r / scale, expected / scale, rtol=0, atol=1e-13)


def test_fit_all_and_fit_one_are_the_least_squares_fits(
    estimation: list[IoRecord], reference_starts: Models
) -> None:
    """``fit_all`` (rows from the largest orders' start) and ``fit_one`` (from its own)."""
    fitted = fit_all(estimation, max_na=MAX_ORDER, max_nb=MAX_ORDER)
    assert_same_models(fitted, reference_starts, rtol=1e-9)
    signals = [(r.u, r.y) for r in estimation]
    for na, nb in ORDERS:
        alone = lstsq_fit(signals, na=na, nb=nb, start=max(na, nb - 1))
        assert_same_models(
            {(na, nb): fit_one(estimation, na=na, nb=nb)}, {(na, nb): alone}, rtol=1e-9
        )
    naive = naive_fit_all(estimation, orders=ORDERS, max_na=MAX_ORDER, max_nb=MAX_ORDER)
    assert_same_models(naive, reference_starts, rtol=1e-12)  # the benchmark's baseline


def test_steiglitz_mcbride_is_the_plain_iteration(
    estimation: list[IoRecord], reference_starts: Models, reference_models: Models
) -> None:
    """Every model's refinement ends on the reference's iterate, to 1e-9."""
    starts = fit_all(estimation, max_na=MAX_ORDER, max_nb=MAX_ORDER)
    refined = {key: steiglitz_mcbride(estimation, m) for key, m in starts.items()}
    assert_same_models(refined, reference_models, rtol=1e-9)
    # the refinement moved the models (the references are not the starts)
    assert (
        max(np.max(np.abs(coefficients(refined[k]) / coefficients(starts[k]) - 1)) for k in starts)
        > 1e-3
    )
    # the benchmark's baseline is the same iteration
    naive = {k: naive_steiglitz_mcbride(estimation, m) for k, m in reference_starts.items()}
    assert_same_models(naive, reference_models, rtol=1e-9)


def test_identify_picks_as_the_plain_reference_does(
    estimation: list[IoRecord], validation: list[IoRecord], reference_models: Models
) -> None:
    """The same models, BIC ranking of every validation record, winners and identified model."""
    result = identify(
        estimation,
        validation,
        max_na=MAX_ORDER,
        max_nb=MAX_ORDER,
        estimator='steiglitz_mcbride',
    )
    assert_same_models(result.models, reference_models, rtol=1e-9)
    bic = score_bic(reference_models, validation, max_na=MAX_ORDER, max_nb=MAX_ORDER)
    assert np.all(np.isfinite(bic))
    for s in range(len(validation)):
        np.testing.assert_array_equal(
            np.argsort(result.bic[s], axis=None), np.argsort(bic[s], axis=None)
        )
    winners = [tuple(int(i) + 1 for i in np.unravel_index(np.argmin(b), b.shape)) for b in bic]
    counts = Counter(winners)
    best = min(counts, key=lambda k: (-counts[k], k[0] + k[1], k))
    assert result.winners == winners
    assert result.best == best
    assert result.best[0] >= 2  # the plant's resonance is there


def test_worker_processes_give_the_very_same_models(estimation: list[IoRecord]) -> None:
    starts = fit_all(estimation, max_na=MAX_ORDER, max_nb=MAX_ORDER)
    one = refine_all(estimation, starts, workers=1)
    two = refine_all(estimation, starts, workers=2)
    assert list(one) == list(two) == sorted(starts)
    for key in starts:
        np.testing.assert_array_equal(coefficients(one[key]), coefficients(two[key]))


FORKED_REFINEMENT = """
import pickle, sys, threading
from rths_compensator.identification.arx_fit import refine_all
records, starts = pickle.load(sys.stdin.buffer)
assert threading.active_count() == 1  # so the workers are forked
sys.stdout.buffer.write(pickle.dumps(refine_all(records, starts, workers=2)))
"""


def test_workers_forked_from_a_script_without_a_main_guard_give_the_same_models(
    estimation: list[IoRecord], tmp_path
) -> None:
    """A process with no other thread forks its workers: a plain script needs no main guard
    (spawned workers would import the script again, and fail on its top level)."""
    import pickle
    import subprocess
    import sys

    script = tmp_path / 'refine.py'
    script.write_text(FORKED_REFINEMENT)
    starts = fit_all(estimation, max_na=3, max_nb=3)
    done = subprocess.run(
        [sys.executable, str(script)],
        input=pickle.dumps((estimation, starts)),
        capture_output=True,
        check=True,
        timeout=120,
    )
    forked = pickle.loads(done.stdout)  # noqa: S301 - the test's own subprocess wrote it
    serial = refine_all(estimation, starts, workers=1)
    assert list(forked) == list(serial) == sorted(starts)
    for key in starts:
        np.testing.assert_array_equal(coefficients(forked[key]), coefficients(serial[key]))


def test_a_worker_runs_blas_on_one_thread_ignores_ctrl_c_and_ends_on_sigterm(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import signal

    from rths_compensator.identification.worker_pool import worker_pool
    from rths_msgs_py.blas import blas_threads, limit_blas_threads

    monkeypatch.setenv('OPENBLAS_NUM_THREADS', '2')  # a spawned worker's BLAS starts on two
    back = limit_blas_threads(2)
    try:
        before = blas_threads()
        # numpy (and its BLAS) imported in the worker before it starts, as its records bring it
        with worker_pool(1, shared=np.zeros(1)) as pool:
            threads = pool.submit(blas_threads).result()
            assert threads
            assert threads == [1] * len(threads)
            assert pool.submit(signal.getsignal, signal.SIGINT).result() == signal.SIG_IGN
            assert pool.submit(signal.getsignal, signal.SIGTERM).result() == signal.SIG_DFL
        assert blas_threads() == before  # this process's own unchanged
    finally:
        back()


def test_an_identification_started_is_the_identification(
    estimation: list[IoRecord], validation: list[IoRecord]
) -> None:
    """Work done while the refinements run changes nothing of the result."""
    settings = {'max_na': MAX_ORDER, 'max_nb': MAX_ORDER, 'estimator': 'steiglitz_mcbride'}
    with arx_fit.Identification(estimation, validation, **settings, workers=2) as pending:
        meanwhile = identify(estimation, validation, **settings, workers=1)
        started = pending.result()
    assert started.best == meanwhile.best
    assert started.winners == meanwhile.winners
    np.testing.assert_array_equal(started.bic, meanwhile.bic)


def test_an_identification_refuses_an_unknown_criterion_before_it_fits(
    estimation: list[IoRecord], validation: list[IoRecord]
) -> None:
    with pytest.raises(IdentificationError, match='criterion: must be one of'):
        arx_fit.Identification(estimation, validation, criterion='aic')


def test_a_record_too_short_for_the_orders_is_refused(estimation: list[IoRecord]) -> None:
    short = IoRecord(u=estimation[0].u[:9], y=estimation[0].y[:9], rate_hz=RATE)
    with pytest.raises(IdentificationError, match='a record of 9 samples is too short'):
        fit_one([*estimation, short], na=4, nb=5)


def test_the_worker_count_is_the_cores_or_rths_workers_and_one_in_a_daemonic_process(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A daemonic process (a pool's worker, a Dask worker's) may not start processes."""
    import multiprocessing
    import os

    from rths_compensator.identification.worker_pool import WorkerCountError, worker_count

    monkeypatch.delenv('RTHS_WORKERS', raising=False)
    assert worker_count() == len(os.sched_getaffinity(0))
    assert worker_count(3) == 3
    monkeypatch.setenv('RTHS_WORKERS', '5')
    assert worker_count() == 5
    assert worker_count(2) == 2  # asked for by the caller
    for bad in ('0', 'two', '1.5'):
        monkeypatch.setenv('RTHS_WORKERS', bad)
        with pytest.raises(
            WorkerCountError,
            match=f"RTHS_WORKERS: must be a whole number of at least 1, got '{bad}'",
        ):
            worker_count()
    monkeypatch.delenv('RTHS_WORKERS')
    with multiprocessing.get_context('spawn').Pool(1) as pool:
        assert pool.apply(worker_count, (2,)) == 1
