"""``fir``: the paper's optimal FIR compensator, ``G = A*/B+* . H`` (Eq. 6).

``H`` is an ``n``-tap FIR that approximates the inverse of the unstable zeros ``B-*`` up to the
cut-off ``f_c``, found by LS, WLS or MiniMax under the constraints of Eqs. 12-14
(:mod:`rths_compensator.design.fir_problem`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rths_compensator.compensators.model_inverse import FloatArray, InversionResult, design_on_model
from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    Retuning,
    predicted_performance,
)
from rths_compensator.design.fir_problem import (
    SCHEMES,
    DesignError,
    FirProblem,
    check_solve_memory,
    design_convex,
    design_slsqp,
)
from rths_compensator.design.robust_fir import OBJECTIVES, RobustFirProblem, design_robust
from rths_compensator.identification.arx_fit import IdentificationError
from rths_compensator.identification.model_files import model_sampling, read_model
from rths_compensator.registry import (
    EPSILON,
    CompensatorSpec,
    CompensatorType,
    DesignContext,
    StudyVariants,
    build_design,
)
from rths_msgs_py.files import resolve_path
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue

SWEEP_TAPS = (25, 50, 75, 100, 200, 300)
SWEEP_CUTOFFS_HZ = (32.0, 64.0, 96.0, 128.0)
"""The paper's compensator study: 3 schemes x 6 tap counts x 4 cut-offs = 72 designs."""
RTHS_TAPS = (75, 100, 200, 300, 400)
RTHS_CUTOFF_HZ = 32.0
"""The paper's RTHS campaign (Section 6.2): every scheme at these tap counts, f_c = 32 Hz."""

PARAMETERS = (
    ParameterSpec(
        name='scheme', default='ls', description='FIR scheme (Eqs. 10-11).', choices=SCHEMES
    ),
    ParameterSpec(
        name='n_taps',
        default=200,
        description='FIR parameters n.',
        min_value=1,
        max_value=2000,
        flag='n',
    ),
    ParameterSpec(
        name='fc_hz',
        default=64.0,
        description='FIR cut-off frequency (Hz), below Nyquist.',
        min_value=0.0,
        flag='fc',
    ),
    EPSILON,
    ParameterSpec(
        name='n_freq',
        default=1024,
        description='FIR design frequency points N.',
        min_value=16,
        max_value=16384,
    ),
    ParameterSpec(
        name='stopband_bound',
        default=0.0,
        description='Bound on |T_com| above fc (0: none).',
        min_value=0.0,
    ),
    ParameterSpec(
        name='max_gain',
        default=0.0,
        description=(
            "Bound on the compensator's gain |G(f)| at every frequency (0: none); a bound "
            'that a tight tolerance cannot meet relaxes epsilon to the best it allows.'
        ),
        min_value=0.0,
    ),
    ParameterSpec(
        name='robust_models',
        default='',
        description=(
            'Robust FIR: more model files (comma-separated; a folder stands for its *.yaml, '
            "e.g. the benchmark plant's draws of rths vrths --write-plants), "
            'designed for with the nominal model_file at once (needs max_gain; empty: the '
            'nominal design).'
        ),
    ),
    ParameterSpec(
        name='adapt_interval_s',
        default=0.0,
        description=(
            'Adaptive FIR: re-identify the plant from the loop data and redesign every this '
            'many seconds while the test runs (0: a fixed FIR).'
        ),
        min_value=0.0,
        max_value=3600.0,
    ),
    ParameterSpec(
        name='adapt_window_s',
        default=2.0,
        description=(
            'Adaptive FIR: the commands and measurements each re-identification fits (the '
            'last 0.3 of it held out to judge the new model against the running one), s.'
        ),
        min_value=0.05,
        max_value=600.0,
    ),
    ParameterSpec(
        name='adapt_min_improvement',
        default=0.2,
        description=(
            "Adaptive FIR: switch only when the new model's held-out simulation error is at "
            "most 1 - this times the running model's."
        ),
        min_value=0.0,
        max_value=1.0,
    ),
    ParameterSpec(
        name='adapt_apply_s',
        default=0.5,
        description=(
            'Adaptive FIR: from the end of the window to the step the new design takes effect '
            '(the time the design may take; the loop waits there if it is not ready), s.'
        ),
        min_value=0.0,
        max_value=60.0,
    ),
    ParameterSpec(
        name='robust_objective',
        default='worst',
        description="Robust FIR: minimise the members' passband error: worst case or mean.",
        choices=OBJECTIVES,
    ),
)


