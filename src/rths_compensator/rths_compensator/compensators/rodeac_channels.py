"""RoDeAC on a multi-axial test: its calibration, its running loops and its design file.

RoDeAC (:mod:`rths_compensator.compensators.rodeac`) is the maRTHS benchmark's lab baseline: one
adaptive inverse FIR per actuator, on the actuator's target and measured stroke in mm (the
units its start taps and covariance are calibrated in). A :class:`RodeacCalibration` holds each
actuator's start taps and covariance; :class:`Rodeac` runs the loops on both actuators and
:class:`TrimmedMimoFir` the MIMO FIR after them. A RoDeAC design file carries a calibration
(and, for the trimmed MIMO FIR, names the MIMO FIR's design file beside it)::

    type: rodeac
    rate_hz: 1024.0
    units: mm
    source: the benchmark package (Initial_parameters)
    mimo_design_file: mimo_fir.yaml        # only for the MIMO FIR after the loops
    actuators:
      - {theta0: [...], p0: [[...], ...]}
      - {theta0: [...], p0: [[...], ...]}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from rths_compensator.compensators.rodeac import (
    FILTER_HZ,
    FILTER_ORDER,
    FORGETTING,
    RodeacAdaptation,
    RodeacLaw,
    butterworth,
)
from rths_compensator.design.compensator_design import CompensatorError
from rths_compensator.design.mimo_fir import (
    MimoFirDesign,
    MimoFirFilter,
    read_channel_design_file,
    read_mimo_design,
)
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.contract import MM_PER_M

__all__ = [
    'RODEAC_TYPE',
    'Rodeac',
    'RodeacCalibration',
    'RodeacDesign',
    'TrimmedMimoFir',
    'calibration_from_mapping',
    'read_rodeac_design',
    'write_rodeac_design',
]

RODEAC_TYPE = 'rodeac'
"""The ``type`` of a RoDeAC design file."""


@dataclass(frozen=True, kw_only=True)
class RodeacCalibration:
    """Each actuator's start taps (newest first) and covariance, and where they come from."""

    theta0: tuple[tuple[float, ...], ...]
    p0: tuple[tuple[tuple[float, ...], ...], ...] = field(repr=False)
    source: str

    def laws(self, rate_hz: float) -> list[RodeacLaw]:
        """One RoDeAC loop per actuator with the benchmark's settings (forgetting, filter)."""
        b, a = butterworth(int(FILTER_ORDER.default), float(FILTER_HZ.default), rate_hz)
        return [
            RodeacAdaptation(
                theta0=theta,
                p0=p0,
                forgetting=float(FORGETTING.default),
                b=tuple(float(v) for v in b),
                a=tuple(float(v) for v in a),
            ).start(rate_hz)
            for theta, p0 in zip(self.theta0, self.p0, strict=True)
        ]

    def start_gain(self) -> float:
        """The largest gain of the loops' start inverse FIRs, from 0 to Nyquist."""
        w = np.linspace(0.0, math.pi, 1 << 12)
        return max(
            float(np.max(np.abs(np.polyval(np.asarray(theta)[::-1], np.exp(-1j * w)))))
            for theta in self.theta0
        )


class Rodeac:
    """RoDeAC on every actuator: each loop on its own target and measured stroke (mm)."""

    def __init__(self, calibration: RodeacCalibration, rate_hz: float) -> None:
        self._laws = calibration.laws(rate_hz)

    def prime(self, recent: npt.ArrayLike) -> None:
        """Each loop at its start taps, with its actuator's recent targets (mm) as history."""
        r = np.asarray(recent, dtype=float).reshape(-1, len(self._laws))
        for j, law in enumerate(self._laws):
            law.prime(r[:, j])

    def step(self, target: FloatArray, measured: FloatArray) -> FloatArray:
        """The commands (mm) for this step's targets, adapted on the strokes measured."""
        return np.array(
            [
                law.step(float(t), float(m))
                for law, t, m in zip(self._laws, target, measured, strict=True)
            ]
        )


class TrimmedMimoFir:
    """The MIMO FIR after a RoDeAC loop per actuator that adapts the targets it is given.

    Each loop's inverse FIR (:class:`RodeacLaw`) is fitted online, by recursive least squares,
    from its actuator's measured stroke to the target it passed on; the plant it sees is the
    MIMO FIR's compensated plant ``P G``, near the identity on the design's plant, so the loops
    take up only what the drawn plant leaves (a fraction of a sample of delay, a gain).
    """

    def __init__(
        self, design: MimoFirDesign, calibration: RodeacCalibration, rate_hz: float
    ) -> None:
        self._fir = MimoFirFilter(design)
        self._loops = Rodeac(calibration, rate_hz)

    def prime(self, recent: npt.ArrayLike) -> None:
        """The loops at their start taps on the recent targets, the FIR's window of them."""
        self._loops.prime(recent)
        self._fir.prime(recent)

    def step(self, target: FloatArray, measured: FloatArray) -> FloatArray:
        """The commands (mm): the adapted targets through the MIMO FIR."""
        return self._fir.step(self._loops.step(target, measured))


@dataclass(frozen=True, kw_only=True)
class RodeacDesign:
    """A RoDeAC design file's content: the calibration, the loop rate, the MIMO FIR after it."""

    calibration: RodeacCalibration
    rate_hz: float
    mimo: MimoFirDesign | None = field(default=None, repr=False)

    def running(self) -> InMetres:
        """The loops (and the FIR) at rest, on targets and strokes in m."""
        inner: Rodeac | TrimmedMimoFir = (
            Rodeac(self.calibration, self.rate_hz)
            if self.mimo is None
            else TrimmedMimoFir(self.mimo, self.calibration, self.rate_hz)
        )
        return InMetres(inner)

    def peak_gain(self) -> float:
        """The largest start gain from targets to commands (the MIMO FIR's times the loops')."""
        fir = 1.0 if self.mimo is None else self.mimo.peak_gain()[0]
        return fir * self.calibration.start_gain()


