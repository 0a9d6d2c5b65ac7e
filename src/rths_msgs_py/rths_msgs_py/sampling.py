"""The instant a measurement belongs to: the loop's sampling convention.

The actuator holds command ``u_k`` over ``[t_k, t_k+1)``; the plant's output at ``t_k+1`` is
the first one that responds to it. Two conventions label that output:

* ``tick`` (a lab's recording, and the paper's): the measurement of step ``k`` is taken when
  command ``k`` is sent, at ``t_k``, so it responds to the commands up to ``k - 1``. Desired and
  measured of one step share one controller tick.
* ``end_of_hold``: the measurement of step ``k`` is taken at the end of command ``k``'s hold,
  at ``t_k+1``: one sample earlier in the record, so every delay reads one period shorter.

A record in one convention is the other's shifted by one step (:func:`convert_measured`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError

__all__ = [
    'DEFAULT_SAMPLING',
    'LEGACY_SAMPLING',
    'SAMPLINGS',
    'Sampling',
    'SamplingError',
    'check_sampling',
    'convert_measured',
    'recorded_sampling',
]

Sampling = Literal['tick', 'end_of_hold']
SAMPLINGS: tuple[Sampling, ...] = ('tick', 'end_of_hold')
DEFAULT_SAMPLING: Sampling = 'tick'
# What a run description without a ``sampling`` entry was recorded in (rths before the choice).
LEGACY_SAMPLING: Sampling = 'end_of_hold'


class SamplingError(RthsError, ValueError):
    """An unknown sampling convention."""


def check_sampling(value: object, *, field: str = 'sampling') -> Sampling:
    """``value`` as a sampling convention, or :class:`SamplingError` naming ``field``."""
    if value not in SAMPLINGS:
        msg = f'{field}: must be one of {", ".join(SAMPLINGS)}, got {value!r}'
        raise SamplingError(msg)
    return value


def recorded_sampling(run_info: dict[str, object]) -> Sampling:
    """The convention a run description says its measurements were recorded in."""
    return check_sampling(run_info.get('sampling', LEGACY_SAMPLING), field='run_info.sampling')


def convert_measured(values: npt.ArrayLike, *, recorded: Sampling, wanted: Sampling) -> FloatArray:
    """A measured series recorded in one convention, on the step grid of another.

    ``end_of_hold`` to ``tick``: step ``k`` takes the measurement of step ``k - 1``, and step 0
    reads 0 (at rest, the sensors zeroed before the test). ``tick`` to ``end_of_hold``: step ``k``
    takes that of step ``k + 1``; the last step's is not in the record (``nan``).
    """
    check_sampling(recorded, field='recorded')
    check_sampling(wanted, field='wanted')
    m = np.asarray(values, dtype=float).reshape(-1)
    if recorded == wanted or m.size == 0:
        return m.copy()
    if wanted == 'tick':
        return np.r_[0.0, m[:-1]]
    return np.r_[m[1:], np.nan]
