"""``extrapolation``: polynomial extrapolation of the desired displacement over the delay.

Horiuchi et al. (1999), *Real-time hybrid experimental system with actuator delay
compensation* (Earthquake Engng Struct Dyn 28:1121-1141), and Horiuchi & Konno (2001): the
command is the desired displacement predicted ``delay_s`` ahead by the polynomial of order
``p`` (1-3) through the last ``p + 1`` desired samples. With ``D = delay_s f_s`` steps, the
Lagrange form gives a fixed FIR in the desired,

``u_k = sum_j h_j x_{k-j}``,  ``h_j = prod_{m != j} (D + m) / (m - j)``,  ``j, m = 0..p``,

exact for a polynomial of order ``p`` (so ``sum h_j = 1``: unit DC gain). Its error on
``sin(w t)`` is Lagrange's remainder, to leading order
``(w T)^(p+1) prod_{m=0..p} (D + m) / (p + 1)!``; its gain grows as ``D^p`` towards Nyquist
(order 3 over 18 steps reaches ~1e4, above the node's default ``gain_limit``; hence the
default order 2).
"""

from __future__ import annotations

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign, check_design
from rths_compensator.registry import CompensatorSpec, CompensatorType, DesignContext
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.params import ParameterSpec

ORDER = ParameterSpec(
    name='extrapolation.order',
    default=2,
    description='Order of the extrapolating polynomial (through order + 1 desired samples).',
    min_value=1,
    max_value=3,
)
DELAY = ParameterSpec(
    name='extrapolation.delay_s',
    default=0.018,
    description='The delay the desired displacement is extrapolated over (s).',
    min_value=0.0,
    max_value=0.1,
)


def lagrange_taps(order: int, steps_ahead: float) -> FloatArray:
    """The taps ``h_0..h_p`` extrapolating ``steps_ahead`` steps from the last ``p + 1``.

    ``h_0`` is set so that the taps sum to 1 exactly (as they do in exact arithmetic).
    """
    d = float(steps_ahead)
    taps = np.array(
        [
            np.prod([(d + m) / (m - j) for m in range(order + 1) if m != j])
            for j in range(order + 1)
        ],
        dtype=float,
    )
    taps[0] = 1.0 - float(np.sum(taps[1:]))
    return taps


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """The Lagrange extrapolation FIR over ``delay_s`` (unit DC gain)."""
    order = int(spec[ORDER.name])
    steps = float(spec[DELAY.name]) * context.rate_hz
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=context.rate_hz,
        num=lagrange_taps(order, steps),
        den=np.array([1.0]),
        parameters=dict(spec.values),
        report={'extrapolation_steps': steps},
    )
    check_design(design, 1.0, 1e-9)
    return design


TYPE = CompensatorType(
    name='extrapolation',
    summary='Polynomial (Lagrange) extrapolation of the desired over the delay (Horiuchi 1999).',
    build=build,
    parameters=(ORDER, DELAY),
    labels={ORDER.name: 'p'},
)