def validate(values: Mapping[str, ParameterValue], rate_hz: float) -> None:
    """``0 < f_c < f_s / 2``.

    Raises:
        ParameterError: ``fc_hz`` outside it.

    """
    fc = float(values['fc_hz'])
    if not 0 < fc < rate_hz / 2:
        msg = f'fc_hz: must be above 0 and below Nyquist ({rate_hz / 2:g} Hz), got {fc:g}'
        raise ParameterError(msg)
    if float(values.get('adapt_interval_s', 0.0)) and str(values.get('robust_models', '')).strip():
        msg = (
            'adapt_interval_s: an adaptive FIR follows one re-identified model; '
            'robust_models must be empty'
        )
        raise ParameterError(msg)


@contextlib.contextmanager
def _fir_refusal() -> Iterator[None]:
    """An FIR problem or solve refused (``DesignError``) as a ``CompensatorError``."""
    try:
        yield
    except DesignError as err:
        msg = f'fir: {err}'
        raise CompensatorError(msg) from None
    except MemoryError:  # the estimate of check_solve_memory was short: refused all the same
        msg = 'fir: the design ran out of memory: lower n_taps or n_freq'
        raise CompensatorError(msg) from None


def fir_problem(
    spec: CompensatorSpec,
    b_minus: FloatArray,
    rate_hz: float,
    *,
    prefix: tuple[FloatArray, FloatArray] | None = None,
) -> FirProblem:
    """The FIR design problem (Eqs. 6-14) ``spec`` asks for on ``B-*``.

    ``prefix`` is ``(A*, B+*)``, which a ``max_gain`` bound needs.
    """
    with _fir_refusal():
        return FirProblem(
            b_minus=b_minus,
            rate_hz=rate_hz,
            n_taps=int(spec['n_taps']),
            fc_hz=float(spec['fc_hz']),
            scheme=str(spec['scheme']),
            epsilon=float(spec['epsilon']),
            n_freq=int(spec['n_freq']),
            stopband_bound=float(spec['stopband_bound']) or None,
            max_gain=float(spec['max_gain']) or None,
            prefix=prefix,
        )


def _member_files(given: str, base_dir: Path | None) -> list[tuple[str, Path]]:
    """``robust_models``' files: each comma-separated entry, a folder for its ``*.yaml``."""
    out = []
    for raw in (p.strip() for p in given.split(',')):
        if not raw:
            continue
        path = resolve_path(raw, base_dir)
        if path.is_dir():
            found = sorted(path.glob('*.yaml'))
            if not found:
                msg = f'robust_models: {path} holds no model file (*.yaml)'
                raise CompensatorError(msg)
            out += [(str(f), f) for f in found]
        else:
            out.append((raw, path))
    return out


def robust_members(spec: CompensatorSpec, context: DesignContext) -> list[tuple[str, ArxModel]]:
    """The robust design's member models: the nominal ``model_file`` and ``robust_models``.

    Raises:
        CompensatorError: A member file that cannot be read, at another rate, or recorded in
            another sampling convention than the nominal model (named).

    """
    nominal_file = str(spec['model_file'])
    members = [(nominal_file, context.model(spec))]
    nominal_sampling = model_sampling(resolve_path(nominal_file, context.base_dir))
    nominal_path = resolve_path(nominal_file, context.base_dir).resolve()
    for raw, path in _member_files(str(spec['robust_models']), context.base_dir):
        if path.resolve() == nominal_path:  # a folder that holds the nominal model too
            continue
        try:
            model = read_model(path)
            sampling = model_sampling(path)
        except IdentificationError as err:
            msg = f'robust_models: {err}'
            raise CompensatorError(msg) from None
        if abs(model.rate_hz - context.rate_hz) > 1e-9 * context.rate_hz:
            msg = (
                f'robust_models: {path} is at {model.rate_hz:g} Hz, '
                f'the loop at {context.rate_hz:g} Hz'
            )
            raise CompensatorError(msg)
        if sampling != nominal_sampling:
            msg = (
                f'robust_models: {path} was recorded in {sampling} sampling, the nominal model '
                f'in {nominal_sampling}'
            )
            raise CompensatorError(msg)
        members.append((raw, model))
    return members