class InMetres:
    """A compensator in mm (RoDeAC's units) on targets and strokes in m."""

    def __init__(self, inner: Rodeac | TrimmedMimoFir) -> None:
        self._inner = inner

    def prime(self, recent: npt.ArrayLike) -> None:
        """The inner compensator's warm start on the recent targets."""
        self._inner.prime(MM_PER_M * np.asarray(recent, dtype=float))

    def step(self, target: npt.ArrayLike, measured: npt.ArrayLike | None = None) -> FloatArray:
        """The commands (m) for this step's targets (m) and the strokes measured (m)."""
        t = MM_PER_M * np.asarray(target, dtype=float)
        m = np.zeros(t.size) if measured is None else MM_PER_M * np.asarray(measured, dtype=float)
        return self._inner.step(t, m) / MM_PER_M


def calibration_from_mapping(
    doc: Mapping[str, Any], *, where: str, channels: int, n_taps: int, source: str
) -> RodeacCalibration:
    """The calibration in ``doc['actuators']`` (each ``theta0``, ``p0``), checked.

    Raises:
        CompensatorError: A missing field, or one of the wrong shape or not finite (named).

    """
    actuators = doc.get('actuators')
    if not isinstance(actuators, list) or len(actuators) != channels:
        msg = f'{where}: actuators: expected a list of {channels}'
        raise CompensatorError(msg)
    thetas, covariances = [], []
    for i, actuator in enumerate(actuators):
        at = f'{where}: actuators[{i}]'
        if not isinstance(actuator, dict):
            msg = f'{at}: expected theta0 and p0'
            raise CompensatorError(msg)
        thetas.append(_matrix(actuator.get('theta0'), (n_taps,), f'{at}.theta0'))
        covariances.append(_matrix(actuator.get('p0'), (n_taps, n_taps), f'{at}.p0'))
    return RodeacCalibration(
        theta0=tuple(tuple(float(v) for v in t) for t in thetas),
        p0=tuple(tuple(tuple(float(v) for v in row) for row in p) for p in covariances),
        source=source,
    )


def _matrix(value: object, shape: tuple[int, ...], where: str) -> FloatArray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.shape != shape or not np.all(np.isfinite(array)):
        msg = f'{where}: expected {"x".join(map(str, shape))} finite numbers'
        raise CompensatorError(msg)
    return array


def write_rodeac_design(path: Path, design: RodeacDesign) -> None:
    """Write a RoDeAC design file (and, for the trimmed MIMO FIR, its FIR's design file)."""
    from rths_compensator.design.mimo_fir import write_mimo_design

    path.parent.mkdir(parents=True, exist_ok=True)
    c = design.calibration
    doc: dict[str, Any] = {
        'type': RODEAC_TYPE,
        'rate_hz': float(design.rate_hz),
        'units': 'mm',
        'source': c.source,
    }
    if design.mimo is not None:
        fir = path.with_name(f'{path.stem}_mimo_fir.yaml')
        write_mimo_design(fir, design.mimo)
        doc['mimo_design_file'] = fir.name
    doc['actuators'] = [
        {'theta0': list(theta), 'p0': [list(row) for row in p0]}
        for theta, p0 in zip(c.theta0, c.p0, strict=True)
    ]
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


def read_rodeac_design(
    path: Path, *, rate_hz: float, channels: int, doc: Mapping[str, Any] | None = None
) -> RodeacDesign:
    """Read and check a RoDeAC design file (:func:`write_rodeac_design`'s form).

    ``doc``: the file's content, where the caller has read it already.

    Raises:
        CompensatorError: Missing file, a field (named) missing or wrong, another rate or
            number of actuators, a MIMO FIR design file refused (named).

    """
    doc = read_channel_design_file(
        path, kind=RODEAC_TYPE, fields='rate_hz, actuators', error=CompensatorError, doc=doc
    )
    rate = doc.get('rate_hz')
    if isinstance(rate, bool) or not isinstance(rate, (int, float)):
        msg = f'{path}: rate_hz: expected a number, got {rate!r}'
        raise CompensatorError(msg)
    if abs(float(rate) - rate_hz) > 1e-9 * rate_hz:
        msg = f'{path}: rate_hz: designed for {float(rate):g} Hz, the loop runs at {rate_hz:g} Hz'
        raise CompensatorError(msg)
    if doc.get('units', 'mm') != 'mm':
        msg = f"{path}: units: RoDeAC's loops are calibrated in mm, got {doc.get('units')!r}"
        raise CompensatorError(msg)
    actuators = doc.get('actuators')
    first = actuators[0] if isinstance(actuators, list) and actuators else {}
    n_taps = len(first.get('theta0') or ()) if isinstance(first, dict) else 0
    calibration = calibration_from_mapping(
        doc,
        where=str(path),
        channels=channels,
        n_taps=max(1, n_taps),
        source=str(doc.get('source', path)),
    )
    mimo = None
    if doc.get('mimo_design_file'):
        try:
            mimo = read_mimo_design(
                path.parent / str(doc['mimo_design_file']), rate_hz=rate_hz, channels=channels
            )
        except ValueError as err:
            msg = f'{path}: mimo_design_file: {err}'
            raise CompensatorError(msg) from None
    return RodeacDesign(calibration=calibration, rate_hz=float(rate), mimo=mimo)
