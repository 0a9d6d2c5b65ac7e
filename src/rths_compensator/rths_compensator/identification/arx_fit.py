"""ARX identification of the plant, model selection by BIC, and the model file (Section 4.2).

The ARX model of Eq. 4, with the direct-feedthrough term ``b1 u(t)``:

    y(t) + a_1 y(t-1) + ... + a_na y(t-na) = b_1 u(t) + ... + b_nb u(t-nb+1) + e(t),

is fitted by least squares to the identification records for every ``na`` and ``nb`` from 1 to
29 (the paper's 841 models). Each validation record then picks the model with the smallest BIC
(Eq. 15), ``BIC = ln(MSE) + ln(N) (na + nb) / N`` with ``MSE`` the mean square simulation
error (see :func:`score_bic`); the model chosen most often is the identified model.

Speed: every least-squares fit works on the triangle ``R`` of the QR factorisation of the
stacked regressors ``[-y lags | u lags | y]`` (:func:`triangle`), a tall-skinny QR: leaves of
rows small enough for a core's cache are written straight from the signals in Fortran order
and factorised by LAPACK's Householder QR, their triangles stacked and factorised again. One
triangle for the largest orders, then a small QR per ``na`` of it, gives the least-squares
solution of every ``nb`` at once (a leading block of ``R``). A single fit (:func:`fit_one`,
each Steiglitz-McBride refit) takes one step of iterative refinement where ``R`` is well
conditioned, which gives back the digits that factorising leaf by leaf loses. Steiglitz-McBride
filters all the records in one call per iteration, and the models' refinements, independent of
one another, run side by side in processes, one per core (:func:`refine_all`). The
default ``simulation`` criterion scores every model on each validation record through its
frequency response (rFFT and Parseval); the ``prediction`` criterion scores all models with one
matrix product. The model itself, with its B+*/B-* split (Eq. 3), is
:class:`rths_msgs_py.models.arx.ArxModel`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view
from scipy.linalg import solve_triangular
from scipy.linalg.lapack import dgeqrf, dtrcon

from rths_compensator.identification.worker_pool import shared_data, worker_count, worker_pool
from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.arx import ArxModel

MAX_ORDER = 29


class IdentificationError(RthsError, ValueError):
    """Data or a model file that identification cannot use; the message names the field."""


@dataclass(frozen=True, kw_only=True)
class IoRecord:
    """One test's input (desired displacement) and output (measured displacement)."""

    u: FloatArray = field(repr=False)
    y: FloatArray = field(repr=False)
    rate_hz: float
    label: str = ''

    def __post_init__(self) -> None:
        if self.u.shape != self.y.shape or self.u.ndim != 1:
            msg = f'record {self.label}: input and output must be 1-D of the same length'
            raise IdentificationError(msg)
        if not (np.all(np.isfinite(self.u)) and np.all(np.isfinite(self.y))):
            msg = f'record {self.label}: input and output must be finite'
            raise IdentificationError(msg)


Signals = Sequence[tuple[FloatArray, FloatArray]]  # (u, y) of each record
# A leaf of the tall-skinny QR holds about this many numbers: it stays in a core's cache, and
# its BLAS calls are below the size at which OpenBLAS spreads one call over threads (waking the
# other threads costs more than such a call, and far more on a busy machine).
LEAF_ELEMENTS = 8192
# One step of iterative refinement shrinks a fit's error by a factor of about cond(R)^2 eps; it
# is taken where LAPACK's estimate of 1 / cond(R) is above this.
REFINE_RCOND = 1e-6


def _first_row(size: int, *, na: int, nb: int) -> int:
    """The first usable ``t`` of a record of ``size`` samples: ``max(na, nb - 1)``.

    Raises:
        IdentificationError: The record leaves no more rows than the model has coefficients.

    """
    start = max(na, nb - 1)
    if size - start <= na + nb:
        msg = f'a record of {size} samples is too short for orders up to {na}, {nb}'
        raise IdentificationError(msg)
    return start


