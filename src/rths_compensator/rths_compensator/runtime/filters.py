"""Streaming discrete-time filters: the part of a compensator that runs inside the loop."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError

SMALL_ORDER = 8
"""Filters of at most this many delay elements step in Python floats, longer ones in numpy."""


class FilterError(RthsError, ValueError):
    """Filter coefficients that cannot run (empty, non-finite, zero leading denominator)."""


class StreamingFilter:
    """``Y(z)/X(z) = num(z^-1) / den(z^-1)`` advanced one sample at a time, with state.

    Direct form II transposed, the same recursion as ``scipy.signal.lfilter``; so
    :meth:`step` called sample by sample and :meth:`filter` on a whole array give the same
    output, equal to ``lfilter(num, den, x)`` from rest.

    Args:
        num: Numerator coefficients in powers of ``z^-1``.
        den: Denominator coefficients in powers of ``z^-1`` (``den[0] != 0``).

    """

    def __init__(
        self, num: Sequence[float] | FloatArray, den: Sequence[float] | FloatArray
    ) -> None:
        b = np.atleast_1d(np.asarray(num, dtype=float))
        a = np.atleast_1d(np.asarray(den, dtype=float))
        if b.size == 0 or a.size == 0:
            msg = 'filter coefficients must not be empty'
            raise FilterError(msg)
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
            msg = 'filter coefficients must be finite'
            raise FilterError(msg)
        if a[0] == 0:
            msg = 'leading denominator coefficient must not be zero'
            raise FilterError(msg)
        order = max(b.size, a.size)
        self.num = np.pad(b / a[0], (0, order - b.size))
        self.den = np.pad(a / a[0], (0, order - a.size))
        self._order = order - 1
        self._is_gain = order == 1
        # A short filter keeps its delay elements in Python floats (numpy's per-call cost exceeds
        # its arithmetic), a long one in numpy (only one of the two is used); both compute
        # z[i] + (b x - a y) in that order, the same numbers.
        self._small = 1 < order <= SMALL_ORDER + 1
        self._b, self._a = self.num.tolist(), self.den.tolist()
        self._z: list[float] = []
        self._state = np.zeros(0)
        self.reset()

    @property
    def order(self) -> int:
        """Number of delay elements."""
        return self._order

    @property
    def state(self) -> FloatArray:
        """The delay elements (a copy)."""
        return np.array(self._z) if self._small else self._state.copy()

    def _set_state(self, state: FloatArray) -> None:
        if self._small:
            self._z = [float(v) for v in state]
        else:
            self._state = np.array(state, dtype=float)

    def reset(self) -> None:
        """Return to rest."""
        self._set_state(np.zeros(self.order))

    def step(self, x: float) -> float:
        """Filter one sample."""
        # By hand, not python-control: this runs once per loop step, inside the deadline.
        if self._is_gain:
            return float(self.num[0] * x)
        if self._small:
            b, a, z = self._b, self._a, self._z
            y = b[0] * x + z[0]
            last = len(z) - 1
            # z[i] <- z[i+1] + (b[i+1] x - a[i+1] y), with z[order] = 0
            for i in range(last):
                z[i] = z[i + 1] + (b[i + 1] * x - a[i + 1] * y)
            z[last] = 0.0 + (b[last + 1] * x - a[last + 1] * y)
            return float(y)
        state = self._state
        out = self.num[0] * x + state[0]
        # z[i] <- z[i+1] + (b[i+1] x - a[i+1] y), with z[order] = 0
        state[:-1] = state[1:]
        state[-1] = 0.0
        state += self.num[1:] * x - self.den[1:] * out
        return float(out)

    def prime(self, history: npt.ArrayLike) -> None:
        """Set the state this filter would have after filtering ``history`` from rest."""
        self.reset()
        xs = np.asarray(history, dtype=float).reshape(-1)
        if xs.size and not self._is_gain:
            from scipy.signal import lfilter  # here: a node process starts without it

            _, zf = lfilter(self.num, self.den, xs, zi=self.state)
            self._set_state(zf)

    def filter(self, x: npt.ArrayLike) -> FloatArray:
        """Filter a whole array, continuing from (and updating) the current state."""
        xs = np.asarray(x, dtype=float).reshape(-1)
        if self._is_gain:
            return self.num[0] * xs
        from scipy.signal import lfilter  # here: a node process starts without it

        y, zf = lfilter(self.num, self.den, xs, zi=self.state)
        self._set_state(zf)
        return np.asarray(y, dtype=float)
