"""Model files: an identified ARX model written to and read from YAML (an ``arx`` plant file)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rths_compensator.identification.arx_fit import IdentificationError
from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.files import number_field, read_mapping, whole_number_field
from rths_msgs_py.models.arx import UNIT_CIRCLE_TOLERANCE, ArxModel, ModelError
from rths_msgs_py.models.plants import ContinuousPlant, PlantError
from rths_msgs_py.sampling import LEGACY_SAMPLING, Sampling, SamplingError, check_sampling


def _complex_pairs(values: FloatArray | ComplexArray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in values]


def model_document(model: ArxModel, **extra: Any) -> dict[str, Any]:
    """The model file's content.

    A ``plant:`` ARX section (runnable by the actuator simulator as a plant file) and an
    ``identified:`` section with poles, zeros, the B+*/B-* split and ``extra``.
    """
    b_plus, b_minus = model.split_zeros()
    return {
        'plant': {**model.as_mapping(), 'name': 'identified'},
        'identified': {
            'na': model.na,
            'nb': model.nb,
            'poles': _complex_pairs(model.poles),
            'zeros': _complex_pairs(model.zeros),
            'unit_circle_tolerance': UNIT_CIRCLE_TOLERANCE,
            'b_plus': [float(v) for v in b_plus],
            'b_minus': [float(v) for v in b_minus],
            'unstable_zeros': _complex_pairs(
                model.zeros[np.abs(model.zeros) >= 1 - UNIT_CIRCLE_TOLERANCE]
            ),
            **extra,
        },
    }


def write_model(path: Path, model: ArxModel, **extra: Any) -> None:
    """Write a model file (YAML)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        yaml.safe_dump(model_document(model, **extra), sort_keys=False), encoding='utf-8'
    )


def model_sampling(path: Path) -> Sampling:
    """The sampling convention a model file's data were recorded in.

    A file written before the convention was recorded is ``end_of_hold``.

    Raises:
        IdentificationError: No such file, or an unknown convention (named).

    """
    doc = read_mapping(
        path,
        error=IdentificationError,
        missing='{path}: no such model file',
        shape='a model file (plant: {type: arx, a, b, fs})',
    )
    info = doc.get('identified') or {}
    try:
        return check_sampling(
            info.get('sampling', LEGACY_SAMPLING) if isinstance(info, dict) else LEGACY_SAMPLING,
            field=f'{path}: identified.sampling',
        )
    except SamplingError as err:
        raise IdentificationError(str(err)) from None


def read_model(path: Path) -> ArxModel:
    """Read and check a model file.

    Raises:
        IdentificationError: Missing file, wrong shape (``a``/``b`` against ``na``/``nb``),
            non-finite coefficient or unstable A, naming the file and the field.

    """
    doc = read_mapping(
        path,
        error=IdentificationError,
        missing='{path}: no such model file',
        shape='a model file (plant: {type: arx, a, b, fs})',
    )
    plant = doc.get('plant')
    if not isinstance(plant, dict) or plant.get('type') != 'arx':
        msg = f'{path}: plant: expected an ARX section (plant: {{type: arx, a, b, fs}})'
        raise IdentificationError(msg)
    try:
        a = np.asarray(plant.get('a'), dtype=float)
        b = np.asarray(plant.get('b'), dtype=float)
    except (TypeError, ValueError):
        msg = f'{path}: plant.a, plant.b: must be lists of numbers'
        raise IdentificationError(msg) from None
    fields: dict[str, Any] = {'where': 'plant', 'file': path, 'error': IdentificationError}
    rate = number_field(plant, 'fs', minimum=0, above=True, **fields)
    # written by write_model; an identified model's is 0
    delay = whole_number_field(plant, 'delay_steps', default=0, **fields)
    if a.ndim != 1 or b.ndim != 1 or a.size < 1 or b.size < 1:
        msg = f'{path}: plant.a and plant.b: must be non-empty lists of numbers'
        raise IdentificationError(msg)
    info = doc.get('identified', {}) or {}
    for key, arr, extra_len in (('na', a, 1), ('nb', b, 0)):
        if key in info and int(info[key]) + extra_len != arr.size:
            name = 'a' if key == 'na' else 'b'
            msg = (
                f'{path}: plant.{name}: has {arr.size} coefficients but identified.{key} = '
                f'{info[key]} needs {int(info[key]) + extra_len}'
            )
            raise IdentificationError(msg)
    try:
        return ArxModel(a=a, b=b, rate_hz=rate, delay_steps=delay).require_stable()
    except ModelError as err:
        msg = f'{path}: {err}'
        raise IdentificationError(msg) from None


def read_continuous_fit(path: Path, *, poles: int = 3) -> ContinuousPlant:
    """The ``poles``-pole continuous fit (Eq. 1) recorded in a model file by ``rths identify``.

    Raises:
        IdentificationError: No such file, or no such fit in it (the field named).

    """
    doc = read_mapping(
        path,
        error=IdentificationError,
        missing='{path}: no such model file',
        shape='a model file (plant: {type: arx, a, b, fs})',
    )
    key = f'{poles}_poles'
    fit = ((doc.get('identified') or {}).get('continuous_fits') or {}).get(key)
    if not isinstance(fit, dict):
        msg = f'{path}: identified.continuous_fits.{key}: missing (run rths identify again)'
        raise IdentificationError(msg)
    try:
        values = tuple(complex(float(re), float(im)) for re, im in fit['poles'])
        gain = float(fit['K'])
    except (KeyError, TypeError, ValueError):
        msg = f'{path}: identified.continuous_fits.{key}: poles [[re, im], ...] and K expected'
        raise IdentificationError(msg) from None
    try:
        return ContinuousPlant.all_pole(f'identified {key.replace("_", " ")}', values, gain)
    except PlantError as err:
        msg = f'{path}: identified.continuous_fits.{key}: {err}'
        raise IdentificationError(msg) from None
