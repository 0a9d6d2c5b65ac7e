"""What the types designed from an identified ARX model share: the inversion of ``A*/B+*``.

Each of ``fir``, ``npz_ignore``, ``zpetc`` and ``zmetc`` inverts the model's poles and stable
zeros (``A*/B+*``, Eqs. 2-3) and differs only in what it does with the unstable zeros ``B-*``;
:func:`design_on_model` does the rest once: load the model, split its zeros, check the result
on the model and predict its performance; :func:`model_inverse_type` makes the registry entry
of a type that is only an inversion.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign, checked_on
from rths_compensator.registry import (
    EPSILON,
    CompensatorSpec,
    CompensatorType,
    DesignContext,
    StudyVariants,
)
from rths_msgs_py.arrays import FloatArray

InversionResult = tuple[FloatArray, FloatArray, dict[str, Any]]
"""``(num, den, report)``: a compensator's polynomials and its own report entries."""
Inversion = Callable[[FloatArray, FloatArray, FloatArray], InversionResult]
"""``(A*, B+*, B-*) -> (num, den, report)``: one type's treatment of the unstable zeros."""


def reverse(poly: FloatArray) -> FloatArray:
    """``B-(z^-1) = z^-q B-*(z)``: the coefficients in reverse order (Table 2)."""
    return np.asarray(poly, dtype=float)[::-1].copy()


def design_on_model(
    spec: CompensatorSpec, context: DesignContext, inversion: Inversion
) -> CompensatorDesign:
    """The design ``inversion`` makes of the model ``spec`` names, checked on that model.

    Raises:
        CompensatorError: The model is refused, or the design fails its checks.

    """
    model = context.model(spec)
    b_plus, b_minus = model.split_zeros()
    # The transport delay z^-d is not invertible either: it belongs with B-* (Eq. 3).
    b_minus = np.r_[np.zeros(model.delay_steps), b_minus]
    num, den, report = inversion(model.a, b_plus, b_minus)
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=context.rate_hz,
        num=np.asarray(num, float),
        den=np.asarray(den, float),
        parameters=dict(spec.values),
        report={
            'unstable_zeros': int(b_minus.size - 1 - model.delay_steps),
            **({'delay_steps': model.delay_steps} if model.delay_steps else {}),
            # which zeros are inverted exactly (B+*) and which only by the type's B-* treatment
            'zeros': [
                {k: r[k] for k in ('magnitude', 'frequency_hz', 'part')} for r in model.zero_table()
            ],
            **report,
        },
    )
    dc_gain = float(np.sum(model.b) / np.sum(model.a))
    # A design whose tolerance was relaxed (an FIR under max_gain) is checked at what it reached.
    epsilon = float(report.get('optimisation', {}).get('epsilon_reached', spec['epsilon']))
    return checked_on(design, model, epsilon=epsilon, dc_gain=dc_gain)


def model_inverse_type(*, name: str, summary: str, inversion: Inversion) -> CompensatorType:
    """The registry entry of a type that is ``inversion`` on the identified model.

    Its parameters are ``model_file`` and ``epsilon`` (the DC-gain check); it takes part in
    the sweep and the RTHS campaign as one design each.
    """

    def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
        return design_on_model(spec, context, inversion)

    return CompensatorType(
        name=name,
        summary=summary,
        build=build,
        parameters=(EPSILON,),
        needs_model=True,
        studies={'sweep': StudyVariants(), 'rths': StudyVariants()},
    )
