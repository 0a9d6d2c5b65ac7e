"""The MIMO FIR by the paper's convex problem, generalised to a matrix of channels.

The FIR matrix ``G(z) = sum_k G_k z^-k`` of :mod:`rths_compensator.design.mimo_fir` makes the
compensated plant ``T = P G``. Here it is chosen, as the paper chooses its one-channel FIR
(Eqs. 10-14), by a second-order cone program over every entry of ``T - I``:

* LS, WLS (Eq. 10): minimise ``sum_pass |T_ij - delta_ij|^2 + w sum_stop |T_ij|^2``, ``w`` the
  stopband weight (WLS: the paper's passband weight of 1000 over a stopband weight of 1);
* MiniMax (Eq. 11): minimise the largest ``|T_ij|`` over the stopband;

subject to

* the steady state (Eq. 12): ``|T(1) - I|`` entrywise within ``epsilon`` (0: exact),
* each channel's passband (Eqs. 13-14 pointwise, as the one-channel design writes them):
  ``|T_jj(f) - 1| <= channel_bound`` on ``0..fc``, which bounds the magnitude error and the
  phase (``asin``),
* the coupling: ``|T_ij(f)| <= coupling_bound`` on ``0..fc`` for ``i != j``,
* the gain: ``|G_lj(f)| <= max_gain`` for every entry on a grid to Nyquist.

Every bound is on one column of ``T`` at a time (column ``j`` depends only on column ``j`` of
``G``), so the program splits into one cone program per column, each solved by Clarabel
through cvxpy and verified afterwards on its grids: an infeasible column is refused with the
bound that makes it so, an inaccurate one is refused, never returned.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from rths_compensator.design.mimo_fir import (
    MimoFirDesign,
    MimoFirError,
    design_grids,
    square_responses,
)
from rths_msgs_py.arrays import ComplexArray, FloatArray

SCHEMES = ('ls', 'wls', 'mm')
WLS_PASSBAND_WEIGHT = 1000.0
"""WLS's passband weight over its stopband weight of 1 (the paper's)."""
GAIN_POINTS = 512
"""Frequencies of the gain bound's grid, 0 to Nyquist."""
VERIFY_SLACK = 1e-6
"""Relative slack of a bound when a solution is verified."""
GAIN_MARGIN = 0.02
"""The gain bound is imposed this much below ``max_gain`` on its grid, so that it holds between
the grid's points (verified on a grid eight times finer)."""


