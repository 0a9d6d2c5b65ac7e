"""The optimal FIR compensator's filter H (the paper's Section 3, Eqs. 6-14).

``G_FIR = A*/B+* . H`` (Eq. 6) with ``H(z^-1) = h_1 + ... + h_n z^-(n-1)`` (Eq. 7) makes the
compensated plant ``T_com = B-* . H`` (Eq. 8). On ``N`` frequencies from 0 to Nyquist
(passband ``0..fc``, stopband ``fc..Nyquist``) the schemes are

* LS / WLS (Eq. 10): minimise ``sum_i w_i |T_com(f_i) - 1|^2`` with ``w = 1`` everywhere
  (LS) or ``w = 1000`` in the passband and 1 in the stopband (WLS);
* MM (Eq. 11): minimise ``max |T_com(f_i)|`` over the stopband;

all under the constraints of Eqs. 12-14 (unit steady-state gain, unit passband magnitude, zero
passband phase) with a tolerance ``epsilon``. Written pointwise as ``|T_com(f_i) - 1| <= eps``
(DC and every passband point), which bounds both the magnitude error and the phase
(``|arg T| <= asin(eps)``), the problems are convex: a second-order cone program, solved to
its global optimum (:func:`design_convex`) from the cone matrices built here (their structure
is fixed, so a modelling layer's canonicalisation would only cost time). The paper's literal
formulation (Eqs. 12-14 as aggregate norms of magnitude and phase errors) is solved with SLSQP
as a cross-check (:func:`design_slsqp`).

Conditioning: ``B-*`` is of order 1e-5 (the plant's gain) and the taps of order 1e5, so the
unknown is scaled, ``x = g h`` with ``g = |B-*(1)|``; the least-squares objective is reduced
to an ``n x n`` Cholesky factor (of a Toeplitz matrix: the basis is a Fourier one); every
solver status is checked and the constraints are verified afterwards: an inaccurate or
infeasible result is refused, never returned.

Every constraint is a three-dimensional second-order cone whose rows are dense in the taps
(thousands of them with a gain bound), so the cone programs are solved by a dense
interior-point method (:func:`dense_ipm`: one matrix product and one Cholesky factor an
iteration), where Clarabel's sparse factorisation takes the dense rows one at a time;
Clarabel solves what it does not finish (an infeasible problem, say) and says why.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal, overload

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import BoolArray, ComplexArray, FloatArray
from rths_msgs_py.blas import one_blas_thread
from rths_msgs_py.errors import RthsError

SCHEMES = ('ls', 'wls', 'mm')
WLS_PASSBAND_WEIGHT = 1000.0
DEFAULT_EPSILON = 0.05
"""The tolerance of Eqs. 12-14 unless one is given. The paper does not give its own; 0.05
(|T_com - 1| <= 5 %, phase within 2.9 deg) keeps every one of the paper's 72 designs
feasible on the Eq. 16 numerator. The node, ``rths design`` and ``rths sweep`` share it."""
CONSTRAINT_SLACK = 1e-6
"""Relative slack allowed when the constraints are verified after a solve."""
GAIN_GRID_FACTOR = 2
"""The gain bound is imposed on a grid this much finer than the design grid, with a margin of
``GAIN_MARGIN``, and verified on one ``GAIN_CHECK_FACTOR`` times finer (the gain's ripple
between the imposed points stays inside the margin)."""
GAIN_CHECK_FACTOR = 8
GAIN_MARGIN = 1e-3
SOLVE_BYTES_PER_TAP_POINT = {'ls': 120.0, 'wls': 120.0, 'mm': 560.0}
"""Memory a convex solve takes per tap and frequency point, by scheme (cvxpy's canonical
form and Clarabel's factorisation), measured with the peak RSS of ``rths design`` at
n x N from 200 x 1024 to 800 x 4096 (docs/methods.md); a little above the largest seen."""
MEMORY_SHARE = 0.8
"""A design may use at most this share of the memory the system has available."""


MAX_RELAXED_EPSILON = 0.5
"""Under a gain bound the passband tolerance may relax to this at most; a bound that needs more
is refused with the smallest bound that meets it."""


class DesignError(RthsError, ValueError):
    """A design that cannot be made (infeasible, solver failure, bad parameters)."""


@dataclass(frozen=True, kw_only=True)
class FirProblem:
    """One FIR design problem.

    Attributes:
        b_minus: ``B-*`` in powers of ``z^-1`` (the unstable-zero part with the gain, Eq. 3).
        rate_hz: Loop rate.
        n_taps: ``n``, the number of FIR parameters.
        fc_hz: Cut-off ``f_c`` between passband and stopband.
        scheme: ``ls``, ``wls`` or ``mm``.
        epsilon: Tolerance of Eqs. 12-14.
        n_freq: Number ``N`` of frequency points from 0 to Nyquist.
        stopband_bound: Optional bound on ``|T_com|`` over the stopband (``None``: no bound).
        max_gain: Optional bound on the compensator's gain ``|G(f)|`` at every frequency
            (``None``: no bound); needs ``prefix``.
        prefix: ``(A*, B+*)`` in powers of ``z^-1``: ``G = A*/B+* . H`` (Eq. 6), for the gain.

    """

    b_minus: FloatArray = field(repr=False)
    rate_hz: float
    n_taps: int
    fc_hz: float
    scheme: str = 'ls'
    epsilon: float = DEFAULT_EPSILON
    n_freq: int = 1024
    stopband_bound: float | None = None
    max_gain: float | None = None
    prefix: tuple[FloatArray, FloatArray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            msg = f'scheme: must be one of {", ".join(SCHEMES)}, got {self.scheme!r}'
            raise DesignError(msg)
        if self.n_taps < 1:
            msg = f'n_taps: must be >= 1, got {self.n_taps}'
            raise DesignError(msg)
        if not 0 < self.fc_hz < self.rate_hz / 2:
            msg = (
                f'fc_hz: must be between 0 and Nyquist ({self.rate_hz / 2:g} Hz), got {self.fc_hz}'
            )
            raise DesignError(msg)
        if not 0 < self.epsilon < 1:
            msg = f'epsilon: must be in (0, 1), got {self.epsilon}'
            raise DesignError(msg)
        if self.n_freq < 16:
            msg = f'n_freq: need at least 16 frequency points, got {self.n_freq}'
            raise DesignError(msg)
        if self.stopband_bound is not None and self.stopband_bound <= 0:
            msg = f'stopband_bound: must be positive, got {self.stopband_bound}'
            raise DesignError(msg)
        if self.max_gain is not None and (not np.isfinite(self.max_gain) or self.max_gain <= 0):
            msg = f'max_gain: must be a positive number, got {self.max_gain}'
            raise DesignError(msg)
        if self.max_gain is not None and self.prefix is None:
            msg = 'max_gain: the bound on |G| needs the prefix A*/B+* of the design'
            raise DesignError(msg)
        b = np.asarray(self.b_minus, dtype=float)
        if b.ndim != 1 or b.size == 0 or not np.all(np.isfinite(b)) or not np.any(b):
            msg = 'b_minus: must be a non-zero list of finite coefficients'
            raise DesignError(msg)

    @property
    def freqs_hz(self) -> FloatArray:
        """The ``N`` design frequencies, 0 to Nyquist."""
        return np.linspace(0.0, self.rate_hz / 2, self.n_freq)

    @property
    def passband(self) -> BoolArray:
        """Points of ``0..fc`` (DC included)."""
        return self.freqs_hz <= self.fc_hz

    @property
    def scale(self) -> float:
        """``g``: the unknown is ``x = g h``."""
        b = np.asarray(self.b_minus, dtype=float)
        dc = abs(float(np.sum(b)))
        return dc if dc > 1e-12 * np.max(np.abs(b)) else float(np.max(np.abs(b)))

    def weights(self) -> FloatArray:
        """Eq. 10 weights of the scheme."""
        w = np.ones(self.n_freq)
        if self.scheme == 'wls':
            w[self.passband] = WLS_PASSBAND_WEIGHT
        return w

    @functools.cached_property
    def _front(self) -> ComplexArray:
        """``B-*(f_i) / g`` on the design grid."""
        zinv = np.exp(-2j * np.pi * self.freqs_hz / self.rate_hz)
        front = np.polyval(np.asarray(self.b_minus, dtype=float)[::-1], zinv) / self.scale
        return np.asarray(front, dtype=complex)  # complex already: numpy's stubs say float

    def matrix(self) -> ComplexArray:
        """``T_com(f_i) = M_i x``: ``M[i, k] = B-*(f_i) e^{-j w_i k} / g``."""
        w = 2 * np.pi * self.freqs_hz / self.rate_hz
        return self._front[:, None] * np.exp(-1j * np.outer(w, np.arange(self.n_taps)))

    def response(self, x: FloatArray) -> ComplexArray:
        """``T_com`` on the design grid for the unknown ``x``: ``matrix() @ x``, by an FFT."""
        return self._front * taps_response(x, self.n_freq)

    def gain_freqs_hz(self, factor: int = GAIN_GRID_FACTOR) -> FloatArray:
        """A grid ``factor`` times finer than the design grid, for the gain bound."""
        return np.linspace(0.0, self.rate_hz / 2, factor * (self.n_freq - 1) + 1)

    def _gain_front(self, freqs_hz: FloatArray) -> ComplexArray:
        """``A*/B+*(f) / g``.

        Raises:
            DesignError: No prefix (see ``max_gain``).

        """
        if self.prefix is None:
            msg = 'max_gain: the bound on |G| needs the prefix A*/B+* of the design'
            raise DesignError(msg)
        zinv = np.exp(-2j * np.pi * freqs_hz / self.rate_hz)
        a_star, b_plus = (np.asarray(c, dtype=float)[::-1] for c in self.prefix)
        front = np.polyval(a_star, zinv) / np.polyval(b_plus, zinv) / self.scale
        return np.asarray(front, dtype=complex)  # complex already: numpy's stubs say float

    def gain_matrix(self, factor: int = GAIN_GRID_FACTOR) -> ComplexArray:
        """``G(f_i) = K_i x`` on :meth:`gain_freqs_hz`: ``A*/B+*(f_i) e^{-j w_i k} / g``.

        Raises:
            DesignError: No prefix (see ``max_gain``).

        """
        f = self.gain_freqs_hz(factor)
        w = 2 * np.pi * f / self.rate_hz
        return self._gain_front(f)[:, None] * np.exp(-1j * np.outer(w, np.arange(self.n_taps)))

    def gain(self, x: FloatArray, factor: int = GAIN_CHECK_FACTOR) -> ComplexArray:
        """``G`` on the grid ``factor`` times finer for the unknown ``x``, by an FFT.

        Raises:
            DesignError: No prefix (see ``max_gain``).

        """
        n_points = factor * (self.n_freq - 1) + 1
        return self._gain_front(self.gain_freqs_hz(factor)) * taps_response(x, n_points)


def taps_response(x: FloatArray, n_points: int) -> ComplexArray:
    """``sum_k x_k e^{-j w k}`` at ``n_points`` frequencies ``w`` from 0 to Nyquist (an FFT).

    Taps beyond the FFT's length are folded onto it: at its own frequencies the sum is the same.
    """
    length = 2 * (n_points - 1)
    x = np.asarray(x, dtype=float)
    if x.size > length:
        x = np.pad(x, (0, -x.size % length)).reshape(-1, length).sum(axis=0)
    return np.fft.rfft(x, n=length)


@dataclass(frozen=True, kw_only=True)
class FirSolution:
    """A solved FIR design: the taps and how they meet the problem."""

    h: FloatArray = field(repr=False)
    solver: str
    status: str
    objective: float
    solve_time_s: float
    residuals: dict[str, float | str]

    def as_dict(self) -> dict[str, Any]:
        """Report entries."""
        return {
            'solver': self.solver,
            'status': self.status,
            'objective': self.objective,
            'solve_time_s': self.solve_time_s,
            **self.residuals,
        }


def objective_value(problem: FirProblem, t_com: ComplexArray) -> float:
    """The scheme's objective (Eq. 10 normalised by the weights' sum, or Eq. 11)."""
    if problem.scheme == 'mm':
        return float(np.max(np.abs(t_com[~problem.passband])))
    w = problem.weights()
    return float(np.sum(w * np.abs(t_com - 1) ** 2) / np.sum(w))


def residuals(problem: FirProblem, t_com: ComplexArray) -> dict[str, float | str]:
    """How ``T_com`` meets Eqs. 12-14 (and the pointwise form), and its stopband peak."""
    p = problem.passband
    return {
        'eq12_dc_error': float(abs(t_com[0] - 1)),
        'eq13_passband_magnitude': float(np.sqrt(np.sum((np.abs(t_com[p]) - 1) ** 2))),
        'eq14_passband_phase': float(np.sqrt(np.sum(np.angle(t_com[p]) ** 2))),
        'max_passband_error': float(np.max(np.abs(t_com[p] - 1))),
        'stopband_peak_gain': float(np.max(np.abs(t_com[~p]))),
    }


def _verify(
    problem: FirProblem, t_com: ComplexArray, solver: str, x: FloatArray | None = None
) -> None:
    limit = problem.epsilon * (1 + CONSTRAINT_SLACK) + 1e-12
    worst = float(np.max(np.abs(t_com[problem.passband] - 1)))
    if worst > limit:
        msg = (
            f'{solver}: the solution misses the passband constraint |T_com - 1| <= '
            f'{problem.epsilon:g} (worst {worst:.3g}); refused'
        )
        raise DesignError(msg)
    if problem.stopband_bound is not None:
        peak = float(np.max(np.abs(t_com[~problem.passband])))
        if peak > problem.stopband_bound * (1 + CONSTRAINT_SLACK) + 1e-12:
            msg = f'{solver}: stopband gain {peak:.3g} above the bound; refused'
            raise DesignError(msg)
    if problem.max_gain is not None and x is not None:
        peak = float(np.max(np.abs(problem.gain(x))))
        if peak > problem.max_gain * (1 + CONSTRAINT_SLACK):
            msg = (
                f'{solver}: compensator gain {peak:.4g} above max_gain {problem.max_gain:g}; '
                'refused'
            )
            raise DesignError(msg)


@dataclass(frozen=True)
class ConditionedProblem:
    """The problem in well-conditioned coordinates ``z = R x`` (see :func:`design_convex`).

    It does not depend on the tolerance: a problem relaxed to another one keeps it.
    """

    m: ComplexArray  # T_com = m @ x
    r: FloatArray  # R^T R = Re(M^H W M)
    d: FloatArray  # LS objective = |z - d|^2 + const
    r_inv: FloatArray

    @classmethod
    def of(cls, problem: FirProblem) -> ConditionedProblem:
        """The problem in the coordinates its least-squares triangle makes well conditioned."""
        import scipy.linalg

        m = problem.matrix()
        weights = problem.weights() / np.sum(problem.weights())
        # Re(M^H W M)[k, l] = sum_i w_i |B-*(f_i) / g|^2 cos(w_i (k - l)): a Toeplitz matrix
        column = np.real((weights * problem._front).conj() @ m)
        column[0] *= 1 + 1e-13
        r = np.linalg.cholesky(scipy.linalg.toeplitz(column)).T
        d = scipy.linalg.solve_triangular(r, weights @ m.real, trans='T')
        return cls(m=m, r=r, d=d, r_inv=np.linalg.inv(r))

    def to_z(self, rows: ComplexArray) -> ComplexArray:
        """Rows acting on ``x`` as rows acting on ``z``: ``rows @ R^-1``."""
        return rows.real @ self.r_inv + 1j * (rows.imag @ self.r_inv)

    @functools.cached_property
    def m_z(self) -> ComplexArray:
        """``T_com = m_z @ z``."""
        return self.to_z(self.m)

    def x_of(self, z: FloatArray) -> FloatArray:
        """The unknown ``x`` for ``z``."""
        return self.r_inv @ z


SOLVER_THREADS = 0
"""Clarabel's threads (0: its default); a sweep running designs in parallel processes sets 1."""

