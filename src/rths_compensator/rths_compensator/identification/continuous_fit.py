"""Fitting a continuous all-pole model of Eq. 1 to a measured frequency response (Section 4.1).

``T(s) = K / prod_{i=1}^{k} (s - p_i)`` with 3 poles (one real, one complex pair) or 4 poles
(two complex pairs), as Table 3, by nonlinear least squares on the poles and the gain. The
model is compared with the measurement as the digital loop sees it: discretised exactly
(zero-order hold) at the measurement's rate, in its sampling convention (one more step of
delay under ``tick``), so the sampling does not bias the poles. Several starting points are
tried; the best fit is kept.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.plants import ContinuousPlant, discretise
from rths_msgs_py.sampling import DEFAULT_SAMPLING, Sampling


class FitError(RthsError, ValueError):
    """A fit that cannot be made (unsupported pole count, no data in the band)."""


@dataclass(frozen=True, kw_only=True)
class ContinuousFit:
    """A fitted Eq. 1 model and how well it fits."""

    plant: ContinuousPlant
    poles: ComplexArray
    gain: float
    rms_error: float
    """RMS of ``|T_fit - T_measured|`` over the fitted band (relative to DC gain 1)."""
    note: str = ''
    """Why the data do not support this many poles (empty when they do)."""

    def as_dict(self) -> dict[str, object]:
        """JSON/YAML-friendly description."""
        out: dict[str, object] = {
            'poles': [[float(p.real), float(p.imag)] for p in self.poles],
            'K': self.gain,
            'dc_gain': float(self.plant.frequency_response([0.0])[0].real),
            'rms_error': self.rms_error,
        }
        if self.note:
            out['note'] = self.note
        return out


def _poles(theta: FloatArray, k: int) -> ComplexArray:
    if k == 3:
        real = -np.exp(theta[0])
        pair = -np.exp(theta[1]) + 1j * np.exp(theta[2])
        return np.array([real, pair, np.conj(pair)])
    pairs = [-np.exp(theta[i]) + 1j * np.exp(theta[i + 1]) for i in (0, 2)]
    return np.array([pairs[0], np.conj(pairs[0]), pairs[1], np.conj(pairs[1])])


def _poles_and_gain(theta: FloatArray, k: int) -> tuple[ComplexArray, float]:
    poles = _poles(theta, k)
    return poles, float(np.exp(theta[-1]) * np.real(np.prod(-poles)))


def _model(theta: FloatArray, k: int) -> tuple[ContinuousPlant, ComplexArray, float]:
    poles, gain = _poles_and_gain(theta, k)
    return ContinuousPlant.all_pole('fit', tuple(poles), gain), poles, gain


def _starts(k: int) -> list[FloatArray]:
    starts = []
    if k == 3:
        for r, wn, zeta in itertools.product(
            (60.0, 130.0, 250.0), (60.0, 100.0, 180.0), (0.3, 0.6)
        ):
            starts.append(np.log([r, zeta * wn, wn * np.sqrt(1 - zeta**2), 1.0]))
    else:
        for w1, w2, zeta in itertools.product((50.0, 90.0), (150.0, 250.0), (0.3, 0.6)):
            starts.append(
                np.log(
                    [
                        zeta * w1,
                        w1 * np.sqrt(1 - zeta**2),
                        zeta * w2,
                        w2 * np.sqrt(1 - zeta**2),
                        1.0,
                    ]
                )
            )
    return starts


def zoh_all_pole_response(
    poles: ComplexArray, gain: float, *, rate_hz: float, z_inv: ComplexArray
) -> ComplexArray | None:
    """The exact ZOH equivalent of ``gain / prod(s - p_i)`` at ``z_inv = e^(-j w T)``.

    The measurement at tick ``k`` of commands held up to ``k - 1`` (``tick`` sampling). By
    partial fractions of ``G(s)/s``: ``G_zoh(z) = r_0 + (1 - z^-1) sum r_i / (1 - e^(p_i T)
    z^-1)`` with ``r_0 = G(0)`` and ``r_i`` the residue at ``p_i``. Written by hand because the
    fit evaluates it a few thousand times (python-control's discretisation costs 15 ms a call);
    :func:`~rths_msgs_py.models.plants.discretise` gives the same to round-off (tested).

    Returns:
        The response, or ``None`` for poles too close to each other (or to 0) for partial
        fractions to be accurate; the caller then discretises exactly.

    """
    p = np.asarray(poles, dtype=complex)
    scale = float(np.max(np.abs(p)))
    diff = p[:, None] - p[None, :]
    np.fill_diagonal(diff, scale)
    if np.min(np.abs(p)) < 1e-9 * scale or np.min(np.abs(diff)) < 1e-6 * scale:
        return None
    np.fill_diagonal(diff, 1.0)
    r0 = gain / np.prod(-p)
    residues = gain / (p * np.prod(diff, axis=1))
    decay = np.exp(p / rate_hz)
    terms = residues[None, :] / (1.0 - decay[None, :] * z_inv[:, None])
    return r0 + (1.0 - z_inv) * np.sum(terms, axis=1)


def fit_all_pole(
    freqs_hz: npt.ArrayLike,
    response: npt.ArrayLike,
    *,
    poles: int,
    rate_hz: float,
    band_hz: tuple[float, float] = (0.0, 100.0),
    weights: npt.ArrayLike | None = None,
    sampling: Sampling = DEFAULT_SAMPLING,
) -> ContinuousFit:
    """Fit Eq. 1 with ``poles`` = 3 or 4 to a measured response over ``band_hz``.

    Args:
        freqs_hz: Frequencies of the measurement.
        response: Measured desired-to-measured response.
        poles: 3 (real + pair) or 4 (two pairs).
        rate_hz: The loop rate the measurement was taken at.
        band_hz: Frequencies fitted.
        weights: Per-frequency weights (e.g. the coherence).
        sampling: The convention the measurement was recorded in (``tick``: one more step of
            delay than the plant's end-of-hold response).

    """
    from scipy.optimize import least_squares  # here: imported while the ARX fits refine

    if poles not in (3, 4):
        msg = f'poles: only 3 or 4 poles are supported (Table 3), got {poles}'
        raise FitError(msg)
    f = np.asarray(freqs_hz, dtype=float)
    h = np.asarray(response, dtype=complex)
    w = np.ones(f.size) if weights is None else np.asarray(weights, dtype=float)
    mask = (f > band_hz[0]) & (f <= band_hz[1]) & np.isfinite(h) & (w > 0)
    if mask.sum() < 2 * poles:
        msg = f'band_hz: too few frequency points in {band_hz} to fit {poles} poles'
        raise FitError(msg)
    f, h, sw = f[mask], h[mask], np.sqrt(w[mask])

    def sampled(plant: ContinuousPlant) -> ComplexArray:
        return discretise(plant, rate_hz=rate_hz).as_sampled(sampling).frequency_response(f)

    z_inv = np.exp(-2j * np.pi * f / rate_hz)
    # the textbook ZOH equivalent is the tick's response; the end of the hold is a step earlier
    timing = 1.0 if sampling == 'tick' else 1.0 / z_inv

    penalty = np.full(2 * f.size, 1e3 * (1.0 + float(np.max(np.abs(h)))))

    def residual(theta: FloatArray) -> FloatArray:
        if not np.all(np.abs(theta) < MAX_LOG_PARAMETER):  # a pole run off to 0 or infinity
            return penalty
        p, gain = _poles_and_gain(theta, poles)  # the plant itself only for the result
        fast = zoh_all_pole_response(p, gain, rate_hz=rate_hz, z_inv=z_inv)
        if fast is None or not np.all(np.isfinite(fast)):  # poles merged: no model of k poles
            return penalty
        diff = (fast * timing - h) * sw
        return np.r_[diff.real, diff.imag]

    best = None
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        for start in _starts(poles):
            sol = least_squares(residual, start, method='lm', xtol=1e-12, ftol=1e-12, max_nfev=2000)
            if best is None or sol.cost < best.cost:
                best = sol
    assert best is not None
    plant, p, gain = _model(best.x, poles)
    err = sampled(plant) - h
    order = np.argsort(np.abs(p))
    return ContinuousFit(
        plant=plant,
        poles=p[order],
        gain=gain,
        rms_error=float(np.sqrt(np.mean(np.abs(err) ** 2))),
        note=_unsupported(p[order], poles),
    )


MAX_LOG_PARAMETER = 20.0
"""The fit's parameters are logarithms of rad/s (and of the gain): beyond +-20 (a pole below
2e-9 or above 5e8 rad/s) a pole has left the plant's frequencies, and the fit turns back."""

UNDAMPED = 1e-3
"""A pole pair with less damping than this (``-Re p / |p|``) is on the imaginary axis."""


def _unsupported(p: ComplexArray, k: int) -> str:
    """Why the data do not support a fit of ``k`` poles ('' when they do)."""
    undamped = [q for q in p if q.imag > 0 and -q.real < UNDAMPED * abs(q)]
    if undamped:
        return (
            f'a pole pair on the imaginary axis ({undamped[0]:.4g} rad/s, damping under '
            f'{UNDAMPED:g}): the data do not support {k} poles; use the other fit'
        )
    return ''
