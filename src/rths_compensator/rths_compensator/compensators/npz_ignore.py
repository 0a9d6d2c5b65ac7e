"""``npz_ignore``: the nonminimum-phase zeros ignored, ``G = A* / (B+* B-*(1))`` (Table 2)."""

from __future__ import annotations

import numpy as np

from rths_compensator.compensators.model_inverse import FloatArray, design_on_model
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.registry import (
    EPSILON,
    CompensatorSpec,
    CompensatorType,
    DesignContext,
    StudyVariants,
)


def inversion(a_star: FloatArray, b_plus: FloatArray, b_minus: FloatArray) -> tuple:
    """``A* / B-*(1)`` over ``B+*``: unit DC gain, the unstable zeros left in the plant."""
    return a_star / float(np.sum(b_minus)), b_plus, {}


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """NPZ-Ignore on the identified model."""
    return design_on_model(spec, context, inversion)


TYPE = CompensatorType(
    name='npz_ignore',
    summary='NPZ-Ignore: poles and stable zeros inverted, unstable zeros kept at unit DC gain.',
    build=build,
    parameters=(EPSILON,),
    needs_model=True,
    studies={'sweep': StudyVariants(), 'rths': StudyVariants()},
)