MAX_ITERATIONS = 80
"""Interior-point iterations per solve; an accurate solve here takes 20-50, one that needs more
ends inaccurate anyway (and is retried or refused)."""

SOLVE_MARGIN = 1e-5
"""The solver is given ``eps (1 - margin)``, so that its own tolerance cannot break ``eps``."""

SOLVE_TOLERANCE = 1e-8
"""Relative primal and dual residuals and duality gap an optimum is accepted at (Clarabel's
defaults, which it uses)."""
GAP_FLOOR = 1e-6
"""The dense solve's duality gap is relative to the objective down to this (Clarabel's down to
one): a Chebyshev optimum well below one is then known to the tolerance of itself, as the
passband tolerance relaxed to it must be."""

_STATUS = {
    'Solved': 'optimal',
    'AlmostSolved': 'optimal_inaccurate',
    'PrimalInfeasible': 'infeasible',
    'AlmostPrimalInfeasible': 'infeasible_inaccurate',
    'DualInfeasible': 'unbounded',
    'AlmostDualInfeasible': 'unbounded_inaccurate',
    'MaxIterations': 'user_limit',
    'MaxTime': 'user_limit',
}
"""Clarabel's statuses by cvxpy's names; any other (a numerical failure) is ``solver error``."""


@dataclass(frozen=True)
class _Cones:
    """Second-order cones, ``b_i - A_i v`` in the cone of dimension ``dim`` for each ``i``.

    Attributes:
        a: ``(count, dim, n_vars)``.
        b: ``(count, dim)``.

    """

    a: FloatArray
    b: FloatArray

    @property
    def dim(self) -> int:
        """The cones' dimension."""
        return int(self.b.shape[1])


