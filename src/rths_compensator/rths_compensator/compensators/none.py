"""``none``: no compensation, the command is the desired displacement."""

from __future__ import annotations

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.registry import (
    CompensatorSpec,
    CompensatorType,
    DesignContext,
    StudyVariants,
)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """``G = 1``."""
    return CompensatorDesign(
        type=spec.type, rate_hz=context.rate_hz, num=np.array([1.0]), den=np.array([1.0])
    )


TYPE = CompensatorType(
    name='none',
    summary='No compensation: the command is the desired displacement.',
    build=build,
    studies={'sweep': StudyVariants(), 'rths': StudyVariants()},
)
