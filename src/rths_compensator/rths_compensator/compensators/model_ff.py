"""``model_ff``: model-based feedforward on the poles of Model #1 or #2 (Table 2, Table 3).

``G(s) = alpha^k prod(s - p_i) / prod(s - alpha p_i)``: the plant's ``k`` poles cancelled and
moved ``alpha`` times further out, discretised at the loop rate by ``zoh``, ``tustin`` or
``matched``. ``plant_model: identified`` takes the poles of the 3-pole continuous fit (Eq. 1,
Table 3's form) that ``rths identify`` recorded in ``model_file``: the design from the lab's own
identification of another plant (the vRTHS benchmark's).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    checked_on,
)
from rths_compensator.identification.arx_fit import IdentificationError
from rths_compensator.identification.model_files import read_continuous_fit
from rths_compensator.registry import (
    EPSILON,
    MODEL_FILE,
    CompensatorSpec,
    CompensatorType,
    DesignContext,
    StudyVariants,
)
from rths_msgs_py.files import resolve_path
from rths_msgs_py.models.plants import (
    ContinuousPlant,
    discrete_equivalent,
    discretise,
    named_plant,
    plant_names,
)
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue
from rths_msgs_py.sampling import DEFAULT_SAMPLING

DISCRETISATIONS = ('zoh', 'tustin', 'matched')
TABLE3_PLANTS = ('model1', 'model2')
"""The plants of the paper's studies (Table 3)."""


IDENTIFIED = 'identified'
"""``plant_model``: the 3-pole continuous fit of ``model_file`` (``rths identify``)."""


def model_based_plants() -> tuple[str, ...]:
    """The plants a compensator may be designed on (``plant_model``'s choices).

    The registered ones and the identified model's fit.
    """
    return (*plant_names(model_based=True), IDENTIFIED)


PARAMETERS = (
    ParameterSpec(
        name='alpha',
        default=5.0,
        description='model_ff alpha: the compensated poles are alpha times the plant poles.',
        min_value=1.0,
    ),
    ParameterSpec(
        name='plant_model',
        default='model1',
        description='model_ff plant (Table 3), or identified: the 3-pole fit of model_file.',
        choices_from=model_based_plants,
    ),
    MODEL_FILE,
    ParameterSpec(
        name='discretisation',
        default='tustin',
        description='model_ff discretisation.',
        choices=DISCRETISATIONS,
    ),
    EPSILON,
)


def validate(values: Mapping[str, ParameterValue], rate_hz: float) -> None:
    """``alpha > 1`` and the compensated poles below Nyquist.

    Raises:
        ParameterError: Either is not so.

    """
    a = float(values['alpha'])
    if a <= 1.0:
        msg = f'alpha: must be above 1 (it scales the poles out), got {a:g}'
        raise ParameterError(msg)
    if values['plant_model'] == IDENTIFIED:  # its poles are read when it is built
        return
    fastest = float(
        np.max(np.abs(a * np.asarray(named_plant(str(values['plant_model'])).model.poles)))
    )
    if fastest / (2 * np.pi) >= rate_hz / 2:
        msg = (
            f"alpha, loop_rate_hz: the compensated poles (alpha {a:g} times the plant's, up to "
            f'{fastest / 2 / np.pi:.0f} Hz) are beyond Nyquist at a loop rate of {rate_hz:g} Hz '
            f'({rate_hz / 2:g} Hz): lower alpha or raise the loop rate'
        )
        raise ParameterError(msg)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """The discretised lead on the Table 3 plant's poles, checked on that plant."""
    plant = model_ff_plant(spec, context)
    poles = np.asarray(plant.poles)
    a = float(spec['alpha'])
    fastest = float(np.max(np.abs(a * poles))) / (2 * np.pi)
    if fastest >= context.rate_hz / 2:
        msg = f'model_ff: alpha {a:g} puts the poles beyond Nyquist ({fastest:.0f} Hz)'
        raise CompensatorError(msg)
    compensator = ContinuousPlant(
        name='model_ff',
        num=tuple(a**poles.size * np.real(np.poly(poles))),
        den=tuple(np.real(np.poly(a * poles))),
    )
    try:
        num, den = discrete_equivalent(
            compensator, rate_hz=context.rate_hz, method=str(spec['discretisation'])
        )
    except ValueError as err:
        raise CompensatorError(f'model_ff: {err}') from None
    design = CompensatorDesign(
        type=spec.type, rate_hz=context.rate_hz, num=num, den=den, parameters=dict(spec.values)
    )
    if spec['plant_model'] == IDENTIFIED:  # checked on the identified model itself
        arx = context.model(spec)
        return checked_on(design, arx, epsilon=float(spec['epsilon']), dc_gain=arx.dc_gain)
    # predicted as the paper's loop records it (the default sampling convention, tick)
    model = discretise(plant, rate_hz=context.rate_hz).as_sampled(DEFAULT_SAMPLING)
    design = replace(design, report={'predicted_sampling': DEFAULT_SAMPLING})
    return checked_on(design, model, epsilon=float(spec['epsilon']), dc_gain=1.0)


def model_ff_plant(spec: CompensatorSpec, context: DesignContext) -> ContinuousPlant:
    """The continuous plant ``spec`` designs on: a registered one or the identified fit.

    Raises:
        CompensatorError: ``identified`` without a usable ``model_file`` (named).

    """
    name = str(spec['plant_model'])
    if name != IDENTIFIED:
        return named_plant(name).model
    raw = str(spec['model_file'])
    if not raw:
        msg = 'model_file: plant_model identified needs the model file of rths identify'
        raise CompensatorError(msg)
    try:
        return read_continuous_fit(resolve_path(raw, context.base_dir))
    except IdentificationError as err:
        msg = f'model_file: {err}'
        raise CompensatorError(msg) from None


TYPE = CompensatorType(
    name='model_ff',
    summary='Model-based feedforward: the Table 3 plant poles cancelled, alpha times out.',
    build=build,
    parameters=PARAMETERS,
    validate=validate,
    studies={
        'sweep': StudyVariants(axes={'plant_model': TABLE3_PLANTS, 'alpha': (3.0, 5.0, 7.0)}),
        'rths': StudyVariants(axes={'plant_model': TABLE3_PLANTS, 'alpha': (5.0, 7.0, 10.0)}),
    },
    labels={'alpha': 'a'},
)