def _pointwise_cones(
    rows: ComplexArray, *, target: float, bound: float | None, scale: float, n_vars: int
) -> _Cones:
    """``|rows_i @ z - target| <= bound`` for every row, each divided by ``scale``.

    ``bound`` None bounds them by the last variable, ``t``; the scale makes the cones of order
    one for the solver.
    """
    count, n = rows.shape
    a = np.zeros((count, 3, n_vars))
    b = np.zeros((count, 3))
    if bound is None:
        a[:, 0, -1] = -1.0 / scale
    else:
        b[:, 0] = bound / scale
    a[:, 1, :n] = -rows.real / scale
    a[:, 2, :n] = -rows.imag / scale
    b[:, 1] = -target / scale
    return _Cones(a=a, b=b)


def _gain_cones(
    problem: FirProblem, cond: ConditionedProblem, bound: float | None, n_vars: int
) -> _Cones:
    """``|G(f_i)| <= bound`` (``None``: ``t``) on the gain grid."""
    k = cond.to_z(problem.gain_matrix())
    scale = float(np.max(np.abs(k)))  # cones of order 1 for the solver
    return _pointwise_cones(k, target=0.0, bound=bound, scale=scale, n_vars=n_vars)


def _solve_cones(
    cones: list[_Cones],
    *,
    q: FloatArray,
    p_diag: FloatArray | None = None,
    accept: Callable[[FloatArray], bool] | None = None,
) -> tuple[str, FloatArray | None, float, str]:
    """``min v^T P v / 2 + q^T v`` under ``cones``, ``P = diag(p_diag)`` (zero-padded).

    Three-dimensional cones (every pointwise constraint) go to :func:`dense_ipm` first (which
    ``accept`` may end early); what it does not solve, and any other cone, to Clarabel.
    Returns ``(status, v, seconds, solver)``: the status by cvxpy's name for Clarabel's, ``v``
    for an optimal or inaccurate (Clarabel's reduced tolerances) end, else ``None``.
    """
    diagonal = np.zeros(q.size)
    if p_diag is not None:
        diagonal[: p_diag.size] = p_diag
    start = time.perf_counter()
    if all(c.dim == 3 for c in cones):
        a = np.concatenate([c.a for c in cones])
        b = np.concatenate([c.b for c in cones])
        v = dense_ipm(a, b, q=q, p_diag=diagonal, accept=accept)
        if v is not None:
            return 'optimal', v, time.perf_counter() - start, 'interior point'
    status, v = _clarabel(cones, q=q, p_diag=diagonal)
    return status, v, time.perf_counter() - start, 'clarabel'


def _clarabel(
    cones: list[_Cones], *, q: FloatArray, p_diag: FloatArray
) -> tuple[str, FloatArray | None]:
    """One Clarabel solve for :func:`_solve_cones`."""
    import clarabel
    from scipy import sparse

    n_vars = q.size
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_iter = MAX_ITERATIONS
    settings.max_threads = SOLVER_THREADS
    solver = clarabel.DefaultSolver(
        sparse.diags(p_diag, format='csc'),
        q,
        sparse.csc_matrix(np.vstack([c.a.reshape(-1, n_vars) for c in cones])),
        np.concatenate([c.b.reshape(-1) for c in cones]),
        [clarabel.SecondOrderConeT(c.dim) for c in cones for _ in range(c.b.shape[0])],
        settings,
    )
    solution = solver.solve()
    status = _STATUS.get(str(solution.status), 'solver error')
    if status not in ('optimal', 'optimal_inaccurate'):
        return status, None
    return status, np.asarray(solution.x, dtype=float)


_J = np.array([1.0, -1.0, -1.0])  # u^T J u: the cone's "determinant"
_E = np.array([1.0, 0.0, 0.0])  # the cone's identity
DIVERGENCE = 10.0
"""A dense solve whose complementarity ``s^T z`` has grown this many times above its lowest
stops (an infeasible problem's grows without bound), and Clarabel is asked instead."""
CHECKED_STEPS_BELOW = 1e-5
"""The dense solve checks (and refines) its Newton steps once its residuals and gap are under
this."""
_DETERMINANT_FLOOR = 2 * float(np.finfo(float).eps)
"""``u^T J u`` is resolved no finer than the rounding of ``u0^2``: a point closer to the cone's
boundary (near a degenerate optimum) counts as this close."""


def _soc_determinant(u: FloatArray) -> FloatArray:
    """``u^T J u = u0^2 - |u1|^2`` for points ``(count, 3)`` of the cones, floored."""
    r = np.hypot(u[:, 1], u[:, 2])
    return np.maximum((u[:, 0] - r) * (u[:, 0] + r), _DETERMINANT_FLOOR * u[:, 0] ** 2)


def _soc_norm(u: FloatArray) -> FloatArray:
    """``sqrt(u^T J u)``."""
    return np.sqrt(_soc_determinant(u))


def soc_step(u: FloatArray, du: FloatArray) -> float:
    """The largest ``alpha`` with every ``u + alpha du`` in its cone (``inf``: no limit).

    The first positive root of ``(u0 + a du0)^2 - |u1 + a du1|^2``, in the form without
    cancellation for the sign of its linear term.
    """
    c = _soc_determinant(u)
    a = du[:, 0] ** 2 - du[:, 1] ** 2 - du[:, 2] ** 2
    b = u[:, 0] * du[:, 0] - u[:, 1] * du[:, 1] - u[:, 2] * du[:, 2]
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide='ignore', invalid='ignore'):
        step = np.where(b <= 0, c / (root - b), np.where(a < 0, (b + root) / -a, np.inf))
    step = np.where((disc < 0) | ~(step > 0), np.inf, step)
    return float(np.min(step))


def _soc_product(u: FloatArray, v: FloatArray) -> FloatArray:
    """The cones' Jordan product ``u o v = (u^T v, u0 v1 + v0 u1)``."""
    out = u[:, :1] * v + v[:, :1] * u
    out[:, 0] = np.sum(u * v, axis=1)
    return out


def _soc_divide(lam: FloatArray, d: FloatArray) -> FloatArray:
    """``u`` with ``lam o u = d``."""
    det = lam[:, 0] ** 2 - lam[:, 1] ** 2 - lam[:, 2] ** 2
    u0 = (lam[:, 0] * d[:, 0] - lam[:, 1] * d[:, 1] - lam[:, 2] * d[:, 2]) / det
    out = (d - u0[:, None] * lam) / lam[:, :1]
    out[:, 0] = u0
    return out


