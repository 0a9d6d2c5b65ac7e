"""Ground accelerations for RTHS: recorded earthquakes (CSV, PEER NGA ``.AT2``) and BLWN.

A record is read in g, linearly interpolated to the loop rate (an accelerogram is piecewise
linear between its samples, which is also how the exact reference treats it) and scaled so that
the motion played has the requested peak (the paper's 0.033 g for El Centro and 0.013 g for
BLWN, Section 6.2).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.files import LARGEST_VALUE, too_large
from rths_substructure.dynamics.signals import (
    BandLimitedWhiteNoise,
    CsvSignal,
    SignalError,
    resample_linear,
)

G = 9.80665
"""Standard gravity, m/s^2."""
AT2_HEADER_LINES = 4
_AT2_STEP = re.compile(r'NPTS\s*=\s*(\d+)\s*,\s*DT\s*=\s*([-+.\dEe]+)', re.IGNORECASE)


class GroundMotionError(SignalError):
    """A ground motion that cannot be used; the message names the file and line or the field."""


@dataclass(frozen=True, kw_only=True)
class GroundMotion:
    """A ground acceleration at the loop rate.

    Attributes:
        acceleration: Samples in m/s^2, one per loop step.
        rate_hz: The loop rate.
        description: Source, scaling and duration, for the run's record.

    """

    acceleration: FloatArray
    rate_hz: float
    description: dict[str, Any]

    @property
    def steps(self) -> int:
        """Number of loop steps."""
        return int(self.acceleration.size)

    @property
    def peak_g(self) -> float:
        """Peak absolute acceleration in g."""
        return float(np.max(np.abs(self.acceleration)) / G)


def read_at2(path: Path) -> tuple[float, FloatArray]:
    """Read a PEER NGA ``.AT2`` file: ``(time step s, accelerations in g)``.

    Raises:
        GroundMotionError: Missing file, no ``NPTS=, DT=`` line, a value that is not a number,
            or a count that disagrees with ``NPTS`` (each named with the file and line).

    """
    if not path.is_file():
        msg = f'ground.file: no such file: {path}'
        raise GroundMotionError(msg)
    lines = path.read_text(encoding='utf-8', errors='replace').splitlines()
    if len(lines) < AT2_HEADER_LINES:
        msg = f'{path}:{len(lines) or 1}: empty or truncated AT2 file (4 header lines expected)'
        raise GroundMotionError(msg)
    match = _AT2_STEP.search(lines[AT2_HEADER_LINES - 1])
    if match is None:
        msg = f'{path}:{AT2_HEADER_LINES}: expected "NPTS= n, DT= dt SEC"'
        raise GroundMotionError(msg)
    npts, dt = int(match.group(1)), float(match.group(2))
    if not np.isfinite(dt) or dt <= 0:
        msg = f'{path}:{AT2_HEADER_LINES}: time step must be positive, got {dt!r}'
        raise GroundMotionError(msg)
    values: list[float] = []
    for lineno, line in enumerate(lines[AT2_HEADER_LINES:], start=AT2_HEADER_LINES + 1):
        for token in line.split():
            try:
                value = float(token)
            except ValueError:
                msg = f'{path}:{lineno}: not a number: {token!r}'
                raise GroundMotionError(msg) from None
            if not np.isfinite(value):
                msg = f'{path}:{lineno}: not finite: {token!r}'
                raise GroundMotionError(msg)
            if too_large(value):
                msg = (
                    f'{path}:{lineno}: {token} is beyond +-{LARGEST_VALUE:g} (its square overflows)'
                )
                raise GroundMotionError(msg)
            values.append(value)
    if len(values) != npts:
        msg = f'{path}:{len(lines)}: {len(values)} values, the header says NPTS={npts}'
        raise GroundMotionError(msg)
    if npts < 2:
        msg = f'{path}:{len(lines)}: needs at least 2 samples'
        raise GroundMotionError(msg)
    return dt, np.asarray(values)


def read_record(path: Path, *, time_step_s: float | None = None) -> tuple[FloatArray, FloatArray]:
    """A record's ``(time s, acceleration g)``: ``.AT2`` by its suffix, otherwise CSV.

    A CSV file has ``time_s,accel_g`` columns, or one column of accelerations in g with
    ``time_step_s`` given. A time column whose step is not uniform, or differs from
    ``time_step_s``, is refused with its line.

    Raises:
        GroundMotionError: A file that cannot be used, named with the line.

    """
    if path.suffix.lower() == '.at2':
        dt, acc = read_at2(path)
        if time_step_s is not None and abs(dt - time_step_s) > 1e-6 * time_step_s:
            msg = f'{path}:{AT2_HEADER_LINES}: DT={dt:g} s, expected {time_step_s:g} s'
            raise GroundMotionError(msg)
        return cast(FloatArray, np.arange(acc.size) * dt), acc
    try:
        t, acc = CsvSignal(path=path, time_step_s=time_step_s, field='ground.file').read()
    except SignalError as err:
        raise GroundMotionError(str(err)) from None
    if t is None:
        msg = f'{path}: one column of accelerations needs ground.time_step_s'
        raise GroundMotionError(msg)
    return t, acc


def record_motion(
    path: Path,
    *,
    rate_hz: float,
    peak_g: float,
    time_step_s: float | None = None,
    max_duration_s: float | None = None,
) -> GroundMotion:
    """A recorded ground motion scaled to ``peak_g`` and resampled to the loop rate.

    The whole record is scaled, then (with ``max_duration_s``) only its beginning is kept.

    Raises:
        GroundMotionError: The file is refused, or the record is all zeros.

    """
    if not np.isfinite(peak_g) or peak_g <= 0:
        msg = f'ground.peak_g: must be positive, got {peak_g!r}'
        raise GroundMotionError(msg)
    t, acc_g = read_record(path, time_step_s=time_step_s)
    recorded_peak = float(np.max(np.abs(acc_g)))
    if recorded_peak == 0:
        msg = f'{path}: the record is all zeros'
        raise GroundMotionError(msg)
    acceleration = resample_linear(t, acc_g * G, rate_hz)
    scale = peak_g * G / float(np.max(np.abs(acceleration)))  # the peak of what is played
    acceleration *= scale
    if max_duration_s is not None:
        acceleration = acceleration[: max(2, round(max_duration_s * rate_hz))]
    return GroundMotion(
        acceleration=acceleration,
        rate_hz=rate_hz,
        description={
            'source': 'file',
            'file': str(path),
            'record_time_step_s': float(t[1] - t[0]),
            'record_peak_g': recorded_peak,
            'peak_g': peak_g,
            'scale': scale,
            'duration_s': (acceleration.size - 1) / rate_hz,
        },
    )


def blwn_motion(
    *,
    rate_hz: float,
    peak_g: float,
    bandwidth_hz: float,
    duration_s: float,
    seed: int,
    taper_s: float,
) -> GroundMotion:
    """Band-limited white-noise ground acceleration with peak ``peak_g``.

    Raises:
        GroundMotionError: A refused value (named ``ground.<field>``).

    """
    if not np.isfinite(peak_g) or peak_g <= 0:
        msg = f'ground.peak_g: must be positive, got {peak_g!r}'
        raise GroundMotionError(msg)
    noise = BandLimitedWhiteNoise(
        bandwidth_hz=bandwidth_hz,
        peak_m=peak_g * G,
        duration_s=duration_s,
        seed=seed,
        taper_s=taper_s,
        field='ground',
    )
    try:
        acceleration = noise.generate(rate_hz)
    except SignalError as err:
        raise GroundMotionError(str(err)) from None
    return GroundMotion(
        acceleration=acceleration,
        rate_hz=rate_hz,
        description={
            'source': 'blwn',
            'bandwidth_hz': bandwidth_hz,
            'peak_g': peak_g,
            'duration_s': duration_s,
            'seed': seed,
        },
    )
