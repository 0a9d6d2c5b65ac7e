"""``sample``: the vRTHS benchmark's own sample controller (Silva et al. 2020, Section 4).

A phase-lead feedforward on the target, ``G_T(s) = (50.8316 s + 8570.40) / (s + 8570.40)``,
and a PI feedback on the target's lead minus the measured displacement,
``G_C(s) = 2 + 95 / s``; both discretised by Tustin at the loop rate (python-control), so that
``u = G_C(G_T(y1) - x_m)``. It needs the measurement, so it runs where the loop gives the
compensator the last measured displacement.
"""

from __future__ import annotations

from rths_compensator.design.compensator_design import CompensatorDesign, check_design
from rths_compensator.registry import CompensatorSpec, CompensatorType, DesignContext
from rths_msgs_py.models.lti import z_inverse_coefficients

LEAD = ((50.8316, 8570.40), (1.0, 8570.40))
"""``G_T``: the phase-lead feedforward, ``(num, den)`` in powers of ``s``."""
PI = ((2.0, 95.0), (1.0, 0.0))
"""``G_C``: the PI feedback, ``2 + 95/s``, ``(num, den)`` in powers of ``s``."""


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """``G_T`` and ``G_C`` by Tustin at the loop rate."""
    import control

    dt = 1.0 / context.rate_hz
    lead, pi = control.tf(*LEAD), control.tf(*PI)
    num, den = z_inverse_coefficients(control.sample_system(lead, dt, method='tustin'))
    fb_num, fb_den = z_inverse_coefficients(control.sample_system(pi, dt, method='tustin'))
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=context.rate_hz,
        num=num,
        den=den,
        feedback_num=fb_num,
        feedback_den=fb_den,
        parameters=dict(spec.values),
    )
    check_design(design, None, 0.0)
    return design


TYPE = CompensatorType(
    name='sample',
    summary="The vRTHS benchmark's sample controller: lead feedforward and PI feedback.",
    build=build,
)