@dataclass(frozen=True)
class ConeScaling:
    """The Nesterov-Todd scaling of cone points ``s``, ``z``: ``W = beta (2 w w^T - J)``.

    ``W`` is symmetric and ``W z = W^-1 s`` (``lam``, the scaled point).
    """

    w: FloatArray  # (count, 3), w^T J w = 1
    beta: FloatArray  # (count, 1)

    @classmethod
    def of(cls, s: FloatArray, z: FloatArray) -> ConeScaling:
        """The Nesterov-Todd scaling of the cone pair ``(s, z)``."""
        s_norm, z_norm = _soc_norm(s), _soc_norm(z)
        s_bar, z_bar = s / s_norm[:, None], z / z_norm[:, None]
        w = (s_bar + z_bar * _J) / np.sqrt(2 * (1 + np.sum(s_bar * z_bar, axis=1)))[:, None]
        w[:, 0] += 1.0
        w /= np.sqrt(2 * w[:, :1])
        return cls(w=w, beta=np.sqrt(s_norm / z_norm)[:, None])

    def apply(self, u: FloatArray) -> FloatArray:
        """``W u`` for ``u`` of shape ``(count, 3)``."""
        return self.beta * (2 * self.w * np.sum(self.w * u, axis=1)[:, None] - u * _J)

    def inverse(self, u: FloatArray) -> FloatArray:
        """``W^-1 u`` (``W^-1 = (2 J w w^T J - J) / beta``)."""
        jw = self.w * _J
        return (2 * jw * np.sum(jw * u, axis=1)[:, None] - u * _J) / self.beta

    def inverse_squared(self) -> FloatArray:
        """``W^-2``, ``(count, 3, 3)``."""
        jw = self.w * _J
        inverse = (2 * jw[:, :, None] * jw[:, None, :] - np.diag(_J)) / self.beta[:, :, None]
        return inverse @ inverse


@dataclass(frozen=True)
class _ConeRows:
    """The ``A`` of :func:`dense_ipm` in the structure of the pointwise cones.

    In each cone the first row bounds by the last variable ``t`` (coefficient ``t_coef``, zero
    for a constant bound) and the other two act on the rest (``rows``).
    """

    t_coef: FloatArray  # (count,)
    rows: FloatArray  # (count, 2, n_z)
    with_t: bool

    @classmethod
    def of(cls, a: FloatArray) -> _ConeRows | None:
        """``A`` given as ``(count, 3, n_vars)``; ``None`` if it has not that structure."""
        with_t = bool(np.any(a[:, 0, -1]))
        n_z = a.shape[2] - 1 if with_t else a.shape[2]
        if np.any(a[:, 0, :n_z]) or np.any(a[:, 1:, n_z:]):
            return None
        return cls(
            t_coef=a[:, 0, -1].copy(), rows=np.ascontiguousarray(a[:, 1:, :n_z]), with_t=with_t
        )

    def times(self, v: FloatArray) -> FloatArray:
        """``A v``, ``(count, 3)``."""
        out = np.empty((self.rows.shape[0], 3))
        out[:, 0] = self.t_coef * v[-1] if self.with_t else 0.0
        out[:, 1:] = (self.rows.reshape(-1, self.rows.shape[2]) @ v[: self.rows.shape[2]]).reshape(
            -1, 2
        )
        return out

    def transposed_times(self, u: FloatArray) -> FloatArray:
        """``A^T u`` for ``u`` of shape ``(count, 3)``."""
        out = self.rows.reshape(-1, self.rows.shape[2]).T @ u[:, 1:].reshape(-1)
        return np.r_[out, self.t_coef @ u[:, 0]] if self.with_t else out

    def normal(self, scaling: ConeScaling) -> FloatArray:
        """``A^T W^-2 A``: the two rows through the Cholesky factor of their 2 x 2 block."""
        m2 = scaling.inverse_squared()
        l11 = np.sqrt(m2[:, 1, 1])
        l21 = m2[:, 2, 1] / l11
        l22 = np.sqrt(np.maximum(m2[:, 2, 2] - l21**2, 0.0))
        count, _, n_z = self.rows.shape
        scaled = np.empty((2, count, n_z))
        np.multiply(self.rows[:, 0, :], l11[:, None], out=scaled[0])
        scaled[0] += self.rows[:, 1, :] * l21[:, None]
        np.multiply(self.rows[:, 1, :], l22[:, None], out=scaled[1])
        flat = scaled.reshape(2 * count, n_z)
        if not self.with_t:
            return flat.T @ flat
        out = np.empty((n_z + 1, n_z + 1))
        out[:n_z, :n_z] = flat.T @ flat
        cross = np.zeros((count, 3))
        cross[:, 1:] = m2[:, 1:, 0] * self.t_coef[:, None]
        out[:n_z, n_z] = out[n_z, :n_z] = self.transposed_times(cross)[:n_z]
        out[n_z, n_z] = float(np.sum(m2[:, 0, 0] * self.t_coef**2))
        return out

    def scaled_rows(self, scaling: ConeScaling) -> FloatArray:
        """The rows of ``W^-1 A``, ``(3 count, n_vars)``."""
        count, _, n_z = self.rows.shape
        a = np.zeros((count, 3, n_z + int(self.with_t)))
        a[:, 1:, :n_z] = self.rows
        if self.with_t:
            a[:, 0, -1] = self.t_coef
        jw = scaling.w * _J
        along = np.einsum('ci,cin->cn', jw, a)
        return (
            (2 * jw[:, :, None] * along[:, None, :] - _J[:, None] * a) / scaling.beta[:, :, None]
        ).reshape(3 * count, -1)