@dataclass(frozen=True, kw_only=True)
class MimoFirProblem:
    """The convex MIMO FIR problem's settings (module docstring).

    Attributes:
        n_taps: Taps of each entry of ``G``.
        fc_hz: The passband's edge.
        rate_hz: The loop rate.
        scheme: ``ls``, ``wls`` or ``mm``.
        stopband_weight: ``w`` of LS (relative to the passband, per point).
        epsilon: Entrywise bound of ``|T(1) - I|`` (0: the steady state exact).
        channel_bound: Bound of ``|T_jj - 1|`` on the passband (None: none).
        coupling_bound: Bound of ``|T_ij|``, ``i != j``, on the passband (None: none).
        max_gain: Bound of every ``|G_lj|`` to Nyquist (None: none).

    """

    n_taps: int
    fc_hz: float
    rate_hz: float
    scheme: str = 'ls'
    stopband_weight: float = 1e-4
    epsilon: float = 0.0
    channel_bound: float | None = None
    coupling_bound: float | None = None
    max_gain: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.n_taps, bool) or not isinstance(self.n_taps, int) or self.n_taps < 1:
            msg = f'n_taps: must be a positive integer, got {self.n_taps!r}'
            raise MimoFirError(msg)
        nyquist = self.rate_hz / 2
        if not (math.isfinite(self.fc_hz) and 0.0 < self.fc_hz < nyquist):
            msg = f'fc_hz: must be between 0 and the Nyquist frequency {nyquist:g} Hz'
            raise MimoFirError(msg)
        if self.scheme not in SCHEMES:
            msg = f'scheme: must be one of {", ".join(SCHEMES)}, got {self.scheme!r}'
            raise MimoFirError(msg)
        for name in ('stopband_weight', 'epsilon'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                msg = f'{name}: must be a number >= 0, got {value!r}'
                raise MimoFirError(msg)
        for name in ('channel_bound', 'coupling_bound', 'max_gain'):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                msg = f'{name}: must be a positive number, got {value!r}'
                raise MimoFirError(msg)
        if self.scheme == 'mm' and self.channel_bound is None:
            msg = 'channel_bound: MiniMax minimises the stopband only; bound the passband'
            raise MimoFirError(msg)

    @property
    def passband_hz(self) -> FloatArray:
        """The passband's grid, ``0..fc`` (the closed-form design's)."""
        return design_grids(self.fc_hz, self.rate_hz)[0]

    @property
    def stopband_hz(self) -> FloatArray:
        """The stopband's grid, above ``fc`` to Nyquist."""
        return design_grids(self.fc_hz, self.rate_hz)[1]

    def basis(self, f: FloatArray) -> ComplexArray:
        """``e^{-j w k}``, ``(frequencies, n_taps)``."""
        return np.exp(-2j * np.pi * np.outer(f, np.arange(self.n_taps)) / self.rate_hz)


@dataclass(frozen=True, kw_only=True)
class MimoFirReport:
    """What a convex design reached, on its grids (predicted on the plant it was designed on).

    Attributes:
        passband_error: Largest ``|T_ij - delta_ij|`` on the passband.
        channel_error: Largest ``|T_jj - 1|`` on the passband.
        coupling: Largest ``|T_ij|``, ``i != j``, on the passband.
        stopband_peak: Largest ``|T_ij|`` on the stopband.
        steady_state_error: Largest ``|T(1) - I|`` entry.
        peak_gain: Largest ``|G_lj|`` on a grid eight times the gain bound's.
        solve_time_s: The cone programs' time.

    """

    passband_error: float
    channel_error: float
    coupling: float
    stopband_peak: float
    steady_state_error: float
    peak_gain: float
    solve_time_s: float


def design_mimo_fir_convex(
    plant: Callable[[FloatArray], ComplexArray], problem: MimoFirProblem
) -> tuple[MimoFirDesign, MimoFirReport]:
    """The FIR matrix of ``problem`` for a plant given by its frequency response.

    Raises:
        MimoFirError: A plant that is not square, or a column whose program is infeasible or
            not solved accurately (which column, which bound, the solver's status).

    """
    import cvxpy as cp

    passband, stopband = problem.passband_hz, problem.stopband_hz
    p_pass, p_stop = square_responses(plant, passband, stopband)
    channels = p_pass.shape[1]
    n = problem.n_taps
    gain_f = np.linspace(0.0, problem.rate_hz / 2, GAIN_POINTS + 1)
    gain_basis = problem.basis(gain_f)
    taps = np.zeros((n, channels, channels))
    started = time.perf_counter()
    weight = (
        problem.stopband_weight
        if problem.scheme == 'ls'
        else 1.0 / WLS_PASSBAND_WEIGHT
        if problem.scheme == 'wls'
        else 0.0
    ) * (passband.size / stopband.size)

    def rows(response: ComplexArray, f: FloatArray, output: int) -> ComplexArray:
        # T_output,column(f) = sum_l P[f, output, l] (basis(f) @ g_l): (f, channels * n)
        return np.einsum('fl,fk->flk', response[:, output, :], problem.basis(f)).reshape(
            f.size, channels * n
        )

    from scipy.linalg import solve_triangular

    passing = [rows(p_pass, passband, i) for i in range(channels)]
    stopping = [rows(p_stop, stopband, i) for i in range(channels)]
    root = math.sqrt(weight) if weight > 0 else 1.0  # MiniMax: the basis only
    gain_rows = []
    if problem.max_gain is not None:
        for l_input in range(channels):
            block = np.zeros((gain_f.size, channels * n), dtype=complex)
            block[:, l_input * n : (l_input + 1) * n] = gain_basis / (
                problem.max_gain * (1 - GAIN_MARGIN)
            )
            gain_rows.append(block)
    for column in range(channels):
        # The program in the coordinates z = R g, R the QR factor of every row a bound or the
        # objective is made of (the gain's over max_gain): each row is then of order one in z,
        # whatever the plant's scale and the taps' size.
        blocks = [passing[i] for i in range(channels)] + [root * s for s in stopping]
        a = np.vstack([part for b in blocks for part in (b.real, b.imag)])
        target = np.zeros(a.shape[0])
        target[2 * column * passband.size : (2 * column + 1) * passband.size] = 1.0
        stacked = np.vstack([a, *(part for b in gain_rows for part in (b.real, b.imag))])
        # mode='r' gives R alone; numpy's stubs type every mode as a QRResult
        r = cast('FloatArray', np.linalg.qr(stacked, mode='r'))

        def in_z(m: FloatArray, r: FloatArray = r) -> FloatArray:
            return np.asarray(solve_triangular(r, m.T, trans='T').T, dtype=float)

        z = cp.Variable(channels * n)
        constraints = []
        for i in range(channels):
            want = 1.0 if i == column else 0.0
            re, im = in_z(passing[i].real), in_z(passing[i].imag)
            dc = re[0] @ z - want  # T(1): the first passband point is 0 Hz
            constraints.append(dc == 0 if problem.epsilon == 0 else cp.abs(dc) <= problem.epsilon)
            bound = problem.channel_bound if i == column else problem.coupling_bound
            if bound is not None:
                constraints.append(cp.norm(cp.vstack([re @ z - want, im @ z]), 2, axis=0) <= bound)
        for block in gain_rows:  # |G_l,column| / max_gain <= 1
            constraints.append(
                cp.norm(cp.vstack([in_z(block.real) @ z, in_z(block.imag) @ z]), 2, axis=0) <= 1.0
            )
        if problem.scheme == 'mm':
            t = cp.Variable()
            for i in range(channels):
                re, im = in_z(stopping[i].real), in_z(stopping[i].imag)
                constraints.append(cp.norm(cp.vstack([re @ z, im @ z]), 2, axis=0) <= t)
            objective = cp.Minimize(t)
        else:
            # |A_z z - b|^2 = |R1 z - Q1^T b|^2 + a constant, A_z = Q1 R1 (square, small)
            q1, r1 = np.linalg.qr(in_z(a))
            objective = cp.Minimize(cp.sum_squares(r1 @ z - q1.T @ target))
        program = cp.Problem(objective, constraints)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')  # the status is checked here
                program.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as err:
            msg = f'column {column + 1}: the solver failed ({err}); refused'
            raise MimoFirError(msg) from None
        if program.status in ('infeasible', 'infeasible_inaccurate'):
            msg = (
                f'column {column + 1}: infeasible: no {n}-tap FIR meets the bounds (channel '
                f'{problem.channel_bound}, coupling {problem.coupling_bound}, max_gain '
                f'{problem.max_gain}, epsilon {problem.epsilon:g}); relax one or add taps'
            )
            raise MimoFirError(msg)
        if program.status != 'optimal' or z.value is None:
            msg = f'column {column + 1}: not solved accurately ({program.status}); refused'
            raise MimoFirError(msg)
        g = solve_triangular(r, np.asarray(z.value, dtype=float))
        taps[:, :, column] = np.asarray(g, dtype=float).reshape(channels, n).T
    design = MimoFirDesign(
        taps=taps, rate_hz=problem.rate_hz, fc_hz=problem.fc_hz, passband_error=0.0
    )
    report = _report(design, plant, problem, time.perf_counter() - started)
    _verify(report, problem)
    return (
        MimoFirDesign(
            taps=taps,
            rate_hz=problem.rate_hz,
            fc_hz=problem.fc_hz,
            passband_error=report.passband_error,
        ),
        report,
    )


def _report(
    design: MimoFirDesign,
    plant: Callable[[FloatArray], ComplexArray],
    problem: MimoFirProblem,
    seconds: float,
) -> MimoFirReport:
    passband, stopband = problem.passband_hz, problem.stopband_hz
    t_pass = np.einsum('fij,fjk->fik', plant(passband), design.frequency_response(passband))
    t_stop = np.einsum('fij,fjk->fik', plant(stopband), design.frequency_response(stopband))
    eye = np.eye(t_pass.shape[1])
    error = np.abs(t_pass - eye)
    diagonal = np.einsum('fii->fi', error)
    off = error * (1 - eye)
    fine = np.linspace(0.0, problem.rate_hz / 2, 8 * GAIN_POINTS + 1)
    return MimoFirReport(
        passband_error=float(np.max(error)),
        channel_error=float(np.max(diagonal)),
        coupling=float(np.max(off)),
        stopband_peak=float(np.max(np.abs(t_stop))),
        steady_state_error=float(np.max(error[0])),
        peak_gain=float(np.max(np.abs(design.frequency_response(fine)))),
        solve_time_s=seconds,
    )


def _verify(report: MimoFirReport, problem: MimoFirProblem) -> None:
    """Refuse a solution that misses a bound on its grids (the solver's tolerance allowed)."""
    checks = (
        ('epsilon', report.steady_state_error, problem.epsilon, 1e-7),
        ('channel_bound', report.channel_error, problem.channel_bound, 0.0),
        ('coupling_bound', report.coupling, problem.coupling_bound, 0.0),
    )
    for name, value, bound, floor in checks:
        if bound is not None and value > bound * (1 + VERIFY_SLACK) + floor:
            msg = f'{name}: the solution reaches {value:.6g} against {bound:g}; refused'
            raise MimoFirError(msg)
    if problem.max_gain is not None and report.peak_gain > problem.max_gain * (1 + VERIFY_SLACK):
        msg = (
            f'max_gain: the solution reaches {report.peak_gain:.6g} between the grid points '
            f'against {problem.max_gain:g}; refused'
        )
        raise MimoFirError(msg)
