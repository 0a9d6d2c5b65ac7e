"""One FIR for a set of plants: the robust form of the paper's design (Eqs. 6-14).

The compensator keeps the nominal model's prefix, ``G = A0*/B0+* . H`` (Eq. 6), and ``H`` is
chosen for every member plant ``T_i`` of the set at once, with ``T_com,i = T_i G`` (Eq. 8 for
the nominal):

* minimise the worst case (or the mean) over the members of the passband part of Eq. 10,
  ``sum_{f <= fc} |T_com,i(f) - 1|^2`` (LS and WLS agree there; the stopband has no target a
  set of plants can share),
* under Eq. 12 for every member, ``|T_com,i(0) - 1| <= eps``, and the gain bound
  ``|G(f)| <= max_gain`` at every frequency, which is required: without it the stopband is
  free, and on the benchmark's transfer system the optimum's gain reached 3e6.

The pointwise passband constraints of the nominal design are not imposed: a set whose members
differ by more than ``eps`` cannot meet them, and the objective is their robust form. It is a
second-order cone program, solved in the basis that makes every constraint row of order one
(a QR factor of the stacked passband and gain rows), and verified afterwards. The worst case
is solved in its epigraph form; the same problem with squared errors is solved only when that
solve fails or its solution misses a constraint.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from rths_compensator.design.fir_problem import (
    CONSTRAINT_SLACK,
    GAIN_CHECK_FACTOR,
    GAIN_MARGIN,
    MAX_ITERATIONS,
    SOLVE_MARGIN,
    SOLVER_THREADS,
    DesignError,
    FirProblem,
    FirSolution,
)
from rths_compensator.design.fir_problem import residuals as nominal_residuals
from rths_msgs_py.arrays import ComplexArray, FloatArray

OBJECTIVES = ('worst', 'mean')
"""How the members' objectives combine: the largest, or their mean."""


@dataclass(frozen=True, kw_only=True)
class RobustFirProblem:
    """An FIR design problem over a set of plants.

    Attributes:
        nominal: The nominal problem: its grid, taps, cut-off, scheme (``ls`` or ``wls``),
            tolerance, gain bound and prefix ``(A0*, B0+*)``, which is required.
        responses: ``(m, N)``: each member plant's response ``T_i`` on ``nominal.freqs_hz``
            (the nominal model's among them, if it is to count).
        objective: ``worst`` or ``mean`` of the members' objectives.

    """

    nominal: FirProblem
    responses: ComplexArray = field(repr=False)
    objective: str = 'worst'

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            msg = (
                f'robust_objective: must be one of {", ".join(OBJECTIVES)}, got {self.objective!r}'
            )
            raise DesignError(msg)
        if self.nominal.scheme == 'mm':
            msg = 'scheme: a robust design minimises LS or WLS (Eq. 10), not MiniMax'
            raise DesignError(msg)
        if self.nominal.prefix is None:
            msg = 'prefix: a robust design needs the nominal model A0*/B0+*'
            raise DesignError(msg)
        if self.nominal.stopband_bound is not None:
            msg = 'stopband_bound: not available for a robust design; bound |G| with max_gain'
            raise DesignError(msg)
        r = np.asarray(self.responses)
        if r.ndim != 2 or r.shape[1] != self.nominal.n_freq or r.shape[0] < 1:
            msg = f'responses: expected (members, {self.nominal.n_freq}), got {r.shape}'
            raise DesignError(msg)
        if not np.all(np.isfinite(r)):
            msg = 'responses: a member plant has a non-finite response'
            raise DesignError(msg)

    def prefix_response(self, freqs_hz: FloatArray) -> ComplexArray:
        """``A0*/B0+*`` at ``freqs_hz``."""
        zinv = np.exp(-2j * np.pi * freqs_hz / self.nominal.rate_hz)
        a_star, b_plus = (np.asarray(c, dtype=float)[::-1] for c in self.nominal.prefix or ())
        response = np.polyval(a_star, zinv) / np.polyval(b_plus, zinv)
        return np.asarray(response, dtype=complex)  # complex already: numpy's stubs say float

    def scale(self) -> float:
        """``g``: the unknown is ``x = g h`` (``|T_0 P0|`` at DC: taps of order 1)."""
        dc = abs(complex(self.responses[0, 0] * self.prefix_response(np.zeros(1))[0]))
        return dc if dc > 0 else 1.0

    def matrices(self) -> ComplexArray:
        """``(m, N, n)``: ``T_com,i(f_j) = M[i, j] @ x``."""
        f = self.nominal.freqs_hz
        w = 2 * np.pi * f / self.nominal.rate_hz
        basis = np.exp(-1j * np.outer(w, np.arange(self.nominal.n_taps)))
        front = np.asarray(self.responses) * self.prefix_response(f)[None, :] / self.scale()
        return front[:, :, None] * basis[None, :, :]

    def gain_matrix(self, factor: int) -> ComplexArray:
        """``G(f) = K @ x`` on a grid ``factor`` times finer than the design grid."""
        f = self.nominal.gain_freqs_hz(factor)
        w = 2 * np.pi * f / self.nominal.rate_hz
        front = self.prefix_response(f) / self.scale()
        return front[:, None] * np.exp(-1j * np.outer(w, np.arange(self.nominal.n_taps)))