@dataclass(frozen=True)
class _Newton:
    """One iteration's Newton system of :func:`dense_ipm`, factorised.

    ``P dx + A^T dz = -r1``, ``A dx + ds = -r2``, ``lam o (W dz + W^-1 ds) = r3``, reduced to
    ``(P + A^T W^-2 A) dx = ...``: by Cholesky of that matrix, or (``qr``) by the QR factor of
    ``[W^-1 A; sqrt(P)]`` with its rows by decreasing norm, which does not square their range
    (near a degenerate optimum the scaled rows span many orders of magnitude, and the products
    of the normal matrix lose the small ones).
    """

    a: _ConeRows
    p_diag: FloatArray
    scaling: ConeScaling
    lam: FloatArray  # W z
    r: FloatArray  # upper triangular, R^T R = P + A^T W^-2 A

    @classmethod
    def of(
        cls, a: _ConeRows, p_diag: FloatArray, scaling: ConeScaling, lam: FloatArray, *, qr: bool
    ) -> _Newton | None:
        """The system at ``scaling``; ``None`` if its matrix is not positive definite."""
        import scipy.linalg

        if qr:
            rows = np.vstack([a.scaled_rows(scaling), np.diag(np.sqrt(p_diag))[p_diag > 0]])
            rows = rows[np.argsort(-np.einsum('ij,ij->i', rows, rows))]
            r = scipy.linalg.qr(rows, mode='r', check_finite=False)[0][: p_diag.size]
        else:
            normal = a.normal(scaling)
            normal[np.diag_indices(p_diag.size)] += p_diag
            try:
                r = scipy.linalg.cholesky(normal, check_finite=False)
            except np.linalg.LinAlgError:
                return None
        if not np.all(np.abs(np.diag(r)) > 0):
            return None
        return cls(a=a, p_diag=p_diag, scaling=scaling, lam=lam, r=r)

    def solve(
        self, r1: FloatArray, r2: FloatArray, r3: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(dx, ds, dz)``."""
        import scipy.linalg

        ld = _soc_divide(self.lam, r3)
        u = self.scaling.inverse(-r2 - self.scaling.apply(ld))
        rhs = self.a.transposed_times(self.scaling.inverse(u)) - r1
        dx = scipy.linalg.solve_triangular(
            self.r,
            scipy.linalg.solve_triangular(self.r, rhs, trans='T', check_finite=False),
            check_finite=False,
        )
        w_dz = self.scaling.inverse(self.a.times(dx)) - u
        return dx, self.scaling.apply(ld - w_dz), self.scaling.inverse(w_dz)

    @overload
    def refined(
        self,
        step: tuple[FloatArray, FloatArray, FloatArray],
        r1: FloatArray,
        r2: FloatArray,
        limits: tuple[float, float] | None,
        *,
        final: Literal[True],
    ) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    @overload
    def refined(
        self,
        step: tuple[FloatArray, FloatArray, FloatArray],
        r1: FloatArray,
        r2: FloatArray,
        limits: tuple[float, float] | None,
        *,
        final: bool = False,
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None: ...

    def refined(
        self,
        step: tuple[FloatArray, FloatArray, FloatArray],
        r1: FloatArray,
        r2: FloatArray,
        limits: tuple[float, float] | None,
        *,
        final: bool = False,
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """``step`` with its residuals under ``limits`` (after one refinement if need be).

        Returns ``None`` if they are not (``final``: the step refined all the same); the first
        two equations are checked, the third holds to rounding. ``limits`` None: unchecked.
        """
        if limits is None:
            return step
        for attempt in range(2):
            dx, ds, dz = step
            e1 = self.p_diag * dx + self.a.transposed_times(dz) + r1
            e2 = self.a.times(dx) + ds + r2
            if np.max(np.abs(e1)) <= limits[0] and np.max(np.abs(e2)) <= limits[1]:
                return step
            if attempt == 0:
                correction = self.solve(e1, e2, np.zeros_like(ds))
                step = (dx + correction[0], ds + correction[1], dz + correction[2])
        return step if final else None


def _dense_start(
    rows: _ConeRows, b: FloatArray, q: FloatArray, p_diag: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """CVXOPT's start for :func:`dense_ipm` (``None`` if the system is singular).

    The least-squares point (``W = I``: ``P x + A^T z = -q``, ``A x - z = b``), its slacks and
    multipliers moved into the cones.
    """
    m = b.shape[0]
    unit = np.tile(_E, (m, 1))
    system = _Newton.of(rows, p_diag, ConeScaling.of(unit, unit), unit, qr=False)
    if system is None:
        return None
    x = system.solve(q, -b, np.zeros((m, 3)))[0]
    s = b - rows.times(x)
    z = -s
    for u in (s, z):
        deepest = float(np.min(u[:, 0] - np.hypot(u[:, 1], u[:, 2])))
        if deepest <= 0:
            u[:, 0] += 1 - deepest
    return x, s, z


def dense_ipm(
    a: FloatArray,
    b: FloatArray,
    *,
    q: FloatArray,
    p_diag: FloatArray,
    accept: Callable[[FloatArray], bool] | None = None,
) -> FloatArray | None:
    """``min v^T diag(p) v / 2 + q^T v`` with every ``b_i - A_i v`` in the 3-d cone.

    A primal-dual interior-point method (CVXOPT's ``coneqp``: Nesterov-Todd scaling,
    Mehrotra's predictor and corrector, the Newton systems reduced to the normal equations)
    with Clarabel's termination tests (the gap's stricter: :data:`GAP_FLOOR`). Every cone row
    of these problems is dense in the taps; a sparse factorisation (Clarabel's) takes such rows
    one at a time, here they are one matrix product an iteration. A Newton step whose
    residuals are not small enough is refined once, and if it still is not, the rest of the
    solve factorises by QR (:class:`_Newton`). It has no infeasibility certificate: it returns
    ``None`` unless it converges to :data:`SOLVE_TOLERANCE` (or if ``A`` has not the structure
    of :class:`_ConeRows`), and the problem is Clarabel's to answer. ``accept`` ends it early
    at an iterate it accepts.
    """
    rows = _ConeRows.of(a)
    begun = None if rows is None else _dense_start(rows, b, q, p_diag)
    if rows is None or begun is None:
        return None
    x, s, z = begun
    m = b.shape[0]
    b_norm = float(np.max(np.abs(b)))
    q_norm = float(np.max(np.abs(q)))
    lowest = np.inf  # the smallest complementarity so far
    qr = False
    for _ in range(MAX_ITERATIONS):
        px = p_diag * x
        r_x = px + rows.transposed_times(z) + q
        r_z = rows.times(x) + s - b
        primal = float(0.5 * x @ px + q @ x)
        dual = float(-0.5 * x @ px) - float(np.sum(b * z))
        # Clarabel's measures: residuals relative to the data's and the iterates' sizes, and
        # the gap relative to the objective (down to GAP_FLOOR)
        x_norm = float(np.max(np.abs(x)))
        p_scale = max(1.0, b_norm + x_norm + float(np.max(np.abs(s))))
        d_scale = max(1.0, q_norm + x_norm + float(np.max(np.abs(z))))
        p_res = float(np.max(np.abs(r_z))) / p_scale
        d_res = float(np.max(np.abs(r_x))) / d_scale
        gap = abs(primal - dual) / max(GAP_FLOOR, min(abs(primal), abs(dual)))
        if max(p_res, d_res, gap) < SOLVE_TOLERANCE or (accept is not None and accept(x)):
            return x
        mu = float(np.sum(s * z)) / m
        lowest = min(lowest, mu)
        if mu > DIVERGENCE * lowest:
            break  # the complementarity grows: an infeasible problem, most often
        scaling = ConeScaling.of(s, z)
        lam = scaling.apply(z)
        d_aff = -_soc_product(lam, lam)
        # Near the end, a step's residuals must be well under the ones it removes and under
        # the tolerance (before, the normal equations are accurate enough, unchecked).
        limits = None
        if max(p_res, d_res, gap) < CHECKED_STEPS_BELOW:
            limits = (
                0.1 * max(float(np.max(np.abs(r_x))), SOLVE_TOLERANCE * d_scale),
                0.1 * max(float(np.max(np.abs(r_z))), SOLVE_TOLERANCE * p_scale),
            )
        for factorisation in ('cholesky', 'qr'):
            if factorisation == 'cholesky' and qr:
                continue
            qr = factorisation == 'qr'
            system = _Newton.of(rows, p_diag, scaling, lam, qr=qr)
            if system is not None:
                step_aff = system.refined(system.solve(r_x, r_z, d_aff), r_x, r_z, limits)
                if step_aff is not None:
                    break
        else:
            break
        assert step_aff is not None  # the loop above breaks only on a step
        _, ds, dz = step_aff
        alpha = min(1.0, soc_step(s, ds), soc_step(z, dz))
        ratio = float(np.sum((s + alpha * ds) * (z + alpha * dz))) / (m * mu)
        sigma = min(1.0, max(0.0, ratio)) ** 3
        d = d_aff - _soc_product(scaling.inverse(ds), scaling.apply(dz)) + sigma * mu * _E
        step = system.refined(system.solve(r_x, r_z, d), r_x, r_z, limits, final=True)
        dx, ds, dz = step
        alpha = min(1.0, 0.99 * min(soc_step(s, ds), soc_step(z, dz)))
        if alpha < 1e-10:
            break
        x = x + alpha * dx
        s = s + alpha * ds
        z = z + alpha * dz
    return None


def smallest_feasible_epsilon(problem: FirProblem) -> float:
    """The smallest tolerance any ``n``-tap FIR can meet: ``min_h max_passband |T_com - 1|``.

    Solved in the orthonormal basis of the passband rows (a truncated SVD), where the
    Chebyshev problem is well conditioned; ``inf`` if the solver fails.
    """
    m_p = problem.matrix()[problem.passband]
    a = np.vstack([m_p.real, m_p.imag])
    u, sv, _ = np.linalg.svd(a, full_matrices=False)
    u = u[:, sv > 1e-12 * sv[0]]
    half = m_p.shape[0]
    basis = u[:half] + 1j * u[half:]
    q = np.zeros(basis.shape[1] + 1)
    q[-1] = 1.0
    cones = [_pointwise_cones(basis, target=1.0, bound=None, scale=1.0, n_vars=q.size)]
    _, v, _, _ = _solve_cones(cones, q=q)
    if v is None:
        return float('inf')
    return float(np.max(np.abs(basis @ v[:-1] - 1)))


def _bounded_chebyshev(
    problem: FirProblem,
    cond: ConditionedProblem,
    *,
    epsilon: float | None,
    max_gain: float | None,
    enough: float | None = None,
) -> float:
    """The best passband error under a gain bound, or the smallest bound for a tolerance.

    With ``epsilon`` None: ``min t`` with ``|T_com - 1| <= t`` over the passband and ``|G| <=
    max_gain``; with ``max_gain`` None: the smallest bound ``t`` on ``|G|`` with the passband
    within ``epsilon`` (the peak on the check grid). Returns ``inf`` if the solver fails.
    ``enough`` (with ``epsilon`` None) stops at the first iterate that, scaled to keep the
    bound, has a passband error within it, and returns that error.
    """
    n = problem.n_taps
    p = problem.passband
    n_vars = n + 1
    tol = 1.0 if epsilon is None else epsilon * (1 - SOLVE_MARGIN)  # cones of order 1
    bound = None if max_gain is None else max_gain * (1 - GAIN_MARGIN)
    cones = [
        _pointwise_cones(
            cond.to_z(cond.m[p]),
            target=1.0,
            bound=None if epsilon is None else tol,
            scale=tol,
            n_vars=n_vars,
        ),
        _gain_cones(problem, cond, bound, n_vars),
    ]
    q = np.zeros(n_vars)
    q[-1] = 1.0

    def kept(v: FloatArray) -> float:
        """The passband error of ``c x``, ``c <= 1`` the largest with ``|G| <= bound``."""
        x = cond.x_of(v[:n])
        peak = float(np.max(np.abs(problem.gain(x, GAIN_GRID_FACTOR))))
        c = min(1.0, float(bound or 0.0) / peak) if peak > 0 else 1.0
        return float(np.max(np.abs(c * (cond.m[p] @ x) - 1)))

    accept = None
    if enough is not None and bound is not None:
        accept = lambda v: kept(v) <= enough  # noqa: E731
    _, v, _, _ = _solve_cones(cones, q=q, accept=accept)
    if v is None:
        return float('inf')
    if accept is not None and accept(v):
        return kept(v)
    x = cond.x_of(v[:n])
    if epsilon is None:
        return float(np.max(np.abs(cond.m[p] @ x - 1)))
    return float(np.max(np.abs(problem.gain(x))))


def relaxed_for_gain(
    problem: FirProblem, *, unbounded: FirSolution | None = None
) -> tuple[FirProblem, float]:
    """The problem with the tolerance the gain bound allows, and the passband error reached.

    A bound on ``|G|`` often cannot coexist with a tight passband tolerance; then the design
    minimises the objective at the smallest tolerance the bound allows (just above it), and the
    error returned is that smallest one; a tolerance the bound allows is kept, with an error
    within it that the bound allows (the search stops there).
    ``unbounded`` is the design without the bound if it is at hand (for a refusal; else it is
    designed then).

    Raises:
        DesignError: The bound needs a tolerance above ``MAX_RELAXED_EPSILON``: refused with the
            smallest bound that meets it and the unbounded design's peak gain.

    """
    cond = ConditionedProblem.of(problem)
    within = problem.epsilon * (1 - SOLVE_MARGIN)
    reached = _bounded_chebyshev(
        problem, cond, epsilon=None, max_gain=problem.max_gain, enough=within
    )
    if reached <= within:
        return problem, reached
    if reached > MAX_RELAXED_EPSILON:
        loose = _bounded_chebyshev(problem, cond, epsilon=MAX_RELAXED_EPSILON, max_gain=None)
        if unbounded is None:
            with contextlib.suppress(DesignError):
                unbounded = design_convex(replace(problem, max_gain=None))
        meets = ''
        if unbounded is not None:
            peak = float(np.max(np.abs(problem.gain(unbounded.h * problem.scale))))
            meets = f'; the unbounded design (peak gain {peak:.4g}) meets {problem.epsilon:g}'
        msg = (
            f'max_gain: no {problem.n_taps}-tap FIR keeps |G| <= {problem.max_gain:g} with the '
            f'passband within {MAX_RELAXED_EPSILON:g} up to {problem.fc_hz:g} Hz; '
            f'max_gain >= {loose:.4g} meets {MAX_RELAXED_EPSILON:g}{meets}'
        )
        raise DesignError(msg)
    return replace(problem, epsilon=min(MAX_RELAXED_EPSILON, reached * 1.001 + 1e-9)), reached


def solve_once(
    problem: FirProblem,
    cond: ConditionedProblem,
    form: str,
    eps: float,
    stop_idx: npt.NDArray[np.intp],
) -> tuple[str, FloatArray, float, float, str]:
    """One solve; returns ``(status, x, t, seconds, solver)`` (``x`` zero unless optimal)."""
    n = problem.n_taps
    with_t = problem.scheme == 'mm' or form == 'epigraph'
    n_vars = n + 1 if with_t else n
    p = problem.passband
    cones = [
        _pointwise_cones(cond.to_z(cond.m[p]), target=1.0, bound=eps, scale=eps, n_vars=n_vars)
    ]
    if problem.max_gain is not None:
        cones.append(_gain_cones(problem, cond, problem.max_gain * (1 - GAIN_MARGIN), n_vars))
    t_s = cond.to_z(cond.m[stop_idx]) if stop_idx.size else None
    if problem.stopband_bound is not None and t_s is not None:
        bound = problem.stopband_bound * (1 - SOLVE_MARGIN)
        cones.append(_pointwise_cones(t_s, target=0.0, bound=bound, scale=bound, n_vars=n_vars))
    q = np.zeros(n_vars)
    p_diag = None
    if problem.scheme == 'mm':
        if t_s is not None:
            cones.append(_pointwise_cones(t_s, target=0.0, bound=None, scale=1.0, n_vars=n_vars))
        q[-1] = 1.0
    elif form == 'quadratic':  # |z - d|^2 up to a constant
        q = -2 * cond.d
        p_diag = np.full(n, 2.0)
    else:  # |z - d| <= t
        a = np.zeros((1, n + 1, n_vars))
        a[0, 0, -1] = -1.0
        a[0, 1:, :n] = -np.eye(n)
        cones.append(_Cones(a=a, b=np.r_[0.0, -cond.d][None, :]))
        q[-1] = 1.0
    status, v, seconds, solver = _solve_cones(cones, q=q, p_diag=p_diag)
    if status in ('infeasible', 'infeasible_inaccurate'):
        status = 'infeasible'
    if status != 'optimal' or v is None:
        return status, np.zeros(n), 0.0, seconds, solver
    return status, cond.x_of(v[:n]), float(v[n]) if with_t else 0.0, seconds, solver


def available_memory_bytes() -> int | None:
    """The memory the system can give without swapping (Linux ``MemAvailable``), if known."""
    try:
        with open('/proc/meminfo', encoding='ascii') as handle:
            for line in handle:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def solve_memory_bytes(problem: FirProblem, *, members: int = 1) -> float:
    """About how much memory the convex solve of ``problem`` takes (``members`` plants)."""
    # an infeasible stopband bound is explained by the MiniMax optimum: an mm solve
    scheme = 'mm' if problem.stopband_bound is not None else problem.scheme
    per_point = SOLVE_BYTES_PER_TAP_POINT[scheme]
    gain_rows = GAIN_GRID_FACTOR if problem.max_gain is not None else 0
    return per_point * problem.n_taps * problem.n_freq * (members + gain_rows)


def check_solve_memory(
    problem: FirProblem, *, members: int = 1, available: int | None = None
) -> None:
    """Refuse, before it starts, a solve that would exhaust the machine's memory.

    ``available`` is the memory to compare with (default: :func:`available_memory_bytes`;
    no check where the system does not say).

    Raises:
        DesignError: The solve needs more than :data:`MEMORY_SHARE` of the available memory.

    """
    available = available_memory_bytes() if available is None else available
    if available is None:
        return
    need = solve_memory_bytes(problem, members=members)
    if need > MEMORY_SHARE * available:
        plants = f' for {members} plants' if members > 1 else ''
        msg = (
            f'n_taps x n_freq = {problem.n_taps} x {problem.n_freq} ({problem.scheme}'
            f'{plants}) needs about {need / 2**30:.1f} GiB to solve, more than '
            f'{MEMORY_SHARE:.0%} of the {available / 2**30:.1f} GiB available: lower n_taps '
            'or n_freq'
        )
        raise DesignError(msg)


@dataclass(frozen=True)
class _Outcome:
    """How the attempts of :func:`_attempts` ended."""

    solution: FirSolution | None  # optimal and verified
    inaccurate: FirSolution | None  # within reduced tolerances, verified
    refusal: DesignError | None  # an optimal solve that does not verify
    status: str
    failures: list[str]


def design_convex(problem: FirProblem, *, accept_inaccurate: bool = True) -> FirSolution:
    """The global optimum of the pointwise-constrained problem (a conic solve, verified).

    The unknown is expressed in the basis that makes the least-squares objective the identity
    (``z = R x``, ``R^T R = Re(M^H W M)``) and each passband cone is scaled by ``1/eps``: the
    passband rows are nearly collinear (a narrow band, many taps), and without this the
    interior-point solver stalls ("numerical error", "inaccurate") on the paper's problems.
    If the quadratic form still fails, the same problem is solved once more in epigraph form.
    Each solve is the dense interior-point method's (:func:`dense_ipm`) where it converges,
    Clarabel's where it does not.

    A solve that ends "optimal_inaccurate" (Clarabel's reduced tolerances) is used only when
    the constraints verify and no other attempt is accurate, and then it says so in its
    status; with ``accept_inaccurate=False`` it is refused.

    With ``max_gain``, the tolerance is first checked against the bound
    (:func:`relaxed_for_gain`): a tolerance the bound cannot meet is relaxed to the best it
    allows, and the report says so (``epsilon_requested``, ``epsilon_reached``).

    Raises:
        DesignError: Infeasible (too few taps for the tolerance, say), or no accurate optimum.

    """
    with one_blas_thread():
        return _design(problem, accept_inaccurate=accept_inaccurate)


def _design(problem: FirProblem, *, accept_inaccurate: bool, relaxed: bool = False) -> FirSolution:
    """:func:`design_convex` (``relaxed``: the tolerance is the one the gain bound allows)."""
    if problem.max_gain is not None and not relaxed:
        # A bound the unbounded optimum keeps already does not bind: that optimum is the answer.
        free: FirSolution | None = None
        with contextlib.suppress(DesignError):
            free = _design(replace(problem, max_gain=None), accept_inaccurate=accept_inaccurate)
        if free is not None:
            peak = float(np.max(np.abs(problem.gain(free.h * problem.scale))))
            if peak <= problem.max_gain:
                return replace(
                    free,
                    residuals=free.residuals
                    | {'max_gain': problem.max_gain, 'compensator_peak_gain_check_grid': peak},
                )
        allowed, reached = relaxed_for_gain(problem, unbounded=free)
        if allowed is not problem:
            solution = _design(allowed, accept_inaccurate=accept_inaccurate, relaxed=True)
            return replace(
                solution,
                residuals=solution.residuals
                | {
                    'epsilon_requested': problem.epsilon,
                    'epsilon_reached': allowed.epsilon,
                    'epsilon_note': (
                        f'|G| <= {problem.max_gain:g} leaves a best passband error of '
                        f'{reached:.4g} above epsilon {problem.epsilon:g}: designed at '
                        f'{allowed.epsilon:.4g}'
                    ),
                },
            )
    return _concluded(
        problem, _attempts(problem, ConditionedProblem.of(problem)), accept_inaccurate
    )


def _attempts(problem: FirProblem, cond: ConditionedProblem) -> _Outcome:
    """The solves of :func:`design_convex` at the problem's tolerance, until one is optimal."""
    m = cond.m
    p = problem.passband
    eps = problem.epsilon * (1 - SOLVE_MARGIN)
    failures: list[str] = []
    stop_all = np.flatnonzero(~p)
    needs_stopband = problem.scheme == 'mm' or problem.stopband_bound is not None
    # Retries: the epigraph form of the objective; for stopband cones, another starting subset.
    # MiniMax starts from the whole stopband: its optimum is nearly equiripple, so constraint
    # generation from a subset adds a few points per solve and ends with most of them anyway,
    # in more solves than one of all.
    if problem.scheme == 'mm':
        attempts = [('quadratic', 1), ('quadratic', 3)]
    elif needs_stopband:
        attempts = [('quadratic', 8), ('epigraph', 8), ('quadratic', 3)]
    else:
        attempts = [('quadratic', 8), ('epigraph', 8)]
    inaccurate: FirSolution | None = None
    status = ''
    for form, stride in attempts:
        # Stopband cones by constraint generation: start from every stride-th stopband point,
        # add the points the solution exceeds, until none does (the full grid's optimum).
        active = stop_all[::stride] if needs_stopband else stop_all[:0]
        elapsed = 0.0
        for _ in range(12):
            status, x, t_value, seconds, solver = solve_once(problem, cond, form, eps, active)
            elapsed += seconds
            if status not in ('optimal', 'optimal_inaccurate') or not needs_stopband:
                break
            gain = np.abs(m[stop_all] @ x)
            limit = t_value if problem.scheme == 'mm' else np.inf
            if problem.stopband_bound is not None:
                limit = min(limit, problem.stopband_bound * (1 - SOLVE_MARGIN))
            new = np.setdiff1d(stop_all[gain > limit * (1 + 1e-7) + 1e-12], active)
            if new.size == 0:
                break
            active = np.union1d(active, new)
        if status in ('optimal', 'optimal_inaccurate'):
            t_com = problem.response(x)
            peak = (
                {}
                if problem.max_gain is None
                else {
                    'max_gain': problem.max_gain,
                    'compensator_peak_gain_check_grid': float(np.max(np.abs(problem.gain(x)))),
                }
            )
            solution = FirSolution(
                h=x / problem.scale,
                solver=f'{solver} ({form})',
                status=status,
                objective=objective_value(problem, t_com),
                solve_time_s=elapsed,
                residuals=residuals(problem, t_com) | peak,
            )
            if status == 'optimal':
                try:
                    _verify(problem, t_com, solver, x)
                except DesignError as err:
                    return _Outcome(None, inaccurate, err, status, failures)
                return _Outcome(solution, inaccurate, None, status, failures)
            try:
                _verify(problem, t_com, solver, x)
            except DesignError:
                pass
            else:
                if inaccurate is None or solution.objective < inaccurate.objective:
                    inaccurate = solution
        if status == 'infeasible':
            break
        failures.append(f'{form}: {status}')
    return _Outcome(None, inaccurate, None, status, failures)


def _concluded(problem: FirProblem, outcome: _Outcome, accept_inaccurate: bool) -> FirSolution:
    """The design the attempts found, or the refusal that says why there is none.

    Raises:
        DesignError: Infeasible, or no accurate optimum.

    """
    if outcome.solution is not None:
        return outcome.solution
    if outcome.refusal is not None:
        raise outcome.refusal
    if outcome.inaccurate is not None and accept_inaccurate:
        # Clarabel met only its reduced tolerances (a relative gap of about 1e-5) but the
        # constraints hold: the design is usable and is reported as not certified optimal.
        return replace(
            outcome.inaccurate,
            status='optimal_inaccurate (constraints verified, '
            'optimality within reduced tolerances)',
        )
    best = smallest_feasible_epsilon(problem)
    if best > problem.epsilon:
        msg = (
            f'infeasible: no {problem.n_taps}-tap FIR meets |T_com - 1| <= {problem.epsilon:g} '
            f'up to {problem.fc_hz:g} Hz (the best is {best:.3g}); raise n_taps or epsilon, '
            'or lower fc_hz'
        )
        raise DesignError(msg)
    if problem.stopband_bound is not None and outcome.status == 'infeasible':
        smallest = _smallest_stopband_bound(problem)
        msg = (
            f'infeasible: no {problem.n_taps}-tap FIR keeps |T_com| <= '
            f'{problem.stopband_bound:g} above {problem.fc_hz:g} Hz with |T_com - 1| <= '
            f'{problem.epsilon:g} below it; '
            + (
                f'the smallest bound that can be met is {smallest:.4g}'
                if np.isfinite(smallest)
                else 'raise stopband_bound or epsilon, or lower fc_hz'
            )
            + _edge_note(problem, bounded=True)
        )
        raise DesignError(msg)
    msg = (
        f'clarabel found no accurate optimum ({"; ".join(outcome.failures)}); refused'
        f'{_edge_note(problem, bounded=problem.stopband_bound is not None)}'
    )
    raise DesignError(msg)


def _smallest_stopband_bound(problem: FirProblem) -> float:
    """The smallest stopband peak any design meeting the passband has: MiniMax's optimum."""
    try:
        mm = design_convex(replace(problem, scheme='mm', stopband_bound=None, max_gain=None))
    except DesignError:
        return float('inf')
    return float(mm.residuals['stopband_peak_gain'])


EDGE_ZERO_RADIUS = 1.5
"""An unstable zero closer than this to the origin counts as near the unit circle."""


def _edge_note(problem: FirProblem, *, bounded: bool = False) -> str:
    """Why a feasible design can still fail: an unstable zero just above the passband.

    Meeting the passband up to ``fc`` next to a zero near the unit circle takes a huge gain
    just above ``fc`` (measured on the identified Model #2, zero at 140 Hz, ``|z| = 1.06``:
    the WLS designs with fc = 128 Hz that do solve have stopband peaks of 8e4 to 1.3e6, against
    5e3 at fc = 96 Hz), and the least-squares and MiniMax problems are then scaled beyond
    what the interior-point solver certifies.
    """
    zeros = np.roots(np.asarray(problem.b_minus, dtype=float))
    freqs = np.abs(np.angle(zeros)) * problem.rate_hz / (2 * np.pi)
    # near the circle and within an octave above fc: a zero far from either does not need it
    above = (
        (np.abs(zeros) > 1)
        & (np.abs(zeros) < EDGE_ZERO_RADIUS)
        & (freqs > problem.fc_hz)
        & (freqs <= 2 * problem.fc_hz)
    )
    if not np.any(above):
        return ''
    k = int(np.argmin(np.where(above, freqs, np.inf)))
    return (
        f' (an unstable zero of the plant sits at {freqs[k]:.0f} Hz, |z| = '
        f'{abs(zeros[k]):.3f}, just above fc = {problem.fc_hz:g} Hz: lower fc_hz'
        + (')' if bounded else ' or set stopband_bound)')
    )


def _passband_constraint(
    formulation: str,
    mp: ComplexArray,
    eps: float,
    split: Callable[[FloatArray], tuple[FloatArray, float]],
    pad: Callable[[FloatArray], FloatArray],
) -> dict[str, Any]:
    """SLSQP's passband constraint with its Jacobian.

    ``pointwise`` is the convex problem's constraint set; ``literal``, the paper's Eqs. 12-14.
    """
    if formulation == 'pointwise':

        def c_pt(v: FloatArray) -> FloatArray:
            return 1.0 - np.abs((mp @ split(v)[0] - 1) / eps) ** 2

        def j_pt(v: FloatArray) -> FloatArray:
            e = (mp @ split(v)[0] - 1) / eps
            return pad(-2 * np.real(e.conj()[:, None] * mp) / eps)

        return {'type': 'ineq', 'fun': c_pt, 'jac': j_pt}

    def c_lit(v: FloatArray) -> FloatArray:
        t_p = mp @ split(v)[0]
        return (
            1.0
            - np.array(
                [
                    abs(t_p[0] - 1),
                    np.sqrt(np.sum((np.abs(t_p) - 1) ** 2)),
                    np.sqrt(np.sum(np.angle(t_p) ** 2)),
                ]
            )
            / eps
        )

    def j_lit(v: FloatArray) -> FloatArray:
        t_p = mp @ split(v)[0]
        d_re, d_im = mp.real, mp.imag
        mag = np.abs(t_p)
        e0 = t_p[0] - 1
        j12 = (e0.real * d_re[0] + e0.imag * d_im[0]) / max(abs(e0), 1e-300)
        dmag = (t_p.real[:, None] * d_re + t_p.imag[:, None] * d_im) / mag[:, None]
        j13 = ((mag - 1) @ dmag) / max(np.sqrt(np.sum((mag - 1) ** 2)), 1e-300)
        ang = np.angle(t_p)
        dang = (t_p.real[:, None] * d_im - t_p.imag[:, None] * d_re) / (mag**2)[:, None]
        j14 = (ang @ dang) / max(np.sqrt(np.sum(ang**2)), 1e-300)
        return pad(-np.vstack([j12, j13, j14]) / eps)

    return {'type': 'ineq', 'fun': c_lit, 'jac': j_lit}


def _minimax_constraint(
    stop: ComplexArray, split: Callable[[FloatArray], tuple[FloatArray, float]]
) -> dict[str, Any]:
    """SLSQP's MiniMax epigraph: every stopband ``|T_com|`` below the extra variable ``t``."""

    def c_mm(v: FloatArray) -> FloatArray:
        z, t = split(v)
        return t**2 - np.abs(stop @ z) ** 2

    def j_mm(v: FloatArray) -> FloatArray:
        z, t = split(v)
        jz = -2 * np.real((stop @ z).conj()[:, None] * stop)
        return np.hstack([jz, np.full((stop.shape[0], 1), 2 * t)])

    return {'type': 'ineq', 'fun': c_mm, 'jac': j_mm}


def design_slsqp(
    problem: FirProblem,
    *,
    formulation: str = 'literal',
    h0: FloatArray | None = None,
    max_iter: int = 500,
) -> FirSolution:
    """A local solution with SLSQP from ``h0`` (default: NPZ-Ignore's ``h = e_0 / B-*(1)``).

    ``formulation='literal'`` is the paper's: Eq. 12 on ``|T(0) - 1|``, Eq. 13 on the norm of
    the passband magnitude errors, Eq. 14 on the norm of the passband phases, each ``<= eps``.
    ``formulation='pointwise'`` is the convex problem's constraint set, for comparing optima.
    It works in the same scaled coordinates as :func:`design_convex`, with analytic gradients.
    The result carries its status (and residuals) even when SLSQP did not converge.
    """
    from scipy.optimize import minimize

    if formulation not in ('literal', 'pointwise'):
        msg = f'formulation: literal or pointwise, got {formulation!r}'
        raise DesignError(msg)
    cond = ConditionedProblem.of(problem)
    p = problem.passband
    mp = cond.m_z[p]
    stop = cond.m_z[~p]
    eps = problem.epsilon
    n = problem.n_taps
    if h0 is None:
        h0 = np.zeros(n)
        h0[0] = 1.0 / float(np.sum(problem.b_minus))
    z0 = cond.r @ (np.asarray(h0, dtype=float) * problem.scale)
    mm = problem.scheme == 'mm'

    def split(v: FloatArray) -> tuple[FloatArray, float]:
        return (v[:n], float(v[n])) if mm else (v, 0.0)

    def fun(v: FloatArray) -> float:
        z, t = split(v)
        return t if mm else float(np.sum((z - cond.d) ** 2))

    def grad(v: FloatArray) -> FloatArray:
        z, _ = split(v)
        if mm:
            g = np.zeros(n + 1)
            g[n] = 1.0
            return g
        return 2 * (z - cond.d)

    def pad(jac: FloatArray) -> FloatArray:
        return np.hstack([jac, np.zeros((jac.shape[0], 1))]) if mm else jac

    cons = [_passband_constraint(formulation, mp, eps, split, pad)]
    if mm:
        cons.append(_minimax_constraint(stop, split))
    v0 = np.r_[z0, np.max(np.abs(stop @ z0))] if mm else z0
    start = time.perf_counter()
    sol = minimize(
        fun,
        v0,
        jac=grad,
        constraints=cons,
        method='SLSQP',
        options={'maxiter': max_iter, 'ftol': 1e-12},
    )
    elapsed = time.perf_counter() - start
    x = np.linalg.solve(cond.r, split(sol.x)[0])
    t_com = cond.m @ x
    return FirSolution(
        h=x / problem.scale,
        solver=f'slsqp ({formulation})',
        status='converged' if sol.success else f'not converged: {sol.message}',
        objective=objective_value(problem, t_com),
        solve_time_s=elapsed,
        residuals=residuals(problem, t_com),
    )