def redesign_on(values: Mapping[str, Any], *, rate_hz: float, model: ArxModel) -> CompensatorDesign:
    """The FIR of ``values`` designed on ``model`` (an adaptive FIR's redesign)."""
    return build_design(CompensatorSpec.of('fir', **dict(values)), rate_hz=rate_hz, model=model)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """The convex optimum of the FIR problem, ``A* H`` over ``B+*`` (robust with members)."""
    members = robust_members(spec, context) if str(spec['robust_models']).strip() else []

    def inversion(a_star: FloatArray, b_plus: FloatArray, b_minus: FloatArray) -> InversionResult:
        with _fir_refusal():
            problem = fir_problem(spec, b_minus, context.rate_hz, prefix=(a_star, b_plus))
            check_solve_memory(problem, members=1 + len(members))
            if members:
                f = problem.freqs_hz
                responses = np.array([model.frequency_response(f) for _, model in members])
                robust = RobustFirProblem(
                    nominal=problem, responses=responses, objective=str(spec['robust_objective'])
                )
                solution = design_robust(robust)
            else:
                solution = design_convex(problem)
        report: dict[str, Any] = {
            'optimisation': solution.as_dict(),
            'h': [float(v) for v in solution.h],
        }
        if members:
            report['robust'] = {'objective': str(spec['robust_objective']), 'members': []}
        return np.convolve(a_star, solution.h), b_plus, report

    design = design_on_model(spec, context, inversion)
    if float(spec['adapt_interval_s']):
        retuning = Retuning(
            interval_s=float(spec['adapt_interval_s']),
            window_s=float(spec['adapt_window_s']),
            min_improvement=float(spec['adapt_min_improvement']),
            apply_s=float(spec['adapt_apply_s']),
            model=context.model(spec),
            values=dict(spec.values),
            design=redesign_on,
        )
        design = replace(design, retuning=retuning)
    if members:
        rows: list[dict[str, Any]] = [
            {'model': name, **_member_prediction(design, model)} for name, model in members
        ]
        report = dict(design.report)
        report['robust'] = {**report['robust'], 'members': rows}
        for key in ('predicted_delay_ms_0_20hz', 'predicted_rms_error_pct_0_20hz'):
            report[f'robust_worst_{key}'] = max(abs(r[key]) for r in rows)
        design = replace(design, report=report)
    return design


def _member_prediction(design: CompensatorDesign, model: ArxModel) -> dict[str, float]:
    """The design's predicted delay and RMS error over 0-20 Hz on one member model."""
    predicted = predicted_performance(design, model.frequency_response)
    keys = ('predicted_delay_ms_0_20hz', 'predicted_rms_error_pct_0_20hz')
    return {k: float(predicted[k]) for k in keys}


def cross_check(spec: CompensatorSpec, context: DesignContext) -> dict[str, dict[str, Any]]:
    """The FIR problem of ``spec`` solved locally with SLSQP, beside the convex design.

    Both formulations, from NPZ-Ignore's start: ``literal`` (the paper's Eqs. 12-14 as norms
    of the passband magnitude and phase errors) and ``pointwise`` (the convex problem's
    constraints). Each entry holds the solver, status, objective, Eq. 12-14 residuals and
    solve time, as the convex design's ``optimisation`` report does.

    Raises:
        CompensatorError: ``spec`` is not an FIR, or its model or problem is refused.

    """
    if spec.type != TYPE.name:
        msg = f'cross-check: only an FIR design has one, not {spec.type}'
        raise CompensatorError(msg)
    model = context.model(spec)
    b_plus, b_minus = model.split_zeros()
    problem = fir_problem(spec, b_minus, context.rate_hz, prefix=(model.a, b_plus))
    with _fir_refusal():
        return {
            form: design_slsqp(problem, formulation=form).as_dict()
            for form in ('literal', 'pointwise')
        }


def cost(values: Mapping[str, ParameterValue]) -> float:
    """Relative solve time: the taps, three times over for MiniMax."""
    return float(values['n_taps']) * (3.0 if values['scheme'] == 'mm' else 1.0)


TYPE = CompensatorType(
    name='fir',
    summary="The paper's optimal FIR: A*/B+* . H, H by LS, WLS or MiniMax (Eqs. 6-14).",
    build=build,
    parameters=PARAMETERS,
    needs_model=True,
    validate=validate,
    studies={
        'sweep': StudyVariants(
            axes={'scheme': SCHEMES, 'n_taps': SWEEP_TAPS, 'fc_hz': SWEEP_CUTOFFS_HZ}
        ),
        'rths': StudyVariants(
            axes={'scheme': SCHEMES, 'n_taps': RTHS_TAPS}, fixed={'fc_hz': RTHS_CUTOFF_HZ}
        ),
    },
    labels={'n_taps': 'n', 'fc_hz': 'fc'},
    cost=cost,
)
