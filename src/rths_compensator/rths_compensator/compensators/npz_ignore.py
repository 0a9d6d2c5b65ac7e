"""``npz_ignore``: the nonminimum-phase zeros ignored, ``G = A* / (B+* B-*(1))`` (Table 2)."""

from __future__ import annotations

import numpy as np

from rths_compensator.compensators.model_inverse import (
    FloatArray,
    InversionResult,
    model_inverse_type,
)


def inversion(a_star: FloatArray, b_plus: FloatArray, b_minus: FloatArray) -> InversionResult:
    """``A* / B-*(1)`` over ``B+*``: unit DC gain, the unstable zeros left in the plant."""
    return a_star / float(np.sum(b_minus)), b_plus, {}


TYPE = model_inverse_type(
    name='npz_ignore',
    summary='NPZ-Ignore: poles and stable zeros inverted, unstable zeros kept at unit DC gain.',
    inversion=inversion,
)
