"""``zmetc``: zero-magnitude error tracking, ``G = A* / (B+* B-)`` (Table 2)."""

from __future__ import annotations

import numpy as np

from rths_compensator.compensators.model_inverse import (
    FloatArray,
    InversionResult,
    model_inverse_type,
    reverse,
)


def inversion(a_star: FloatArray, b_plus: FloatArray, b_minus: FloatArray) -> InversionResult:
    """``B-*/B-`` is all-pass: unit magnitude, the phase error left."""
    return a_star, np.convolve(b_plus, reverse(b_minus)), {}


TYPE = model_inverse_type(
    name='zmetc',
    summary='ZMETC: zero-magnitude error tracking (the compensated plant is all-pass).',
    inversion=inversion,
)
