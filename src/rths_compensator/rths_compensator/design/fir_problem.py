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
its global optimum by Clarabel through cvxpy (:func:`design_convex`). The paper's literal
formulation (Eqs. 12-14 as aggregate norms of magnitude and phase errors) is solved with
SLSQP as a cross-check (:func:`design_slsqp`).

Conditioning: ``B-*`` is of order 1e-5 (the plant's gain) and the taps of order 1e5, so the
unknown is scaled, ``x = g h`` with ``g = |B-*(1)|``; the least-squares objective is reduced
to an ``n x n`` Cholesky factor; every solver status is checked and the constraints are
verified afterwards: an inaccurate or infeasible result is refused, never returned.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import BoolArray, ComplexArray, FloatArray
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

    def matrix(self) -> ComplexArray:
        """``T_com(f_i) = M_i x``: ``M[i, k] = B-*(f_i) e^{-j w_i k} / g``."""
        w = 2 * np.pi * self.freqs_hz / self.rate_hz
        zinv = np.exp(-1j * w)
        b_minus = np.polyval(np.asarray(self.b_minus, dtype=float)[::-1], zinv) / self.scale
        return b_minus[:, None] * np.exp(-1j * np.outer(w, np.arange(self.n_taps)))

    def gain_freqs_hz(self, factor: int = GAIN_GRID_FACTOR) -> FloatArray:
        """A grid ``factor`` times finer than the design grid, for the gain bound."""
        return np.linspace(0.0, self.rate_hz / 2, factor * (self.n_freq - 1) + 1)

    def gain_matrix(self, factor: int = GAIN_GRID_FACTOR) -> ComplexArray:
        """``G(f_i) = K_i x`` on :meth:`gain_freqs_hz`: ``A*/B+*(f_i) e^{-j w_i k} / g``.

        Raises:
            DesignError: No prefix (see ``max_gain``).

        """
        if self.prefix is None:
            msg = 'max_gain: the bound on |G| needs the prefix A*/B+* of the design'
            raise DesignError(msg)
        w = 2 * np.pi * self.gain_freqs_hz(factor) / self.rate_hz
        zinv = np.exp(-1j * w)
        a_star, b_plus = (np.asarray(c, dtype=float)[::-1] for c in self.prefix)
        front = np.polyval(a_star, zinv) / np.polyval(b_plus, zinv) / self.scale
        return front[:, None] * np.exp(-1j * np.outer(w, np.arange(self.n_taps)))


@dataclass(frozen=True, kw_only=True)
class FirSolution:
    """A solved FIR design: the taps and how they meet the problem."""

    h: FloatArray = field(repr=False)
    solver: str
    status: str
    objective: float
    solve_time_s: float
    residuals: dict[str, float]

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


def residuals(problem: FirProblem, t_com: ComplexArray) -> dict[str, float]:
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
        peak = float(np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ x)))
        if peak > problem.max_gain * (1 + CONSTRAINT_SLACK):
            msg = (
                f'{solver}: compensator gain {peak:.4g} above max_gain {problem.max_gain:g}; '
                'refused'
            )
            raise DesignError(msg)


@dataclass(frozen=True)
class _Conditioned:
    """The problem in well-conditioned coordinates ``z = R x`` (see :func:`design_convex`)."""

    m: ComplexArray  # T_com = m @ x
    r: FloatArray  # R^T R = Re(M^H W M)
    d: FloatArray  # LS objective = |z - d|^2 + const
    m_z: ComplexArray  # T_com = m_z @ z
    k: ComplexArray | None = None  # G on the gain grid = k @ x (with max_gain)
    k_z: ComplexArray | None = None  # G = k_z @ z

    @classmethod
    def of(cls, problem: FirProblem) -> _Conditioned:
        m = problem.matrix()
        weights = problem.weights() / np.sum(problem.weights())
        q = np.real((m.conj().T * weights) @ m)
        q = (q + q.T) / 2
        r = np.linalg.cholesky(q + 1e-13 * np.trace(q) / q.shape[0] * np.eye(q.shape[0])).T
        d = np.linalg.solve(r.T, np.real(m.conj().T @ weights))
        r_inv = np.linalg.inv(r)
        k = problem.gain_matrix() if problem.max_gain is not None else None
        return cls(m=m, r=r, d=d, m_z=m @ r_inv, k=k, k_z=None if k is None else k @ r_inv)

    def gain(self, x: FloatArray) -> ComplexArray | None:
        """``G`` on the gain grid for the unknown ``x`` (``None`` without a gain bound)."""
        return None if self.k is None else self.k @ x


