"""The FIR design's solves: the dense interior-point method against the problem as cvxpy states
it (Clarabel at tightened tolerances), the gain bound on grids finer than the design's, and
Clarabel wherever the dense method gives up."""

from __future__ import annotations

from dataclasses import replace

import cvxpy as cp
import numpy as np
import pytest

from rths_compensator.design import fir_problem
from rths_compensator.design.fir_problem import (
    GAIN_MARGIN,
    SOLVE_MARGIN,
    DesignError,
    FirProblem,
    design_convex,
    objective_value,
)
from rths_compensator.identification.model_files import read_model
from rths_msgs_py.blas import blas_threads, limit_blas_threads, one_blas_thread

from helpers import ROOT

MODEL2_FILE = ROOT / 'config' / 'models' / 'model2_identified.yaml'
EQ16_B_MINUS = np.array([-5.508e-5, 9.164e-5])


def small_problem(**values: object) -> FirProblem:
    """The identified Model #2's FIR problem with 40 taps on 256 points (fc = 32 Hz)."""
    model = read_model(MODEL2_FILE)
    b_plus, b_minus = model.split_zeros()
    base = {
        'b_minus': b_minus,
        'rate_hz': 1024.0,
        'n_taps': 40,
        'fc_hz': 32.0,
        'n_freq': 256,
        'prefix': (model.a, b_plus),
    }
    return FirProblem(**(base | values))


def cvxpy_optimum(problem: FirProblem) -> float:
    """The pointwise problem written out in cvxpy on the whole grids, in the taps' own
    coordinates, solved by Clarabel at tolerances 100 times tighter than the defaults."""
    m = problem.matrix()
    x = cp.Variable(problem.n_taps)
    p = problem.passband
    constraints = [cp.abs(m[p] @ x - 1) <= problem.epsilon * (1 - SOLVE_MARGIN)]
    if problem.max_gain is not None:
        k = problem.gain_matrix()
        scale = float(np.max(np.abs(k)))
        bound = problem.max_gain * (1 - GAIN_MARGIN) / scale
        constraints.append(cp.abs((k / scale) @ x) <= bound)
    if problem.scheme == 'mm':
        objective = cp.Minimize(cp.max(cp.abs(m[~p] @ x)))
    else:
        w = problem.weights() / np.sum(problem.weights())
        objective = cp.Minimize(cp.sum(cp.multiply(w, cp.abs(m @ x - 1) ** 2)))
    prob = cp.Problem(objective, constraints)
    prob.solve(solver=cp.CLARABEL, tol_feas=1e-10, tol_gap_abs=1e-10, tol_gap_rel=1e-10)
    assert prob.status == 'optimal'
    return objective_value(problem, m @ x.value)


@pytest.mark.parametrize(
    ('values', 'bound'),
    [
        ({}, 'none'),
        ({'scheme': 'wls'}, 'none'),
        ({'scheme': 'mm'}, 'none'),
        ({'max_gain': 3000.0}, 'binds'),  # the unbounded peak is 4.5e4
        ({'max_gain': 3000.0, 'scheme': 'mm'}, 'binds'),
        ({'max_gain': 1000.0}, 'relaxes'),  # to eps 0.066
    ],
)
def test_the_design_is_the_optimum_of_the_problem_cvxpy_states(values, bound):
    problem = small_problem(**values)
    solution = design_convex(problem)
    assert solution.solver.startswith('interior point')
    assert solution.status == 'optimal'
    eps = solution.residuals.get('epsilon_reached', problem.epsilon)
    assert (eps > problem.epsilon) == (bound == 'relaxes')
    assert solution.objective == pytest.approx(
        cvxpy_optimum(replace(problem, epsilon=eps)), rel=1e-7
    )
    x = solution.h * problem.scale
    t_com = problem.response(x)
    assert np.max(np.abs(t_com[problem.passband] - 1)) <= eps * (1 - SOLVE_MARGIN) * (1 + 1e-9)
    if problem.max_gain is not None:
        dense = np.max(np.abs(problem.gain(x, 64)))  # 64 times the design grid
        assert dense <= problem.max_gain
        assert dense > (1 - 2 * GAIN_MARGIN) * problem.max_gain  # it binds


