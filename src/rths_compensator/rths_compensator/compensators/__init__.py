"""The built-in compensator types, one module each, registered in this order.

=================  =================================================  =========================
type               compensator G                                      compensated plant T G
=================  =================================================  =========================
``none``           1                                                  T
``fir``            A*/B+* . H, H an n-tap FIR (Eqs. 6-14)             B-* H
``npz_ignore``     A* / (B+* B-*(1))                                  B-*/B-*(1)
``zpetc``          A* B- / (B+* B-*(1)^2), B- = z^-q B-*(z)           B-* B- / B-*(1)^2
``zmetc``          A* / (B+* B-)                                      B-*/B- (all-pass)
``model_ff``       alpha^k prod(s - p_i) / prod(s - alpha p_i)        alpha^k K / prod(s-alpha p_i)
``sample``         G_C (G_T y1 - x_m): the vRTHS benchmark's controller  (closed loop)
``extrapolation``  Lagrange extrapolation over delay_s (Horiuchi)     T G
``ats``            a0 x + a1 x' + a2 x'', LS-fitted online (Chae)     T G, G adapted
``amb``            a0 x + .. + a3 x''', gradient online (Fermandois)  T G, G adapted
``rodeac``         theta^T (x_k .. x_k-3), RLS inverse FIR (Quiroz)   T G, G adapted
``file``           a design file written by ``rths design``           (as designed)
=================  =================================================  =========================

with the identified plant ``T = B*/A* = B+* B-*/A*`` (Eqs. 2-3; Table 2). A new type is a
module here with a ``TYPE`` (:class:`~rths_compensator.registry.CompensatorType`), imported
below and named in :data:`BUILTIN`.
"""

from __future__ import annotations

from rths_compensator.compensators import (
    amb,
    ats,
    design_file,
    extrapolation,
    fir,
    model_ff,
    none,
    npz_ignore,
    rodeac,
    sample,
    zmetc,
    zpetc,
)
from rths_compensator.registry import register

BUILTIN = (
    none,
    fir,
    npz_ignore,
    zpetc,
    zmetc,
    model_ff,
    sample,
    extrapolation,
    ats,
    amb,
    rodeac,
    design_file,
)
"""The built-in type modules, in the order the registry lists them."""

for _module in BUILTIN:
    register(_module.TYPE)
