"""A discrete plant's exact response to a whole input record, by blocks (superposition)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import toeplitz

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.plants import DiscretePlant

_BLOCK_STEPS = 64
"""Steps per block of :class:`PlantResponse` (its work grows with it, its carries shrink)."""

_SAFE_STATE = 1e300
"""A bound on a block's states below which none can overflow a double."""


class PlantResponse:
    """A plant's response to a whole input from a state: its outputs at every step, its states.

    The exact discrete solution by superposition over blocks of ``L`` (:data:`_BLOCK_STEPS`) steps:
    within a block, ``y_i = C A^i x + sum_j C A^(i-1-j) B v_j + D v_i`` from the block's first
    state ``x``, for every block in one matrix product each (the forced part: the block's inputs
    through the Toeplitz matrix of the impulse response ``C A^m B``); each block's first state
    is carried from the one before, ``x' = A^L x + sum_j A^(L-1-j) B v_j``.

    The powers of ``A``, the carried states and the free responses ``C A^i x`` are kept in
    ``numpy.longdouble`` (extended precision where the platform has it). A realisation far from
    normal (the companion form of an ARX plant with poles near ``z = 1``: ``|A^i|`` grows a
    thousandfold before it decays, its states are thousands of times its output) would magnify
    their round-off in double precision well beyond that of the stepped recursion, whose
    round-off enters along ``B`` only. The input's convolution with the output's impulse
    response ``C A^m B`` stays in double precision.

    Args:
        plant: The plant.
        x0: The state before the first input, ``(n,)``.
        v: The inputs ``v_0 .. v_{N-1}`` (after the delay line).

    Attributes:
        outputs: ``(N, rows)``: row ``k`` is ``y_k = C x_k + D v_k``.
        safe_steps: The steps whose end states are certainly finite in double precision (a
            bound on each block's states, ``max |A^i| |x| + sum |A^m B| max |v|``, far below
            the largest double): all of them, or those before the first block that might not be.

    """

    def __init__(self, plant: DiscretePlant, x0: FloatArray, v: FloatArray) -> None:
        n, steps, size = plant.order, v.size, _BLOCK_STEPS
        rows = plant.c.shape[0]
        blocks = -(-steps // size)
        ext = np.longdouble
        self._size = size
        self._inputs = np.zeros((blocks, size))
        self._inputs.reshape(-1)[:steps] = v
        self.safe_steps = steps
        self.outputs: FloatArray = v[:, None] * plant.d
        self._starts = np.asarray(x0, dtype=ext).reshape(1, n)
        if n == 0 or steps == 0:
            return
        a = plant.a.astype(ext)
        powers = np.empty((size + 1, n, n), dtype=ext)  # A^0 .. A^size
        powers[0] = np.eye(n)
        for i in range(size):
            powers[i + 1] = a @ powers[i]
        impulse = powers[:size] @ plant.b.astype(ext)  # A^m B
        observed = plant.c.astype(ext) @ powers[:size]  # C A^i, (size, rows, n)
        markov = (observed @ plant.b.astype(ext)).astype(float)  # C A^m B, (size, rows)
        # free[m, i rows + r]: a block's first state m in its output i, row r ((C A^i)[r, m])
        free = observed.transpose(2, 0, 1).reshape(n, size * rows)
        carried = self._inputs.astype(ext) @ impulse[::-1]  # sum_j A^(size-1-j) B v_j
        starts = np.empty((blocks + 1, n), dtype=ext)
        starts[0] = x0
        for k in range(blocks):  # each block starts where the one before ended
            starts[k + 1] = powers[size] @ starts[k] + carried[k]
        response = (starts[:blocks] @ free).astype(float).reshape(blocks, size, rows)
        # forced[j, i, r]: a block's input j in its output i, row r (C A^(i-1-j) B for i > j)
        forced = np.stack(
            [toeplitz(np.zeros(size), np.r_[0.0, markov[:-1, r]]) for r in range(rows)], axis=-1
        )
        # einsum's own loops, not BLAS, whose threads cost more than they give on products this size
        response += np.einsum('bj,jir->bir', self._inputs, forced)
        self.outputs += response.reshape(blocks * size, rows)[:steps]
        growth = np.abs(powers).sum(axis=2).max()  # max_i |A^i| (infinity norm)
        gain = np.abs(impulse).max(axis=1).sum()  # sum_m |A^m B|
        bound = growth * np.abs(starts[:blocks]).max(axis=1)
        bound += gain * np.abs(self._inputs).max(axis=1)
        unsafe = ~(bound < _SAFE_STATE)
        if unsafe.any():
            self.safe_steps = int(np.argmax(unsafe)) * size
        self._starts, self._powers, self._impulse = starts, powers, impulse

    def state(self, step: int) -> FloatArray:
        """The state ``x_step`` (``0 <= step <= N``)."""
        if self._starts.shape[1] == 0 or step == 0:  # a static plant, or the first state
            return np.asarray(self._starts[0], dtype=float)
        block, into = divmod(step, self._size)
        x = self._starts[block]
        if into:
            inputs = self._inputs[block, :into].astype(np.longdouble)
            x = self._powers[into] @ x + inputs @ self._impulse[into - 1 :: -1]
        return np.asarray(x, dtype=float)