def _regressor_leaves(
    u: FloatArray, y: FloatArray, *, na: int, nb: int, leaf_rows: int | None = None
) -> FloatArray:
    """The regressors of one record, cut into leaves of ``leaf_rows`` rows (``None``: one leaf).

    The row of ``t`` is ``[-y(t-1) .. -y(t-na), u(t) .. u(t-nb+1), y(t)]``, for every ``t``
    from :func:`_first_row` on. The result has shape ``(leaves, na + nb + 1, leaf_rows)``: leaf
    ``l``'s matrix is ``out[l].T``, in Fortran order (each column contiguous, as LAPACK takes
    it). Rows past the record's end, in the last leaf, are zero (they change no fit).
    """
    t0 = _first_row(y.size, na=na, nb=nb)
    rows = y.size - t0
    size = rows if leaf_rows is None else leaf_rows
    full, rest = divmod(rows, size)
    out = np.empty((full + (rest > 0), na + nb + 1, size))
    columns = [(y, i, True) for i in range(1, na + 1)] + [(u, j, False) for j in range(nb)]
    for c, (x, lag, negate) in enumerate([*columns, (y, 0, False)]):
        src = x[t0 - lag : t0 - lag + rows]
        whole = src[: full * size].reshape(full, size)
        if negate:
            np.negative(whole, out=out[:full, c])
        else:
            out[:full, c] = whole
        if rest:
            out[full, c, :rest] = -src[full * size :] if negate else src[full * size :]
            out[full, c, rest:] = 0.0
    return out


def regressors(u: FloatArray, y: FloatArray, *, max_na: int, max_nb: int) -> FloatArray:
    """Rows ``[-y(t-1) .. -y(t-max_na), u(t) .. u(t-max_nb+1), y(t)]`` for every usable ``t``.

    Rows start at ``t = max(max_na, max_nb - 1)`` so that every model sees the same samples;
    the array is in Fortran order.
    """
    return _regressor_leaves(u, y, na=max_na, nb=max_nb)[0].T


def _r_factor(a: FloatArray) -> FloatArray:
    """The upper triangle ``R`` of ``a = QR`` (Householder, LAPACK); a Fortran ``a`` is reused."""
    factored, _tau, _work, _info = dgeqrf(a, overwrite_a=True)
    return np.triu(factored[: min(a.shape)])


