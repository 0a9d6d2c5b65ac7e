"""MIMO plant identification: one multi-input ARX model per output, refined to the output error.

A plant with inputs ``u_1 .. u_m`` and outputs ``y_1 .. y_p`` is identified row by row: output
``i`` as ``A_i(q) y_i = sum_j B_ij(q) u_j`` (one denominator per output, every ``B_ij`` from
lag 1: no feedthrough, as a sampled actuator has none), least squares on the stacked records,
then refined as the SISO models are (Steiglitz-McBride: the records filtered by ``1 / A_i`` and
refitted until the coefficients stop moving), so that the fit is the output error's rather
than the equation error's. Each row's orders are chosen by BIC on the validation records'
simulation error. The inputs must be uncorrelated for the entries to be told apart (a
characterisation with independent band-limited white noise on every actuator).

:meth:`MimoArxModel.transmission_zeros` are the ``z`` where ``det P(z)`` vanishes: what a
model-inverting compensator (the MIMO FIR) would have to invert.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rths_compensator.identification.worker_pool import shared_data, worker_count, worker_pool
from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.blas import one_blas_thread
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.marths_plant import DiscreteStateSpace

__all__ = ['MimoArxModel', 'MimoIdentificationError', 'MimoRecord', 'identify_mimo']

ITERATIONS = 30
TOLERANCE = 1e-10


class MimoIdentificationError(RthsError, ValueError):
    """Records or orders a MIMO model cannot be identified from; the message says why."""


@dataclass(frozen=True, kw_only=True)
class MimoRecord:
    """One characterisation record: inputs ``u`` and outputs ``y``, ``(samples, channels)``."""

    u: FloatArray
    y: FloatArray
    rate_hz: float


@dataclass(frozen=True, kw_only=True)
class MimoArxModel:
    """``A_i(q) y_i = sum_j B_ij(q) u_j`` for each output ``i`` (powers of ``q^-1``).

    Attributes:
        a: Each output's denominator ``[1, a_1, .., a_na]``.
        b: ``b[i][j]``: the numerator from input ``j`` to output ``i``, ``[0, b_1, .., b_nb]``.
        rate_hz: The sampling rate.

    """

    a: tuple[FloatArray, ...]
    b: tuple[tuple[FloatArray, ...], ...]
    rate_hz: float

    @property
    def outputs(self) -> int:
        """Number of outputs."""
        return len(self.a)

    @property
    def inputs(self) -> int:
        """Number of inputs."""
        return len(self.b[0])

    def frequency_response(self, frequencies_hz: npt.ArrayLike) -> ComplexArray:
        """``P(e^{j w})`` at each frequency, shape ``(frequencies, outputs, inputs)``."""
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        zinv = np.exp(-2j * np.pi * f / self.rate_hz)
        out = np.empty((f.size, self.outputs, self.inputs), dtype=complex)
        for i, a in enumerate(self.a):
            den = np.polyval(a[::-1], zinv)
            for j, b in enumerate(self.b[i]):
                out[:, i, j] = np.polyval(b[::-1], zinv) / den
        return out

    def simulate(self, u: FloatArray) -> FloatArray:
        """The outputs the model gives for the inputs ``u`` from rest, ``(samples, outputs)``."""
        from scipy.signal import lfilter

        y = np.zeros((u.shape[0], self.outputs))
        for i, a in enumerate(self.a):
            for j, b in enumerate(self.b[i]):
                y[:, i] += lfilter(b, a, u[:, j])
        return y

    def transmission_zeros(self) -> ComplexArray:
        """The ``z`` where ``det P(z) = 0`` (two inputs and two outputs), largest first.

        ``det P = (B11 B22 - B12 B21) / (A_1 A_2)``: the roots of the numerator polynomial in
        ``z`` (its factors ``z`` from the lags removed).
        """
        if self.inputs != 2 or self.outputs != 2:
            msg = 'transmission_zeros: a 2 x 2 model'
            raise MimoIdentificationError(msg)
        b = self.b
        numerator = np.polysub(np.polymul(b[0][0], b[1][1]), np.polymul(b[0][1], b[1][0]))
        coefficients = np.trim_zeros(numerator, 'b')  # powers of q^-1 from 0: drop the highest
        coefficients = np.trim_zeros(coefficients, 'f')  # and the leading lags (zeros at 0)
        if coefficients.size < 2:
            return np.empty(0, dtype=complex)
        zeros = np.asarray(np.roots(coefficients), dtype=complex)  # read as z^n .. z^0
        return zeros[np.argsort(-np.abs(zeros))]

    def as_state_space(self) -> DiscreteStateSpace:
        """The model as one discrete state space, each output's row in observer form.

        Output ``i``'s states are those of ``A_i(q) y_i = sum_j B_ij(q) u_j`` in observable
        canonical form (as many as the larger of its orders), the outputs' blocks side by side;
        no feedthrough (every ``B_ij`` from lag 1). The same responses as the polynomials.

        Raises:
            MimoIdentificationError: A denominator that does not start with 1, or a numerator
                with a term at lag 0 (the model's form is the identification's).

        """
        if any(a[0] != 1.0 for a in self.a) or any(b[0] != 0.0 for row in self.b for b in row):
            msg = 'as_state_space: each A_i starts with 1 and each B_ij with 0 (lag 1 on)'
            raise MimoIdentificationError(msg)
        blocks = []
        for i, a in enumerate(self.a):
            n = max(a.size - 1, *(b.size - 1 for b in self.b[i]))
            den = np.pad(np.asarray(a, dtype=float), (0, n + 1 - a.size))
            num = np.zeros((n, self.inputs))
            for j, b in enumerate(self.b[i]):
                num[: b.size - 1, j] = np.asarray(b, dtype=float)[1:]
            companion = np.zeros((n, n))
            companion[:, 0] = -den[1:]
            companion[:-1, 1:] = np.eye(n - 1)
            blocks.append((companion, num))
        size = sum(c.shape[0] for c, _ in blocks)
        a_m, b_m, c_m = (
            np.zeros((size, size)),
            np.zeros((size, self.inputs)),
            np.zeros((self.outputs, size)),
        )
        at = 0
        for i, (companion, num) in enumerate(blocks):
            n = companion.shape[0]
            a_m[at : at + n, at : at + n] = companion
            b_m[at : at + n] = num
            c_m[i, at] = 1.0
            at += n
        return DiscreteStateSpace(
            a=a_m, b=b_m, c=c_m, d=np.zeros((self.outputs, self.inputs)), rate_hz=self.rate_hz
        )

    def loaded_channel(self, output: int, moves: Sequence[float]) -> tuple[FloatArray, FloatArray]:
        """Output ``output``'s response to its own command as the other channels load it.

        ``moves[j]``: how far input ``j`` moves for each unit input ``output`` moves (the
        test's relative motion; ``moves[output]`` is 1). The channel then sees its own entry
        and the coupling of the others moved with it, one transfer function over its output's
        denominator: ``(sum_j moves_j B_ij) / A_i``, returned as ``(A_i, sum_j moves_j B_ij)``.

        Raises:
            MimoIdentificationError: ``moves`` of another length, not finite, or not 1 at
                ``output``.

        """
        m = np.asarray(moves, dtype=float)
        if m.shape != (self.inputs,) or not np.all(np.isfinite(m)) or m[output] != 1.0:
            msg = (
                f'moves: {self.inputs} finite numbers, 1 at the channel ({output + 1}); '
                f'got {[float(v) for v in m.ravel()]}'
            )
            raise MimoIdentificationError(msg)
        entries = [np.asarray(b, dtype=float) for b in self.b[output]]
        size = max(e.size for e in entries)
        b = sum(
            (m[j] * np.pad(e, (0, size - e.size)) for j, e in enumerate(entries)), np.zeros(size)
        )
        return np.asarray(self.a[output], dtype=float), b

    def is_stable(self) -> bool:
        """Every denominator's roots inside the unit circle."""
        return all(np.all(np.abs(np.roots(a)) < 1.0) for a in self.a)


def _regressors(
    record: tuple[FloatArray, FloatArray], output: int, *, na: int, nb: int
) -> FloatArray:
    """``[-y(t-1..na), u_1(t-1..nb), .., target]`` of output ``output``, one row per sample."""
    u, y = record
    start = max(na, nb)
    rows = y.shape[0] - start
    out = np.empty((rows, na + u.shape[1] * nb + 1))

    def lags(signal: FloatArray, count: int) -> FloatArray:
        """``signal(t-1), .., signal(t-count)`` for each ``t`` from ``start`` (a view)."""
        windows = np.lib.stride_tricks.sliding_window_view(signal[:-1], count)
        return windows[start - count :, ::-1]

    np.negative(lags(y[:, output], na), out=out[:, :na])
    for j in range(u.shape[1]):
        out[:, na + j * nb : na + (j + 1) * nb] = lags(u[:, j], nb)
    out[:, -1] = y[start:, output]
    return out


def _fit(
    records: Sequence[tuple[FloatArray, FloatArray]], output: int, *, na: int, nb: int
) -> tuple[FloatArray, tuple[FloatArray, ...]]:
    """Least-squares ``(a, (b_1, .., b_m))`` of one output on the records (a QR of the stack)."""
    from scipy.linalg import solve_triangular

    stacked = np.vstack([_regressors(r, output, na=na, nb=nb) for r in records])
    # numpy's QR returns the square R alone (scipy's a tall one, cleared below the diagonal)
    r: FloatArray = np.asarray(np.linalg.qr(stacked, mode='r'))
    k = stacked.shape[1] - 1
    theta = solve_triangular(r[:k, :k], r[:k, k], check_finite=False)
    a = np.r_[1.0, theta[:na]]
    inputs = records[0][0].shape[1]
    b = tuple(np.r_[0.0, theta[na + j * nb : na + (j + 1) * nb]] for j in range(inputs))
    return a, b


def _refine(
    records: Sequence[MimoRecord], output: int, *, na: int, nb: int
) -> tuple[FloatArray, tuple[FloatArray, ...]]:
    """Steiglitz-McBride on one output: refit on the records filtered by ``1 / A``."""
    from scipy.signal import lfilter

    raw = [(r.u, r.y) for r in records]
    a, b = _fit(raw, output, na=na, nb=nb)
    for _ in range(ITERATIONS):
        if np.any(np.abs(np.roots(a)) >= 1.0):
            break
        filtered = [(lfilter([1.0], a, u, axis=0), lfilter([1.0], a, y, axis=0)) for u, y in raw]
        new_a, new_b = _fit(filtered, output, na=na, nb=nb)
        if np.any(np.abs(np.roots(new_a)) >= 1.0):
            break
        old = np.concatenate([a, *b])
        new = np.concatenate([new_a, *new_b])
        a, b = new_a, new_b
        if np.linalg.norm(new - old) <= TOLERANCE * np.linalg.norm(new):
            break
    return a, b


_Fit = tuple[float, FloatArray, tuple[FloatArray, ...]] | None


def _scored_in_worker(job: tuple[int, int]) -> _Fit:
    estimation, validation = shared_data()
    return _scored(estimation, validation, job)


def _scored(
    estimation: Sequence[MimoRecord], validation: Sequence[MimoRecord], job: tuple[int, int]
) -> _Fit:
    """One output's refined fit of one order and its BIC (``None``: unstable)."""
    output, order = job
    rate, inputs = estimation[0].rate_hz, estimation[0].u.shape[1]
    samples = sum(r.y.shape[0] for r in validation)
    a, b = _refine(estimation, output, na=order, nb=order)
    if np.any(np.abs(np.roots(a)) >= 1.0):
        return None
    row = MimoArxModel(a=(a,), b=(b,), rate_hz=rate)
    error = np.concatenate([row.simulate(r.u)[:, 0] - r.y[:, output] for r in validation])
    mse = float(np.mean(error * error))
    return (
        samples * math.log(max(mse, 1e-300)) + (order + inputs * order) * math.log(samples),
        a,
        b,
    )


def identify_mimo(
    estimation: Sequence[MimoRecord],
    validation: Sequence[MimoRecord],
    *,
    max_order: int = 8,
) -> tuple[MimoArxModel, dict[int, tuple[int, int]]]:
    """The refined MIMO ARX model whose rows' orders win on BIC over the validation records.

    Each row tries ``na = nb = 1..max_order``; the order of least
    ``N log(mse) + k log(N)`` (``k = na + m nb`` parameters, ``N`` validation samples, ``mse``
    the simulation error of that output) is kept.

    Returns:
        The model and each output's chosen ``(na, nb)``.

    Raises:
        MimoIdentificationError: No records, records of different rates or widths, or no
            order with a stable fit.

    """
    records = [*estimation, *validation]
    if not estimation or not validation:
        msg = 'identification: estimation and validation records are both needed'
        raise MimoIdentificationError(msg)
    rate = estimation[0].rate_hz
    shape = (estimation[0].u.shape[1], estimation[0].y.shape[1])
    for r in records:
        if (
            r.rate_hz != rate
            or (r.u.shape[1], r.y.shape[1]) != shape
            or r.u.shape
            != (
                r.y.shape[0],
                shape[0],
            )
        ):
            msg = 'identification: every record needs the same rate, inputs and outputs'
            raise MimoIdentificationError(msg)
    a_rows: list[FloatArray] = []
    b_rows: list[tuple[FloatArray, ...]] = []
    orders: dict[int, tuple[int, int]] = {}
    # The fits are independent: they run side by side in one process per core, the largest
    # first; each is the same on any number of processes.
    jobs = sorted(
        ((output, order) for output in range(shape[1]) for order in range(1, max_order + 1)),
        key=lambda job: -job[1],
    )
    count = worker_count()
    if count <= 1:
        with one_blas_thread():  # as in a worker: the QR's last bits depend on the threads
            fits = {job: _scored(estimation, validation, job) for job in jobs}
    else:
        pool = worker_pool(count, shared=(estimation, validation))
        try:
            fits = dict(zip(jobs, pool.map(_scored_in_worker, jobs), strict=True))
        finally:  # a stop (Ctrl-C) waits for the fits under way, not for the queued ones
            pool.shutdown(wait=True, cancel_futures=True)
    for output in range(shape[1]):
        best: tuple[float, FloatArray, tuple[FloatArray, ...], int] | None = None
        for order in range(1, max_order + 1):
            fit = fits[output, order]
            if fit is not None and (best is None or fit[0] < best[0]):
                best = (*fit, order)
        if best is None:
            msg = f'identification: no stable model of output {output + 1} up to order {max_order}'
            raise MimoIdentificationError(msg)
        a_rows.append(best[1])
        b_rows.append(best[2])
        orders[output] = (best[3], best[3])
    return MimoArxModel(a=tuple(a_rows), b=tuple(b_rows), rate_hz=rate), orders
