"""``zpetc``: zero-phase error tracking, ``G = A* B- / (B+* B-*(1)^2)`` (Table 2)."""

from __future__ import annotations

import numpy as np

from rths_compensator.compensators.model_inverse import (
    FloatArray,
    InversionResult,
    model_inverse_type,
    reverse,
)


def inversion(a_star: FloatArray, b_plus: FloatArray, b_minus: FloatArray) -> InversionResult:
    """``B-* B-`` is zero-phase: the compensated plant lags exactly ``q`` steps."""
    gain_1 = float(np.sum(b_minus))
    num = np.convolve(a_star, reverse(b_minus)) / gain_1**2
    return num, b_plus, {'zpetc_delay_steps': int(b_minus.size - 1)}


TYPE = model_inverse_type(
    name='zpetc',
    summary='ZPETC: zero-phase error tracking (the unstable zeros as a q-step lag).',
    inversion=inversion,
)