def _lagged_columns(
    u: FloatArray, y: FloatArray, *, na: int, nb: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Views of a record's regressor columns from :func:`_first_row` on, without copies.

    ``(y lags 1..na, u lags 0..nb-1, y)``: the lagged ones ``(lags, rows)``, strided views of
    the signal (lag ``i`` is the signal ``i`` samples back), the last ``(rows,)``.
    """
    t0 = _first_row(y.size, na=na, nb=nb)
    rows = y.size - t0
    y_lags = as_strided(
        y[t0 - 1 :], shape=(na, rows), strides=(-y.strides[0], y.strides[0]), writeable=False
    )
    u_lags = as_strided(
        u[t0:], shape=(nb, rows), strides=(-u.strides[0], u.strides[0]), writeable=False
    )
    return y_lags, u_lags, y[t0:]


def triangle(signals: Signals, *, na: int, nb: int) -> FloatArray:
    """``R`` of the QR of all the records' regressors (orders ``na``, ``nb``) stacked.

    A tall-skinny QR: the regressors are cut into leaves of about :data:`LEAF_ELEMENTS`
    numbers, each factorised by LAPACK's Householder QR; the leaves' triangles are stacked, as
    many as make a leaf, and factorised again, until one leaf is left. Backward stable like
    one Householder QR of the whole. ``R`` has ``na + nb + 1`` rows; for any set ``S`` of its
    columns, ``min |Phi_S t - y| = min |R_S t - r_y|``. The first level's leaves are written
    from views of the signals (:func:`_lagged_columns`) one at a time into one buffer, which
    stays in the core's cache while LAPACK factorises it (the leaves
    :func:`_regressor_leaves` cuts, in the same order: the same ``R`` to the bit).

    Raises:
        IdentificationError: A record too short for the orders.

    """
    width = na + nb + 1
    per_leaf = max(2, LEAF_ELEMENTS // width**2)  # triangles stacked into one leaf
    rows = per_leaf * width
    columns = [
        _lagged_columns(
            np.ascontiguousarray(u, float), np.ascontiguousarray(y, float), na=na, nb=nb
        )
        for u, y in signals
    ]
    count = sum(-(-target.size // rows) for _, _, target in columns)
    # Leaves are stored transposed (see _regressor_leaves), so a triangle R enters the next
    # level as R.T; what LAPACK leaves under R's diagonal (its reflectors) is cleared for all
    # the triangles of a level by one product with this mask.
    lower = np.tile(np.tril(np.ones((width, width))), per_leaf)
    stacked = np.zeros((-(-count // per_leaf), width, rows))
    leaf = np.empty((width, rows))
    slot = 0
    for y_lags, u_lags, target in columns:
        for first in range(0, target.size, rows):
            n = min(rows, target.size - first)
            np.negative(y_lags[:, first : first + n], out=leaf[:na, :n])
            leaf[na:-1, :n] = u_lags[:, first : first + n]
            leaf[-1, :n] = target[first : first + n]
            if n < rows:  # the record's last leaf: its rows past the end are zero
                leaf[:, n:] = 0.0
            factored, _tau, _work, _info = dgeqrf(leaf.T, overwrite_a=True)
            g, k = divmod(slot, per_leaf)
            stacked[g, :, k * width : (k + 1) * width] = factored[:width].T
            slot += 1
    stacked *= lower
    while stacked.shape[0] > 1:
        level = stacked
        stacked = np.zeros((-(-level.shape[0] // per_leaf), width, rows))
        for slot, leaf_t in enumerate(level):
            factored, _tau, _work, _info = dgeqrf(leaf_t.T, overwrite_a=True)
            g, k = divmod(slot, per_leaf)
            stacked[g, :, k * width : (k + 1) * width] = factored[:width].T
        stacked *= lower
    return _r_factor(stacked[0].T)


def predict(model: ArxModel, u: FloatArray, y: FloatArray) -> FloatArray:
    """One-step-ahead prediction of ``y`` by ``model`` (measured outputs as the past)."""
    phi = regressors(u, y, max_na=model.na, max_nb=model.nb)
    return phi[:, :-1] @ np.r_[model.a[1:], model.b]


@dataclass(frozen=True, kw_only=True)
class IdentificationResult:
    """All 841 models' BIC on every validation record, and the selection."""

    models: dict[tuple[int, int], ArxModel] = field(repr=False)
    bic: FloatArray = field(repr=False)  # (sets, na, nb); index 0 is order 1
    winners: list[tuple[int, int]]
    best: tuple[int, int]

    @property
    def histogram(self) -> dict[tuple[int, int], int]:
        """How often each ``(na, nb)`` won."""
        return dict(Counter(self.winners).most_common())

    @property
    def model(self) -> ArxModel:
        """The identified model: the most frequent winner."""
        return self.models[self.best]


def fit_all(
    records: list[IoRecord], *, max_na: int = MAX_ORDER, max_nb: int = MAX_ORDER
) -> dict[tuple[int, int], ArxModel]:
    """Least-squares ARX models for every ``na`` in 1..max_na and ``nb`` in 1..max_nb."""
    if not records:
        msg = 'identification: no identification records'
        raise IdentificationError(msg)
    rate = records[0].rate_hz
    # For any set of columns S, min |Phi_S t - y| = min |R_S t - r_y|: every model is solved
    # from the small triangle R (59 x 59 for the paper's orders) instead of the data.
    r_all = triangle([(r.u, r.y) for r in records], na=max_na, nb=max_nb)
    u_cols = r_all[:, max_na : max_na + max_nb]
    models: dict[tuple[int, int], ArxModel] = {}
    for na in range(1, max_na + 1):
        r = _r_factor(np.asfortranarray(np.hstack([r_all[:, :na], u_cols, r_all[:, -1:]])))
        qty = r[: na + max_nb, -1]
        for nb in range(1, max_nb + 1):
            k = na + nb
            theta = solve_triangular(r[:k, :k], qty[:k], check_finite=False)
            models[na, nb] = ArxModel(a=np.r_[1.0, theta[:na]], b=theta[na:], rate_hz=rate)
    return models


CRITERIA = ('simulation', 'prediction')
ESTIMATORS = ('arx', 'steiglitz_mcbride')
STEIGLITZ_MCBRIDE_ITERATIONS = 30
STEIGLITZ_MCBRIDE_TOLERANCE = 1e-9