def smallest_feasible_epsilon(problem: FirProblem) -> float:
    """The smallest tolerance any ``n``-tap FIR can meet: ``min_h max_passband |T_com - 1|``.

    Solved in the orthonormal basis of the passband rows (a truncated SVD), where the
    Chebyshev problem is well conditioned.
    """
    import cvxpy as cp

    m_p = problem.matrix()[problem.passband]
    a = np.vstack([m_p.real, m_p.imag])
    u, sv, _ = np.linalg.svd(a, full_matrices=False)
    u = u[:, sv > 1e-12 * sv[0]]
    half = m_p.shape[0]
    c = cp.Variable(u.shape[1])
    t = cp.Variable()
    re, im = u[:half] @ c, u[half:] @ c
    prob = cp.Problem(cp.Minimize(t), [cp.norm(cp.vstack([re - 1, im]), 2, axis=0) <= t])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        prob.solve(solver=cp.CLARABEL)
    t_p = u[:half] @ c.value + 1j * (u[half:] @ c.value)
    return float(np.max(np.abs(t_p - 1)))


def _bounded_chebyshev(
    problem: FirProblem, cond: _Conditioned, *, epsilon: float | None, max_gain: float | None
) -> float:
    """The best passband error under a gain bound, or the smallest bound for a tolerance.

    With ``epsilon`` None: ``min t`` with ``|T_com - 1| <= t`` over the passband and ``|G| <=
    max_gain``; with ``max_gain`` None: the smallest bound ``t`` on ``|G|`` with the passband
    within ``epsilon`` (the peak on the check grid). Returns ``inf`` if the solver fails.
    """
    import cvxpy as cp

    p = problem.passband
    t_p = cond.m_z[p]
    z = cp.Variable(problem.n_taps)
    t = cp.Variable()
    bound = t if max_gain is None else max_gain * (1 - GAIN_MARGIN)
    tol = 1.0 if epsilon is None else epsilon * (1 - SOLVE_MARGIN)  # cones of order 1
    constraints = [
        cp.norm(cp.vstack([(t_p.real @ z - 1) / tol, t_p.imag @ z / tol]), 2, axis=0)
        <= (t if epsilon is None else 1.0),
        *_gain_cones(cond, z, np.arange(cond.k.shape[0]), bound),  # type: ignore[union-attr]
    ]
    prob = cp.Problem(cp.Minimize(t), constraints)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            prob.solve(solver=cp.CLARABEL, max_threads=SOLVER_THREADS, max_iter=MAX_ITERATIONS)
    except cp.error.SolverError:
        return float('inf')
    if prob.status not in ('optimal', 'optimal_inaccurate') or z.value is None:
        return float('inf')
    x = np.linalg.solve(cond.r, np.asarray(z.value, dtype=float))
    if epsilon is None:
        return float(np.max(np.abs(cond.m[p] @ x - 1)))
    return float(np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ x)))


def relaxed_for_gain(problem: FirProblem) -> tuple[FirProblem, float]:
    """The problem with the tolerance the gain bound allows, and the smallest reachable one.

    A bound on ``|G|`` often cannot coexist with a tight passband tolerance; then the design
    minimises the objective at the smallest tolerance the bound allows (just above it).

    Raises:
        DesignError: The bound needs a tolerance above ``MAX_RELAXED_EPSILON``: refused with the
            smallest bound that meets it and the unbounded design's peak gain.

    """
    cond = _Conditioned.of(problem)
    reached = _bounded_chebyshev(problem, cond, epsilon=None, max_gain=problem.max_gain)
    if reached <= problem.epsilon * (1 - SOLVE_MARGIN):
        return problem, reached
    if reached > MAX_RELAXED_EPSILON:
        loose = _bounded_chebyshev(problem, cond, epsilon=MAX_RELAXED_EPSILON, max_gain=None)
        try:
            free = design_convex(replace(problem, max_gain=None))
            x = free.h * problem.scale
            unbounded = float(np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ x)))
            meets = f'; the unbounded design (peak gain {unbounded:.4g}) meets {problem.epsilon:g}'
        except DesignError:
            meets = ''
        msg = (
            f'max_gain: no {problem.n_taps}-tap FIR keeps |G| <= {problem.max_gain:g} with the '
            f'passband within {MAX_RELAXED_EPSILON:g} up to {problem.fc_hz:g} Hz; '
            f'max_gain >= {loose:.4g} meets {MAX_RELAXED_EPSILON:g}{meets}'
        )
        raise DesignError(msg)
    return replace(problem, epsilon=min(MAX_RELAXED_EPSILON, reached * 1.001 + 1e-9)), reached


SOLVER_THREADS = 0
"""Clarabel's threads (0: its default); a sweep running designs in parallel processes sets 1."""

MAX_ITERATIONS = 80
"""Interior-point iterations per solve; an accurate solve here takes 20-50, one that needs more
ends inaccurate anyway (and is retried or refused)."""

