"""The MIMO FIR compensator: an FIR matrix whose product with the plant is the identity.

For a plant ``P(z)`` with as many inputs as outputs, the compensator is
``G(z) = sum_{k<n} G_k z^-k`` (square matrices ``G_k``) chosen, as the paper's FIR for one
channel, by least squares on a frequency grid up to the cut-off ``fc``::

    minimise   sum_w sum_ij | (P(e^{jw}) G(e^{jw}) - I)_ij |^2
    subject to P(1) G(1) = I          (the steady state exact)

Column ``j`` of ``P G`` depends only on column ``j`` of ``G``, so the problem splits into one
equality-constrained least-squares problem per column, solved through its KKT system. The
commands a target sequence gives are then ``u_k = sum_m G_m r_{k-m}``
(:class:`MimoFirFilter`). A design is kept in a design file (:func:`write_mimo_design`,
:func:`read_mimo_design`), which the ``compensator`` node runs (``mimo.design_file``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from rths_compensator.design.compensator_design import GAIN_GRID_POINTS, suggested_limit
from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import read_mapping

__all__ = [
    'MimoFirDesign',
    'MimoFirError',
    'MimoFirFilter',
    'design_grids',
    'design_mimo_fir',
    'read_channel_design_file',
    'read_mimo_design',
    'square_responses',
    'write_mimo_design',
]

MIMO_FIR_TYPE = 'mimo_fir'
"""The ``type`` of a MIMO FIR design file."""

GRID_PER_HZ = 8
"""Design frequencies per hertz of the passband."""
STOPBAND_WEIGHT = 1e-3
"""The weight of ``|P G|^2`` above the cut-off, relative to the passband's error: it keeps the
loop's gain beyond the band, where nothing is fitted, small (a specimen whose forces are
differences of measured displacements amplifies what comes back there)."""
STOPBAND_POINTS = 256
"""Frequencies between the cut-off and Nyquist."""


class MimoFirError(RthsError, ValueError):
    """A design that cannot be made (bad taps, cut-off or plant); the message names it."""


@dataclass(frozen=True, kw_only=True)
class MimoFirDesign:
    """An FIR matrix and what it was designed for.

    Attributes:
        taps: ``G_k``, shape ``(n, inputs, outputs)``.
        rate_hz: The loop rate.
        fc_hz: The cut-off of the design's passband.
        passband_error: The largest ``|P G - I|`` entry over the design grid (predicted on the
            plant it was designed on).

    """

    taps: FloatArray
    rate_hz: float
    fc_hz: float
    passband_error: float

    @property
    def noise_gains(self) -> FloatArray:
        """``sum_k G_k[i, j]^2`` of each entry, shape ``(outputs, inputs)``.

        The variance of command ``i`` per unit variance of white noise on target ``j`` alone:
        the SISO design report's ``noise_gain``, per entry of the matrix.
        """
        return np.asarray(np.sum(self.taps * self.taps, axis=0))

    def peak_gain(self) -> tuple[float, float]:
        """The largest gain from targets to commands and where (Hz), from 0 to Nyquist.

        The largest singular value of ``G(f)``: the most any combination of targets of unit
        size is amplified into the commands.
        """
        grid = np.linspace(0.0, self.rate_hz / 2, GAIN_GRID_POINTS + 1)
        gains = np.linalg.norm(self.frequency_response(grid), ord=2, axis=(1, 2))
        at = int(np.argmax(gains))
        return float(gains[at]), float(grid[at])

    def check_gain_limit(self, limit: float) -> None:
        """Refuse a design whose gain exceeds ``limit`` anywhere (the node's ``gain_limit``).

        Raises:
            MimoFirError: The peak, where it is, and a limit that would accept it.

        """
        peak, at_hz = self.peak_gain()
        if peak <= limit:
            return
        msg = (
            f"{MIMO_FIR_TYPE}: the compensator's gain (the largest singular value of G) reaches "
            f'{peak:.4g} at {at_hz:.4g} Hz, above gain_limit {limit:g}; refused. Lower fc or '
            f'the taps, or set gain_limit to {suggested_limit(peak)} or more (0: no limit) to '
            'run it'
        )
        raise MimoFirError(msg)

    def frequency_response(self, frequencies_hz: npt.ArrayLike) -> ComplexArray:
        """``G(e^{jw})``, shape ``(frequencies, inputs, outputs)``."""
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        powers = np.exp(-2j * np.pi * np.outer(f, np.arange(self.taps.shape[0])) / self.rate_hz)
        return np.einsum('fk,kij->fij', powers, self.taps)


def design_grids(fc_hz: float, rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """The design's passband ``0..fc`` (:data:`GRID_PER_HZ` a hertz) and stopband to Nyquist."""
    passband = np.linspace(0.0, fc_hz, max(2, round(fc_hz * GRID_PER_HZ) + 1))
    return passband, np.linspace(fc_hz, rate_hz / 2, STOPBAND_POINTS + 1)[1:]


def square_responses(
    plant: Callable[[FloatArray], ComplexArray], *grids: FloatArray
) -> list[ComplexArray]:
    """The plant's response on each grid, ``(frequencies, outputs, inputs)``, square.

    Raises:
        MimoFirError: A response that is not a square matrix a frequency.

    """
    out = [np.asarray(plant(f), dtype=complex) for f in grids]
    shape = out[0].shape
    if len(shape) != 3 or shape[1] != shape[2]:
        msg = f'plant: expected a square response, got shape {shape[1:]}'
        raise MimoFirError(msg)
    return out


def design_mimo_fir(
    plant: Callable[[FloatArray], ComplexArray],
    *,
    n_taps: int,
    fc_hz: float,
    rate_hz: float,
    stopband_weight: float = STOPBAND_WEIGHT,
    members: Sequence[Callable[[FloatArray], ComplexArray]] = (),
) -> MimoFirDesign:
    """The LS FIR matrix for a plant given by its frequency response.

    Args:
        plant: ``P(e^{jw})`` at given frequencies (Hz), shape ``(frequencies, outputs,
            inputs)``, square (a model's ``frequency_response``).
        n_taps: Taps of each entry of ``G``.
        fc_hz: The cut-off: ``P G = I`` is fitted on ``0..fc_hz`` (:data:`GRID_PER_HZ`
            frequencies per hertz) with ``P(1) G(1) = I`` exact.
        rate_hz: The loop rate.
        stopband_weight: The weight of ``|P G|^2`` between the cut-off and Nyquist
            (:data:`STOPBAND_POINTS` frequencies), relative to the passband's error.
        members: Other plants the design is to serve too (a robust design over draws of an
            uncertainty model): the objective is then the mean over ``plant`` and them, the
            steady state exact on ``plant``.

    Raises:
        MimoFirError: Too few taps, a cut-off outside ``(0, Nyquist)``, a negative weight, or
            a plant that is not square.

    """
    if isinstance(n_taps, bool) or not isinstance(n_taps, int) or n_taps < 1:
        msg = f'n_taps: must be a positive integer, got {n_taps!r}'
        raise MimoFirError(msg)
    nyquist = rate_hz / 2
    if not (math.isfinite(fc_hz) and 0.0 < fc_hz < nyquist):
        msg = f'fc_hz: must be between 0 and the Nyquist frequency {nyquist:g} Hz, got {fc_hz!r}'
        raise MimoFirError(msg)
    if not (math.isfinite(stopband_weight) and stopband_weight >= 0):
        msg = f'stopband_weight: must be a number >= 0, got {stopband_weight!r}'
        raise MimoFirError(msg)
    passband, stopband = design_grids(fc_hz, rate_hz)
    p_pass, p_stop = square_responses(plant, passband, stopband)
    channels = p_pass.shape[1]
    dc = p_pass[0].real

    def rows(response: ComplexArray, f: FloatArray) -> ComplexArray:
        powers = np.exp(-2j * np.pi * np.outer(f, np.arange(n_taps)) / rate_hz)
        return np.einsum('fil,fk->filk', response, powers).reshape(
            f.size * channels, channels * n_taps
        )

    passing = rows(p_pass, passband)
    scale = math.sqrt(stopband_weight * passband.size / stopband.size)
    stopping = scale * rows(p_stop, stopband)
    others = [
        (rows(np.asarray(m(passband), dtype=complex), passband),
         scale * rows(np.asarray(m(stopband), dtype=complex), stopband))
        for m in members
    ]  # fmt: skip
    taps = np.zeros((n_taps, channels, channels))
    worst = 0.0
    for column in range(channels):
        # unknowns: g[l, k] (input l's tap k of column `column`), flattened l-major
        target = np.zeros((passband.size, channels), dtype=complex)
        target[:, column] = 1.0
        blocks = [(passing, stopping), *others]
        a = np.vstack([part for pair in blocks for m in pair for part in (m.real, m.imag)])
        rhs = np.concatenate(
            [
                part
                for _ in blocks
                for part in (
                    target.reshape(-1).real,
                    target.reshape(-1).imag,
                    np.zeros(2 * stopping.shape[0]),
                )
            ]
        )
        constraint = np.kron(dc, np.ones((1, n_taps)))  # P(1) G(1) e_column
        solution = _equality_least_squares(a, rhs, constraint, np.eye(channels)[:, column])
        taps[:, :, column] = solution.reshape(channels, n_taps).T
        residual = (passing @ solution).reshape(passband.size, channels) - target
        worst = max(worst, float(np.max(np.abs(residual))))
    return MimoFirDesign(taps=taps, rate_hz=rate_hz, fc_hz=fc_hz, passband_error=worst)


def _equality_least_squares(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray
) -> FloatArray:
    """``min |A x - b|`` subject to ``C x = d``, by the null space of ``C`` (QR of ``C^T``)."""
    q, r = np.linalg.qr(c.T, mode='complete')
    rank = c.shape[0]
    particular = q[:, :rank] @ np.linalg.solve(r[:rank, :rank].T, d)
    null = q[:, rank:]
    y = np.linalg.lstsq(a @ null, b - a @ particular, rcond=None)[0]
    return particular + null @ y


class MimoFirFilter:
    """``u_k = sum_m G_m r_{k-m}``, one target vector a step, from rest."""

    def __init__(self, design: MimoFirDesign) -> None:
        taps = design.taps
        self._n, outputs, inputs = taps.shape
        # row i: G_0[i, :], G_1[i, :], ...: the product with the window of targets, newest first
        self._flat_taps = np.ascontiguousarray(taps.transpose(1, 0, 2).reshape(outputs, -1))
        # each target written twice, so that the last n targets are one contiguous slice
        self._window = np.zeros((2 * self._n, inputs))
        self._newest = 0

    def prime(self, recent: npt.ArrayLike) -> None:
        """Take the state of having run over ``recent`` targets ``(steps, inputs)``, oldest first.

        An FIR's state is its last ``n`` inputs: those of ``recent``, zeros before it (from
        rest). Exact whenever ``recent`` holds every target since rest or at least ``n``.
        """
        r = np.asarray(recent, dtype=float).reshape(-1, self._window.shape[1])[-self._n :]
        self._window[:] = 0.0
        self._newest = 0
        # newest first from slot 0: the window the next step shifts by one
        rows = r[::-1]
        self._window[: rows.shape[0]] = rows
        self._window[self._n : self._n + rows.shape[0]] = rows

    def step(self, target: npt.ArrayLike, measured: npt.ArrayLike | None = None) -> FloatArray:
        """The commands for this step's targets (feedforward: ``measured`` is not used)."""
        del measured
        self._newest = (self._newest - 1) % self._n
        self._window[self._newest] = self._window[self._newest + self._n] = target
        recent = self._window[self._newest : self._newest + self._n]
        return self._flat_taps @ recent.ravel()

    @staticmethod
    def commands(design: MimoFirDesign, targets: npt.ArrayLike) -> FloatArray:
        """The commands of a whole target record ``(steps, outputs)`` from rest, at once.

        Equal to :meth:`step` on each row in turn (one FIR per entry of ``G``, summed).
        """
        r = np.asarray(targets, dtype=float)
        taps = design.taps
        steps = r.shape[0]
        out = np.zeros((steps, taps.shape[1]))
        for i in range(taps.shape[1]):
            for j in range(taps.shape[2]):
                out[:, i] += np.convolve(r[:, j], taps[:, i, j])[:steps]
        return out


def write_mimo_design(path: Path, design: MimoFirDesign) -> None:
    """Write a MIMO FIR design file (YAML): type, rate, cut-off, its error, the taps.

    ``taps[k][i][j]`` is entry ``(i, j)`` of ``G_k``: command ``i``'s tap ``k`` on target ``j``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {
        'type': MIMO_FIR_TYPE,
        'rate_hz': float(design.rate_hz),
        'fc_hz': float(design.fc_hz),
        'passband_error': float(design.passband_error),
        'channels': int(design.taps.shape[1]),
        'taps': design.taps.tolist(),
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


def read_channel_design_file(
    path: Path,
    *,
    kind: str,
    fields: str,
    error: type[ValueError],
    doc: Mapping[str, Any] | None = None,
) -> Mapping[str, Any]:
    """A multi-axial test's design file (``mimo.design_file``) of type ``kind``, as a mapping.

    ``doc``: the file's content where the caller has read it already (it is not read again).

    Raises:
        error: Missing file, not a mapping (``fields`` say what it should hold), or of another
            type (named).

    """
    if doc is None:
        doc = read_mapping(
            path,
            error=error,
            missing='mimo.design_file: no such file: {path}',
            shape=f'a mapping with type: {kind}, {fields}',
        )
    if doc.get('type') != kind:
        msg = f'{path}: type: expected {kind!r}, got {doc.get("type")!r}'
        raise error(msg)
    return doc


def read_mimo_design(
    path: Path,
    *,
    rate_hz: float,
    channels: int | None = None,
    doc: Mapping[str, Any] | None = None,
) -> MimoFirDesign:
    """Read and check a MIMO FIR design file.

    Args:
        path: The design file (:func:`write_mimo_design`'s form).
        rate_hz: The loop rate it must be designed for.
        channels: The number of actuators it must drive (``None``: any).
        doc: Its content, where the caller has read it already.

    Raises:
        MimoFirError: Missing file, or a field (named) that is missing, not numbers, of the
            wrong shape, not finite, for another rate or another number of channels.

    """
    doc = read_channel_design_file(
        path, kind=MIMO_FIR_TYPE, fields='rate_hz, fc_hz, taps', error=MimoFirError, doc=doc
    )
    numbers = {}
    for name in ('rate_hz', 'fc_hz', 'passband_error'):
        value = doc.get(name, math.nan if name == 'passband_error' else None)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            msg = f'{path}: {name}: expected a number, got {value!r}'
            raise MimoFirError(msg)
        numbers[name] = float(value)
    if abs(numbers['rate_hz'] - rate_hz) > 1e-9 * rate_hz:
        msg = (
            f'{path}: rate_hz: designed for {numbers["rate_hz"]:g} Hz, the loop runs at '
            f'{rate_hz:g} Hz'
        )
        raise MimoFirError(msg)
    try:
        taps = np.asarray(doc.get('taps'), dtype=float)
    except (TypeError, ValueError):
        msg = f'{path}: taps: expected a list of square matrices of numbers'
        raise MimoFirError(msg) from None
    if taps.ndim != 3 or taps.shape[0] < 1 or taps.shape[1] != taps.shape[2]:
        msg = f'{path}: taps: expected a list of square matrices, got shape {taps.shape}'
        raise MimoFirError(msg)
    if not np.all(np.isfinite(taps)):
        msg = f'{path}: taps: must be finite'
        raise MimoFirError(msg)
    if channels is not None and taps.shape[1] != channels:
        msg = f'{path}: taps: {taps.shape[1]} channels, the test has {channels} actuators'
        raise MimoFirError(msg)
    return MimoFirDesign(
        taps=taps,
        rate_hz=numbers['rate_hz'],
        fc_hz=numbers['fc_hz'],
        passband_error=numbers['passband_error'],
    )