def fit_one(records: list[IoRecord], *, na: int, nb: int) -> ArxModel:
    """The least-squares ARX model of orders ``na``, ``nb`` on ``records`` (equation error)."""
    return _fit_signals([(r.u, r.y) for r in records], na=na, nb=nb, rate_hz=records[0].rate_hz)


def _fit_signals(signals: Signals, *, na: int, nb: int, rate_hz: float) -> ArxModel:
    """:func:`fit_one` on ``(u, y)`` pairs.

    ``theta = R^-1 r_y`` from the triangle, then, where ``R`` is well conditioned
    (:data:`REFINE_RCOND`), one step of the corrected semi-normal equations: ``theta`` plus
    ``(R^T R)^-1 Phi^T (y - Phi theta)``, with the residual from the signals.
    """
    r = triangle(signals, na=na, nb=nb)
    k = na + nb
    r11 = r[:k, :k]
    theta = solve_triangular(r11, r[:k, k], check_finite=False)
    rcond, _info = dtrcon(r11)
    if rcond > REFINE_RCOND:
        g = _normal_residual(signals, theta, na=na, nb=nb)
        z = solve_triangular(r11, g, trans='T', check_finite=False)
        theta = theta + solve_triangular(r11, z, check_finite=False)
    return ArxModel(a=np.r_[1.0, theta[:na]], b=theta[na:], rate_hz=rate_hz)


def _normal_residual(signals: Signals, theta: FloatArray, *, na: int, nb: int) -> FloatArray:
    """``Phi^T (y - Phi theta)`` over all the records, from the signals (no regressors built).

    The residual is ``A y - B u`` (two FIR filters); its products with the lagged signals are
    sums over windows of the signals (views), by ``einsum``: a BLAS dot product this long is
    spread by OpenBLAS over its threads, which stalls when two refinements call it at once.
    """
    from scipy.signal import lfilter  # here, not at the top: a node starts without it

    a = np.r_[1.0, theta[:na]]
    b = theta[na:]
    g = np.zeros(na + nb)
    for u, y in signals:
        t0 = _first_row(y.size, na=na, nb=nb)
        e = lfilter(a, [1.0], y)[t0:] - lfilter(b, [1.0], u)[t0:]
        y_lags = sliding_window_view(y[t0 - na : y.size - 1], e.size)  # lags na .. 1
        u_lags = sliding_window_view(u[t0 - nb + 1 :], e.size)  # lags nb - 1 .. 0
        g[:na] -= np.einsum('lt,t->l', y_lags, e)[::-1]
        g[na:] += np.einsum('lt,t->l', u_lags, e)[::-1]
    return g


def steiglitz_mcbride(
    records: list[IoRecord],
    start: ArxModel,
    *,
    iterations: int = STEIGLITZ_MCBRIDE_ITERATIONS,
    tolerance: float = STEIGLITZ_MCBRIDE_TOLERANCE,
) -> ArxModel:
    """Refine ``start`` towards the output-error fit: refit on the data filtered by ``1/A``.

    Stops when the coefficients change by less than ``tolerance`` (relative) or after
    ``iterations``; an iterate whose ``A`` is unstable cannot be a filter, and the last stable
    one is returned. All the records are filtered in one call: ``u`` and ``y`` of every record
    as the rows of one array, the shorter ones padded with zeros at the end (the filter is
    causal, so a record's samples do not see the padding).
    """
    from scipy.signal import lfilter  # here, not at the top: a node starts without it

    rate = records[0].rate_hz
    sizes = [r.y.size for r in records]
    stacked = np.zeros((2 * len(records), max(sizes)))
    for i, r in enumerate(records):
        stacked[2 * i, : r.u.size] = r.u
        stacked[2 * i + 1, : r.y.size] = r.y

    def refit(a: FloatArray) -> ArxModel:
        filtered = lfilter([1.0], a, stacked, axis=-1)
        signals = [(filtered[2 * i, :n], filtered[2 * i + 1, :n]) for i, n in enumerate(sizes)]
        return _fit_signals(signals, na=start.na, nb=start.nb, rate_hz=rate)

    return _iterate(start, refit, iterations=iterations, tolerance=tolerance)


