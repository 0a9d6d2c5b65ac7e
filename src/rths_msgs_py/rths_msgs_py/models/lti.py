"""Helpers between python-control's LTI systems and the coefficient arrays rths stores.

python-control writes discrete transfer functions in powers of ``z`` (and drops leading zero
coefficients); rths's filters, model files and the paper write them in powers of ``z^-1``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from rths_msgs_py.arrays import ComplexArray, FloatArray

if TYPE_CHECKING:
    import control


def state_space_response(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray, points: npt.ArrayLike
) -> ComplexArray:
    """``C (p I - A)^-1 B + D`` at each complex point ``p``: shape ``(points, outputs, inputs)``.

    One LAPACK solve per point, batched; for continuous points ``p = j w`` or discrete ones
    ``p = e^{j w / rate}``. ``B`` and ``D`` are matrices (a vector ``B``: one input), ``C`` a
    matrix. By hand rather than through python-control, whose import is most of a short
    command's start-up, for what is one solve.
    """
    p = np.atleast_1d(np.asarray(points, dtype=complex)).reshape(-1)
    a_m = np.atleast_2d(np.asarray(a, dtype=float))
    b_in = np.asarray(b, dtype=float)
    b_m = b_in.reshape(-1, 1) if b_in.ndim == 1 else b_in  # a vector: one input
    c_m = np.atleast_2d(np.asarray(c, dtype=float))
    d_m = np.asarray(d, dtype=float).reshape(c_m.shape[0], b_m.shape[1])
    pencil = p[:, None, None] * np.eye(a_m.shape[0]) - a_m
    states = np.linalg.solve(pencil, np.broadcast_to(b_m, (p.size, *b_m.shape)))
    return np.asarray(c_m @ states + d_m, dtype=complex)


def z_inverse_coefficients(system: control.LTI) -> tuple[FloatArray, FloatArray]:
    """``(num, den)`` in powers of ``z^-1`` of a proper discrete system, of one length."""
    import control

    tf = control.ss2tf(system) if isinstance(system, control.StateSpace) else system
    nums, dens = control.tfdata(tf)
    num = np.asarray(nums[0][0], dtype=float)
    den = np.asarray(dens[0][0], dtype=float)
    size = max(num.size, den.size)
    return np.pad(num, (size - num.size, 0)), np.pad(den, (size - den.size, 0))


def from_z_inverse(num: npt.ArrayLike, den: npt.ArrayLike, dt: float) -> control.TransferFunction:
    """The discrete transfer function ``num(z^-1) / den(z^-1)``, coefficients from ``z^0``."""
    n = np.atleast_1d(np.asarray(num, dtype=float))
    d = np.atleast_1d(np.asarray(den, dtype=float))
    size = max(n.size, d.size)  # times z^(size - 1): powers of z, one length
    import control

    return control.tf(np.pad(n, (0, size - n.size)), np.pad(d, (0, size - d.size)), dt)


def zero_order_hold(a: npt.ArrayLike, b: npt.ArrayLike, dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact hold of ``x' = A x + B u`` over ``dt``: ``(e^{A dt}, int_0^dt e^{As} ds B)``.

    Both from one matrix exponential, ``expm([[A, B], [0, 0]] dt)``; ``B`` a vector (one
    input, the result a vector) or a matrix. By hand rather than ``control.sample_system``:
    the plants need the hold over part of an interval (a fractional delay) and their own
    output rows.
    """
    a_m = np.atleast_2d(np.asarray(a, dtype=float))
    b_in = np.asarray(b, dtype=float)
    b_m = b_in.reshape(-1, 1) if b_in.ndim == 1 else b_in
    n, p = a_m.shape[0], b_m.shape[1]
    big = np.zeros((n + p, n + p))
    big[:n, :n] = a_m * dt
    big[:n, n:] = b_m * dt
    e = expm(big)
    gamma = e[:n, n:]
    return e[:n, :n], gamma[:, 0] if b_in.ndim == 1 else gamma