def test_a_solve_the_dense_method_gives_up_is_clarabels(monkeypatch):
    problem = small_problem(max_gain=3000.0)
    dense = design_convex(problem)
    monkeypatch.setattr(fir_problem, 'dense_ipm', lambda *_, **__: None)
    sparse = design_convex(problem)
    assert sparse.solver == 'clarabel (quadratic)'
    assert sparse.objective == pytest.approx(dense.objective, rel=1e-6)
    np.testing.assert_allclose(sparse.h, dense.h, rtol=0, atol=1e-4 * np.max(np.abs(dense.h)))


def test_an_infeasible_tolerance_ends_the_dense_solve_and_clarabel_says_why():
    problem = FirProblem(
        b_minus=EQ16_B_MINUS, rate_hz=1024.0, n_taps=3, fc_hz=128.0, scheme='ls', epsilon=0.001
    )
    cond = fir_problem.ConditionedProblem.of(problem)
    status, _, _, _, solver = fir_problem.solve_once(
        problem, cond, 'quadratic', problem.epsilon, np.arange(0)
    )
    assert (status, solver) == ('infeasible', 'clarabel')
    with pytest.raises(DesignError, match=r'infeasible: no 3-tap FIR meets .* \(the best is 0\.49'):
        design_convex(problem)


def test_the_ffts_give_the_matrix_products():
    rng = np.random.default_rng(0)
    problem = small_problem(max_gain=1.0)
    x = rng.standard_normal(problem.n_taps)
    np.testing.assert_allclose(problem.response(x), problem.matrix() @ x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(problem.gain(x, 8), problem.gain_matrix(8) @ x, rtol=1e-10)
    folded = small_problem(n_freq=16)  # 40 taps on an FFT of 30: folded onto it
    np.testing.assert_allclose(folded.response(x), folded.matrix() @ x, rtol=1e-12, atol=1e-12)


def test_nesterov_todd_scaling_and_the_step_to_the_cones_boundary():
    rng = np.random.default_rng(1)

    def interior(count: int) -> np.ndarray:
        u = rng.standard_normal((count, 3))
        u[:, 0] = np.hypot(u[:, 1], u[:, 2]) + rng.uniform(0.01, 2.0, count)
        return u

    s, z = interior(50), interior(50)
    scaling = fir_problem.ConeScaling.of(s, z)
    np.testing.assert_allclose(scaling.apply(z), scaling.inverse(s), rtol=1e-10)
    u = rng.standard_normal((50, 3))
    np.testing.assert_allclose(scaling.inverse(scaling.apply(u)), u, rtol=1e-10, atol=1e-12)
    direction = rng.standard_normal((50, 3))
    alpha = fir_problem.soc_step(s, direction)
    moved = s + alpha * direction
    depth = moved[:, 0] - np.hypot(moved[:, 1], moved[:, 2])
    assert np.min(depth) == pytest.approx(0.0, abs=1e-12)  # one reaches the boundary
    assert np.all(depth >= -1e-12)  # none leaves its cone
    assert fir_problem.soc_step(s, np.tile([1.0, 0.0, 0.0], (50, 1))) == np.inf


def test_the_design_runs_blas_on_one_thread_and_gives_the_count_back():
    back = limit_blas_threads(2)  # the suite runs on one: start from two
    try:
        before = blas_threads()
        assert before  # numpy's and scipy's wheels each carry one
        assert max(before) == 2  # (one started on one thread may not go above it)
        with one_blas_thread():
            assert blas_threads() == [1] * len(before)
        assert blas_threads() == before
    finally:
        back()