def _iterate(
    start: ArxModel,
    refit: Callable[[FloatArray], ArxModel],
    *,
    iterations: int,
    tolerance: float,
) -> ArxModel:
    """The Steiglitz-McBride iteration and its stopping rule.

    ``refit(a)`` fits the model's orders on the records filtered by ``1/a``.
    """
    model = start
    theta = np.r_[model.a[1:], model.b]
    for _ in range(iterations):
        if not model.is_stable:
            break
        candidate = refit(model.a)
        if not candidate.is_stable:
            break
        new_theta = np.r_[candidate.a[1:], candidate.b]
        model = candidate
        change = float(np.linalg.norm(new_theta - theta)) / max(
            float(np.linalg.norm(new_theta)), 1e-300
        )
        theta = new_theta
        if change < tolerance:
            break
    return model


def refine_all(
    records: list[IoRecord],
    models: dict[tuple[int, int], ArxModel],
    *,
    workers: int | None = None,
) -> dict[tuple[int, int], ArxModel]:
    """:func:`steiglitz_mcbride` of every model, on ``workers`` processes (``None``: the cores).

    See :class:`Refinement`, which this starts and waits for.
    """
    with Refinement(records, models, workers=workers) as refinement:
        return refinement.result()


class Refinement:
    """:func:`steiglitz_mcbride` of every model, under way in other processes from its start.

    The refinements are independent, so each of ``workers`` processes (``None``: one per core)
    refines one model after another (the largest first) on its own copy of the records
    (:func:`~rths_compensator.identification.worker_pool.worker_pool`), while the process that
    started them goes on with other work until :meth:`result`. Each model's result is the same
    to the bit on any number of processes. Leaving the ``with`` block (a stop, Ctrl-C) waits
    for the refinements under way, not for the queued ones. With one worker, or one model, the
    refinement runs at the start.
    """

    def __init__(
        self,
        records: list[IoRecord],
        models: dict[tuple[int, int], ArxModel],
        *,
        workers: int | None = None,
    ) -> None:
        count = worker_count(workers)
        self._order = sorted(models)
        keys = sorted(models, key=lambda k: -(k[0] + k[1]))  # the largest (slowest) first
        self._pool: ProcessPoolExecutor | None = None
        self._done: dict[tuple[int, int], ArxModel] | None = None
        if count <= 1 or len(keys) <= 1:
            self._done = {k: steiglitz_mcbride(records, models[k]) for k in self._order}
            return
        import scipy.signal  # noqa: F401 - imported once here, not in every forked worker

        self._pool = worker_pool(min(count, len(keys)), shared=records)
        try:
            self._futures = {k: self._pool.submit(_refine, models[k]) for k in keys}
        except BaseException:  # a worker that could not start, Ctrl-C: no pool left behind
            self.close()
            raise

    def result(self) -> dict[tuple[int, int], ArxModel]:
        """Every refined model, by ``(na, nb)``, once all are done."""
        if self._done is None:
            self._done = {k: self._futures[k].result() for k in self._order}
            self.close()
        return dict(self._done)

    def close(self) -> None:
        """Stop: the refinements under way finish, the queued ones are dropped."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> Refinement:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _refine(start: ArxModel) -> ArxModel:
    """:func:`steiglitz_mcbride` of one model in a refining process."""
    return steiglitz_mcbride(shared_data(), start)


def model_responses(models: list[ArxModel], length: int) -> ComplexArray:
    """``B/A`` of each model on the ``rfft`` grid of ``length`` points; ``nan`` if unstable."""
    zinv = np.exp(-2j * np.pi * np.fft.rfftfreq(length))
    out = np.empty((len(models), zinv.size), dtype=complex)
    # By hand, not python-control: 841 models on a grid of 2 N points, one polyval each.
    for i, m in enumerate(models):
        if not m.is_stable:
            out[i] = np.nan
        else:
            out[i] = np.polyval(m.b[::-1], zinv) / np.polyval(m.a[::-1], zinv)
    return out


def simulation_mse(
    responses: ComplexArray, power: FloatArray, rec: IoRecord, length: int
) -> FloatArray:
    """Mean square of ``y - (B/A) u`` over the record, for every model at once.

    The simulation from rest is a linear convolution; with the record zero-padded to
    ``length >= 2 N`` the FFT gives it without wrap-around (a stable model's impulse response
    has decayed), and Parseval turns the error's energy into a sum over frequencies:
    ``sum w |Y - H U|^2 = sum w |Y|^2 - 2 Re sum w conj(Y) U H + sum w |U|^2 |H|^2``, two
    matrix-vector products over all models (``power`` is ``|H|^2``).
    """
    u_f = np.fft.rfft(rec.u, n=length)
    y_f = np.fft.rfft(rec.y, n=length)
    weights = np.full(u_f.size, 2.0)
    weights[0] = 1.0
    if length % 2 == 0:
        weights[-1] = 1.0
    energy = (
        weights @ np.abs(y_f) ** 2
        - 2.0 * np.real(responses @ (weights * np.conj(y_f) * u_f))
        + power @ (weights * np.abs(u_f) ** 2)
    ) / length
    with np.errstate(invalid='ignore'):
        mse = energy / rec.y.size
    mse[~np.isfinite(mse) | (mse <= 0)] = np.inf
    return mse


def score_bic(
    models: dict[tuple[int, int], ArxModel],
    validation: list[IoRecord],
    *,
    max_na: int = MAX_ORDER,
    max_nb: int = MAX_ORDER,
    criterion: str = 'simulation',
) -> FloatArray:
    """BIC (Eq. 15) of every model on every validation record: shape ``(sets, max_na, max_nb)``.

    ``criterion`` sets the error ``e(t)`` of Eq. 15: ``simulation`` (default) compares the
    model's response to the input alone with the measurement, the error between "the fitted
    model and the captured data"; ``prediction`` uses the one-step-ahead prediction error.
    With sensor noise on the measured displacement, the prediction error keeps falling as the
    orders grow (the ARX noise model soaks up the noise), so it selects the largest models;
    the simulation error stops at the noise floor, and BIC's penalty then picks the smallest
    model that reaches it.
    """
    if criterion not in CRITERIA:
        msg = f'criterion: must be one of {", ".join(CRITERIA)}, got {criterion!r}'
        raise IdentificationError(msg)
    keys = sorted(models)
    dims = np.array([na + nb for na, nb in keys], dtype=float)
    start = max(max_na, max_nb - 1)
    bic = np.full((len(validation), max_na, max_nb), np.inf)
    if criterion == 'prediction':
        theta = np.zeros((max_na + max_nb, len(keys)))
        for j, (na, nb) in enumerate(keys):
            theta[:na, j] = models[na, nb].a[1:]
            theta[max_na : max_na + nb, j] = models[na, nb].b
    if criterion == 'simulation':
        length = 2 * max(rec.y.size for rec in validation)
        responses = model_responses([models[k] for k in keys], length)
        power = np.abs(responses) ** 2
    for s, rec in enumerate(validation):
        n = rec.y.size - start if criterion == 'prediction' else rec.y.size
        if criterion == 'prediction':
            phi = regressors(rec.u, rec.y, max_na=max_na, max_nb=max_nb)
            residual = phi[:, -1:] - phi[:, :-1] @ theta
            mse = np.einsum('ij,ij->j', residual, residual) / n
        else:
            mse = simulation_mse(responses, power, rec, length)
        values = np.log(mse) + np.log(n) * dims / n
        for j, (na, nb) in enumerate(keys):
            bic[s, na - 1, nb - 1] = values[j]
    return bic


def identify(
    estimation: list[IoRecord],
    validation: list[IoRecord],
    *,
    max_na: int = MAX_ORDER,
    max_nb: int = MAX_ORDER,
    criterion: str = 'simulation',
    estimator: str = 'arx',
    workers: int | None = None,
) -> IdentificationResult:
    """Fit every model, let each validation record pick by BIC, take the most frequent.

    ``estimator`` is ``arx`` (equation-error least squares, the paper's) or
    ``steiglitz_mcbride`` (each ARX fit refined towards the output-error fit, in ``workers``
    processes: see :class:`Refinement`). :class:`Identification` is the same, with other work
    done while the refinements run.
    """
    with Identification(
        estimation,
        validation,
        max_na=max_na,
        max_nb=max_nb,
        criterion=criterion,
        estimator=estimator,
        workers=workers,
    ) as pending:
        return pending.result()


class Identification:
    """:func:`identify` started: the ARX fits made, their refinements under way.

    Use it as a context manager; :meth:`result` waits for the refinements, then scores every
    model on the validation records and selects. Arguments as :func:`identify`'s.

    Raises:
        IdentificationError: No records, an unknown estimator, a record too short.

    """

    def __init__(
        self,
        estimation: list[IoRecord],
        validation: list[IoRecord],
        *,
        max_na: int = MAX_ORDER,
        max_nb: int = MAX_ORDER,
        criterion: str = 'simulation',
        estimator: str = 'arx',
        workers: int | None = None,
    ) -> None:
        if not validation:
            msg = 'identification: no validation records'
            raise IdentificationError(msg)
        if estimator not in ESTIMATORS:
            msg = f'estimator: must be one of {", ".join(ESTIMATORS)}, got {estimator!r}'
            raise IdentificationError(msg)
        if criterion not in CRITERIA:
            msg = f'criterion: must be one of {", ".join(CRITERIA)}, got {criterion!r}'
            raise IdentificationError(msg)
        self._validation = validation
        self._max_na, self._max_nb, self._criterion = max_na, max_nb, criterion
        self._models = fit_all(estimation, max_na=max_na, max_nb=max_nb)
        self._refinement = (
            Refinement(estimation, self._models, workers=workers)
            if estimator == 'steiglitz_mcbride'
            else None
        )

    def result(self) -> IdentificationResult:
        """Every model's BIC on every validation record, the winners and the identified model."""
        models = self._models if self._refinement is None else self._refinement.result()
        bic = score_bic(
            models,
            self._validation,
            max_na=self._max_na,
            max_nb=self._max_nb,
            criterion=self._criterion,
        )
        winners = []
        for s in range(bic.shape[0]):
            na, nb = np.unravel_index(int(np.argmin(bic[s])), bic[s].shape)
            winners.append((int(na) + 1, int(nb) + 1))
        counts = Counter(winners)
        best = min(counts, key=lambda k: (-counts[k], k[0] + k[1], k))  # ties: the smaller
        return IdentificationResult(models=models, bic=bic, winners=winners, best=best)

    def close(self) -> None:
        """Stop the refinements (those under way finish)."""
        if self._refinement is not None:
            self._refinement.close()

    def __enter__(self) -> Identification:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def naive_fit_all(
    records: list[IoRecord], *, orders: list[tuple[int, int]], max_na: int, max_nb: int
) -> dict[tuple[int, int], ArxModel]:
    """The baseline for the benchmark and the tests: one ``numpy.linalg.lstsq`` per model."""
    stacked = np.vstack([regressors(r.u, r.y, max_na=max_na, max_nb=max_nb) for r in records])
    out = {}
    for na, nb in orders:
        phi = np.hstack([stacked[:, :na], stacked[:, max_na : max_na + nb]])
        theta, *_ = np.linalg.lstsq(phi, stacked[:, -1], rcond=None)
        b = np.asarray(theta[na:], dtype=float)  # float64 already: the stubs say floating
        out[na, nb] = ArxModel(a=np.r_[1.0, theta[:na]], b=b, rate_hz=records[0].rate_hz)
    return out


def naive_steiglitz_mcbride(
    records: list[IoRecord],
    start: ArxModel,
    *,
    iterations: int = STEIGLITZ_MCBRIDE_ITERATIONS,
    tolerance: float = STEIGLITZ_MCBRIDE_TOLERANCE,
) -> ArxModel:
    """The baseline of :func:`steiglitz_mcbride` for the benchmark and the tests.

    The same iteration and stopping rule; each refit filters every record on its own and
    solves by :func:`naive_fit_all`.
    """
    from scipy.signal import lfilter  # here, not at the top: a node starts without it

    na, nb = start.na, start.nb

    def refit(a: FloatArray) -> ArxModel:
        filtered = [
            IoRecord(u=lfilter([1.0], a, r.u), y=lfilter([1.0], a, r.y), rate_hz=r.rate_hz)
            for r in records
        ]
        return naive_fit_all(filtered, orders=[(na, nb)], max_na=na, max_nb=nb)[na, nb]

    return _iterate(start, refit, iterations=iterations, tolerance=tolerance)