SOLVE_MARGIN = 1e-5
"""The solver is given ``eps (1 - margin)``, so that its own tolerance cannot break ``eps``."""


def _gain_cones(cond: _Conditioned, z: Any, idx: npt.NDArray[Any], bound: Any) -> list[Any]:
    """``|G(f_i)| <= bound`` at the gain-grid points ``idx`` (second-order cones)."""
    import cvxpy as cp

    if cond.k_z is None or not idx.size:
        return []
    k = cond.k_z[idx]
    scale = float(np.max(np.abs(k)))  # cones of order 1 for the solver
    return [
        cp.norm(cp.vstack([(k.real / scale) @ z, (k.imag / scale) @ z]), 2, axis=0) <= bound / scale
    ]


def _solve_once(
    problem: FirProblem,
    cond: _Conditioned,
    form: str,
    eps: float,
    stop_idx: npt.NDArray[Any],
    *,
    gain_idx: npt.NDArray[Any] | None = None,
) -> tuple[str, FloatArray, float, float]:
    """One cvxpy/Clarabel solve; returns ``(status, x, t, seconds)``."""
    import cvxpy as cp

    p = problem.passband
    m_z = cond.m_z
    z = cp.Variable(problem.n_taps)
    t_p = m_z[p]
    constraints = [
        cp.norm(cp.vstack([(t_p.real @ z - 1) / eps, t_p.imag @ z / eps]), 2, axis=0) <= 1
    ]
    if problem.max_gain is not None and gain_idx is not None:
        constraints += _gain_cones(cond, z, gain_idx, problem.max_gain * (1 - GAIN_MARGIN))
    t_s = m_z[stop_idx]
    t = cp.Variable()
    if problem.stopband_bound is not None and stop_idx.size:
        bound = problem.stopband_bound * (1 - SOLVE_MARGIN)
        constraints.append(
            cp.norm(cp.vstack([t_s.real @ z / bound, t_s.imag @ z / bound]), 2, axis=0) <= 1
        )
    if problem.scheme == 'mm':
        constraints.append(cp.norm(cp.vstack([t_s.real @ z, t_s.imag @ z]), 2, axis=0) <= t)
        objective = cp.Minimize(t)
    elif form == 'quadratic':
        objective = cp.Minimize(cp.sum_squares(z - cond.d))
    else:
        constraints.append(cp.norm(z - cond.d) <= t)
        objective = cp.Minimize(t)
    prob = cp.Problem(objective, constraints)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # the status is checked by the caller
            prob.solve(solver=cp.CLARABEL, max_threads=SOLVER_THREADS, max_iter=MAX_ITERATIONS)
        status = str(prob.status)
    except cp.error.SolverError:
        status = 'solver error'
    seconds = time.perf_counter() - start
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        status = 'infeasible'
    if status != 'optimal':
        return status, np.zeros(problem.n_taps), 0.0, seconds
    x = np.linalg.solve(cond.r, np.asarray(z.value, dtype=float))
    t_value = float(t.value) if t.value is not None else 0.0
    return status, x, t_value, seconds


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