@dataclass(frozen=True)
class _Basis:
    """Coordinates ``z = R x``: ``R`` the QR factor of the stacked passband and gain rows."""

    m: ComplexArray  # (m, N, n): T_com = m @ x
    passband_z: ComplexArray  # (m, P, n): passband rows in z
    dc_z: ComplexArray  # (m, n): T_com(0) = dc_z @ z
    gain_z: ComplexArray  # (G, n): G / max_gain on the gain grid
    r: FloatArray

    @classmethod
    def of(cls, problem: RobustFirProblem, max_gain: float) -> _Basis:
        m = problem.matrices()
        p = problem.nominal.passband
        k = problem.gain_matrix(2) / max_gain
        rows = [np.vstack([mi[p].real, mi[p].imag]) for mi in m] + [np.vstack([k.real, k.imag])]
        # mode='r' gives R alone; numpy's stubs type every mode as a QRResult
        r = cast('FloatArray', np.linalg.qr(np.vstack(rows), mode='r'))
        r_inv = np.linalg.inv(r)
        return cls(
            m=m,
            passband_z=m[:, p] @ r_inv,
            dc_z=m[:, 0] @ r_inv,
            gain_z=k @ r_inv,
            r=r,
        )


def _solve(basis: _Basis, problem: RobustFirProblem, form: str) -> tuple[str, FloatArray | None]:
    """One Clarabel solve of the robust problem; ``(status, x)``."""
    import cvxpy as cp

    nominal = problem.nominal
    eps = nominal.epsilon * (1 - SOLVE_MARGIN)
    z = cp.Variable(nominal.n_taps)
    errors = [cp.hstack([pz.real @ z - 1, pz.imag @ z]) for pz in basis.passband_z]
    constraints = [cp.abs(dz.real @ z - 1) <= eps for dz in basis.dc_z]  # Eq. 12
    constraints.append(
        cp.norm(cp.vstack([basis.gain_z.real @ z, basis.gain_z.imag @ z]), 2, axis=0)
        <= 1 - GAIN_MARGIN
    )
    if problem.objective == 'mean':
        objective = cp.Minimize(sum(cp.sum_squares(e) for e in errors) / len(errors))
    else:
        t = cp.Variable()
        constraints += [
            (cp.norm(e, 2) <= t) if form == 'epigraph' else (cp.sum_squares(e) <= t) for e in errors
        ]
        objective = cp.Minimize(t)
    prob = cp.Problem(objective, constraints)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # the status is checked here
            prob.solve(solver=cp.CLARABEL, max_threads=SOLVER_THREADS, max_iter=MAX_ITERATIONS)
    except cp.error.SolverError:
        return 'solver error', None
    status = str(prob.status)
    if status not in ('optimal', 'optimal_inaccurate') or z.value is None:
        return status, None
    return status, np.linalg.solve(basis.r, np.asarray(z.value, dtype=float))


