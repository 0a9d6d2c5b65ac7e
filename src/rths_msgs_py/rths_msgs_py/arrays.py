"""The numpy array types of rths's type hints, defined once for every package."""

from __future__ import annotations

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
