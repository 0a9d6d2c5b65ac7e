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
``file``           a design file written by ``rths design``           (as designed)
=================  =================================================  =========================

with the identified plant ``T = B*/A* = B+* B-*/A*`` (Eqs. 2-3; Table 2). A new type is a
module here with a ``TYPE`` (:class:`~rths_compensator.registry.CompensatorType`), imported
below and named in :data:`BUILTIN`.
"""

from __future__ import annotations

from rths_compensator.compensators import (
    design_file,
    fir,
    model_ff,
    none,
    npz_ignore,
    sample,
    zmetc,
    zpetc,
)
from rths_compensator.registry import register

BUILTIN = (none, fir, npz_ignore, zpetc, zmetc, model_ff, sample, design_file)
"""The built-in type modules, in the order the registry lists them."""

for _module in BUILTIN:
    register(_module.TYPE)