def _verify(basis: _Basis, problem: RobustFirProblem, x: FloatArray) -> str:
    """Why ``x`` misses a constraint on the full grids, or ``''``."""
    nominal = problem.nominal
    dc = np.abs(basis.m[:, 0] @ x - 1)
    if np.max(dc) > nominal.epsilon * (1 + CONSTRAINT_SLACK) + 1e-12:
        return f'a member misses Eq. 12 (|T(0) - 1| = {np.max(dc):.4g})'
    peak = float(np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ x)))
    if peak > float(nominal.max_gain or 0.0) * (1 + CONSTRAINT_SLACK):
        return f'the gain {peak:.4g} is above max_gain {nominal.max_gain:g}'
    return ''


def design_robust(problem: RobustFirProblem) -> FirSolution:
    """The convex optimum of the robust problem (module docstring), verified.

    Raises:
        DesignError: No ``max_gain``, or no solve that verifies.

    """
    nominal = problem.nominal
    if nominal.max_gain is None:
        msg = (
            'max_gain: a robust design needs a bound on |G| (the stopband is otherwise free; '
            "the node's gain_limit is a good choice)"
        )
        raise DesignError(msg)
    dc = np.abs(np.asarray(problem.responses)[:, 0])
    spread = float(np.max(dc) / np.min(dc)) if np.min(dc) > 0 else np.inf
    if spread > (1 + nominal.epsilon) / (1 - nominal.epsilon):
        # one real G(0) for every member: |G(0) T_i(0) - 1| <= eps needs max/min <= (1+eps)/(1-eps)
        smallest = (spread - 1) / (spread + 1)
        msg = (
            f"robust: the member plants' DC gains differ by a factor {spread:.4g}: no "
            f'compensator gives each unit DC gain within epsilon {nominal.epsilon:g} (Eq. 12); '
            f'epsilon >= {smallest:.4g} can'
        )
        raise DesignError(msg)
    start = time.perf_counter()
    basis = _Basis.of(problem, nominal.max_gain)
    failures = []
    kept: tuple[str, FloatArray] | None = None
    forms = ('epigraph', 'squared') if problem.objective == 'worst' else ('quadratic',)
    for form in forms:
        status, x = _solve(basis, problem, form)
        if x is None:
            failures.append(f'{form}: {status}')
            continue
        why = _verify(basis, problem, x)
        if why:
            failures.append(f'{form}: {why}')
            continue
        kept = (
            (status, x)
            if status == 'optimal'
            else (
                'optimal_inaccurate (constraints verified, optimality within reduced tolerances)',
                x,
            )
        )
        break  # the next form is for a solve that fails or misses a constraint
    if kept is None:
        msg = f'robust: clarabel found no design that verifies ({"; ".join(failures)}); refused'
        raise DesignError(msg)
    status, x = kept
    p = nominal.passband
    errors = np.abs(basis.m[:, p] @ x - 1)  # (m, P)
    per_member = np.mean(errors**2, axis=1)
    peak = float(np.max(np.abs(problem.gain_matrix(GAIN_CHECK_FACTOR) @ x)))
    return FirSolution(
        h=x / problem.scale(),
        solver=f'clarabel (robust {problem.objective})',
        status=status,
        objective=float(
            np.max(per_member) if problem.objective == 'worst' else np.mean(per_member)
        ),
        solve_time_s=time.perf_counter() - start,
        residuals=nominal_residuals(nominal, basis.m[0] @ x)
        | {
            'members': float(len(per_member)),
            'worst_member_passband_rms_error': float(np.sqrt(np.max(per_member))),
            'mean_member_passband_rms_error': float(np.sqrt(np.mean(per_member))),
            'members_max_passband_error': float(np.max(errors)),
            'members_eq12_dc_error': float(np.max(np.abs(basis.m[:, 0] @ x - 1))),
            'max_gain': float(nominal.max_gain),
            'compensator_peak_gain_check_grid': peak,
        },
    )