def design_convex(
    problem: FirProblem, *, accept_inaccurate: bool = True, _relaxed: bool = False
) -> FirSolution:
    """The global optimum of the pointwise-constrained problem (Clarabel via cvxpy).

    The unknown is expressed in the basis that makes the least-squares objective the identity
    (``z = R x``, ``R^T R = Re(M^H W M)``) and each passband cone is scaled by ``1/eps``: the
    passband rows are nearly collinear (a narrow band, many taps), and without this the
    interior-point solver stalls ("numerical error", "inaccurate") on the paper's problems.
    If the quadratic form still fails, the same problem is solved once more in epigraph form.

    A solve that ends "optimal_inaccurate" (Clarabel's reduced tolerances) is used only when
    the constraints verify and no other attempt is accurate, and then it says so in its
    status; with ``accept_inaccurate=False`` it is refused.

    With ``max_gain``, the tolerance is first checked against the bound
    (:func:`relaxed_for_gain`): a tolerance the bound cannot meet is relaxed to the best it
    allows, and the report says so (``epsilon_requested``, ``epsilon_reached``).

    Raises:
        DesignError: Infeasible (too few taps for the tolerance, say), or no accurate optimum.

    """
    if problem.max_gain is not None and not _relaxed:
        # A bound the unbounded optimum keeps already does not bind: that optimum is the answer.
        try:
            free = design_convex(
                replace(problem, max_gain=None), accept_inaccurate=accept_inaccurate
            )
        except DesignError:
            free = None
        if free is not None:
            peak = float(
                np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ (free.h * problem.scale)))
            )
            if peak <= problem.max_gain:
                return replace(
                    free,
                    residuals=free.residuals
                    | {'max_gain': problem.max_gain, 'compensator_peak_gain_check_grid': peak},
                )
        relaxed, reached = relaxed_for_gain(problem)
        if relaxed is not problem:
            solution = design_convex(relaxed, accept_inaccurate=accept_inaccurate, _relaxed=True)
            return replace(
                solution,
                residuals=solution.residuals
                | {
                    'epsilon_requested': problem.epsilon,
                    'epsilon_reached': relaxed.epsilon,
                    'epsilon_note': (
                        f'|G| <= {problem.max_gain:g} leaves a best passband error of '
                        f'{reached:.4g} above epsilon {problem.epsilon:g}: designed at '
                        f'{relaxed.epsilon:.4g}'
                    ),
                },
            )
    cond = _Conditioned.of(problem)
    m = cond.m
    p = problem.passband
    eps = problem.epsilon * (1 - SOLVE_MARGIN)
    failures: list[str] = []
    stop_all = np.flatnonzero(~p)
    needs_stopband = problem.scheme == 'mm' or problem.stopband_bound is not None
    # Retries: the epigraph form of the objective; for stopband cones, another starting subset.
    # MiniMax starts from the whole stopband: its optimum is nearly equiripple, so constraint
    # generation from a subset adds a few points per solve and ends with most of them anyway,
    # in more solves than one of all (timings in docs/performance.md).
    if problem.scheme == 'mm':
        attempts = [('quadratic', 1), ('quadratic', 3)]
    elif needs_stopband:
        attempts = [('quadratic', 8), ('epigraph', 8), ('quadratic', 3)]
    else:
        attempts = [('quadratic', 8), ('epigraph', 8)]
    inaccurate: FirSolution | None = None
    gain_all = np.arange(cond.k.shape[0]) if cond.k is not None else None
    for form, stride in attempts:
        # Stopband (and gain) cones by constraint generation: start from every stride-th
        # stopband point (every design-grid point of the gain grid), add the points the
        # solution exceeds, until none does (the full grid's optimum).
        active = stop_all[::stride] if needs_stopband else stop_all[:0]
        active_gain = gain_all  # the gain grid whole: a binding bound is broad
        elapsed = 0.0
        for _ in range(12):
            status, x, t_value, seconds = _solve_once(
                problem, cond, form, eps, active, gain_idx=active_gain
            )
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
            t_com = m @ x
            peak = (
                {}
                if problem.max_gain is None
                else {
                    'max_gain': problem.max_gain,
                    'compensator_peak_gain_check_grid': float(
                        np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ x))
                    ),
                }
            )
            solution = FirSolution(
                h=x / problem.scale,
                solver=f'clarabel ({form})',
                status=status,
                objective=objective_value(problem, t_com),
                solve_time_s=elapsed,
                residuals=residuals(problem, t_com) | peak,
            )
            if status == 'optimal':
                _verify(problem, t_com, 'clarabel', x)
                return solution
            try:
                _verify(problem, t_com, 'clarabel', x)
            except DesignError:
                pass
            else:
                if inaccurate is None or solution.objective < inaccurate.objective:
                    inaccurate = solution
        if status == 'infeasible':
            break
        failures.append(f'{form}: {status}')
    if inaccurate is not None and accept_inaccurate:
        # Clarabel met only its reduced tolerances (a relative gap of about 1e-5) but the
        # constraints hold: the design is usable and is reported as not certified optimal.
        return replace(
            inaccurate,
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
    if problem.stopband_bound is not None and status == 'infeasible':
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
        f'clarabel found no accurate optimum ({"; ".join(failures)}); refused'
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
    cond = _Conditioned.of(problem)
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

    cons = []
    if formulation == 'pointwise':

        def c_pt(v: FloatArray) -> FloatArray:
            return 1.0 - np.abs((mp @ split(v)[0] - 1) / eps) ** 2

        def j_pt(v: FloatArray) -> FloatArray:
            e = (mp @ split(v)[0] - 1) / eps
            return pad(-2 * np.real(e.conj()[:, None] * mp) / eps)

        cons.append({'type': 'ineq', 'fun': c_pt, 'jac': j_pt})
    else:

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

        cons.append({'type': 'ineq', 'fun': c_lit, 'jac': j_lit})
    if mm:

        def c_mm(v: FloatArray) -> FloatArray:
            z, t = split(v)
            return t**2 - np.abs(stop @ z) ** 2

        def j_mm(v: FloatArray) -> FloatArray:
            z, t = split(v)
            jz = -2 * np.real((stop @ z).conj()[:, None] * stop)
            return np.hstack([jz, np.full((stop.shape[0], 1), 2 * t)])

        cons.append({'type': 'ineq', 'fun': c_mm, 'jac': j_mm})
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
