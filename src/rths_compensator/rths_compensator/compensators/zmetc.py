"""``zmetc``: zero-magnitude error tracking, ``G = A* / (B+* B-)`` (Table 2)."""

from __future__ import annotations

import numpy as np

from rths_compensator.compensators.model_inverse import FloatArray, design_on_model, reverse
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.registry import (
    EPSILON,
    CompensatorSpec,
    CompensatorType,
    DesignContext,
    StudyVariants,
)


def inversion(a_star: FloatArray, b_plus: FloatArray, b_minus: FloatArray) -> tuple:
    """``B-*/B-`` is all-pass: unit magnitude, the phase error left."""
    return a_star, np.convolve(b_plus, reverse(b_minus)), {}


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """ZMETC on the identified model."""
    return design_on_model(spec, context, inversion)


TYPE = CompensatorType(
    name='zmetc',
    summary='ZMETC: zero-magnitude error tracking (the compensated plant is all-pass).',
    build=build,
    parameters=(EPSILON,),
    needs_model=True,
    studies={'sweep': StudyVariants(), 'rths': StudyVariants()},
)
