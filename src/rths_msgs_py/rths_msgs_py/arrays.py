"""The numpy array types of rths's type hints, defined once for every package."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
"""An array of float64: signals, coefficients, matrices."""
ComplexArray = npt.NDArray[np.complex128]
"""An array of complex128: frequency responses, poles and zeros."""
IntArray = npt.NDArray[np.int64]
"""An array of int64: step indices, counts."""
BoolArray = npt.NDArray[np.bool_]
"""An array of booleans: masks."""


def all_finite(values: FloatArray) -> bool:
    """Whether every element is finite: one sum when they are (a loop step's check).

    The sum of finite values is finite unless it overflows; only then, or when one is not
    finite, are the elements looked at one by one.
    """
    if math.isfinite(float(np.add.reduce(values, axis=None))):
        return True
    return bool(np.isfinite(values).all())
