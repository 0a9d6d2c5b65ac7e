"""A rigid coupler between a node's translation and rotation and horizontal actuators' strokes.

What OpenFresco calls the experimental setup: each actuator is attached to a rigid coupler at
``(xv, yv)`` from the controlled node (m), horizontal, and only the horizontal motion of its
attachment point counts (the actuators' swivel is neglected). A node moving by ``x`` (m) and
turning by ``theta`` (rad, counter-clockwise) moves attachment ``i`` horizontally by::

    stroke_i = x + d_i (cos(theta + alpha_i) - cos(alpha_i)),  d_i = |(xv, yv)|,
    alpha_i = atan2(yv, xv)

(:meth:`Coupler.to_actuators`, exact). :meth:`Coupler.to_frame` inverts it exactly (Newton's
method from the linearised inverse, to the last bits of a double);
:meth:`Coupler.benchmark_to_frame` is the maRTHS benchmark's own inverse as its model wires
it (for two actuators symmetric about the node: exact in ``theta``, but ``x`` computed with
``sin(theta)`` in place of ``theta``, an ``O(theta^3)`` difference). :meth:`Coupler.jacobian`
is the linearised map at rest, ``stroke ~ x - yv theta``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import read_mapping

__all__ = ['MARTHS_COUPLER', 'Coupler', 'CouplerError', 'read_setup']

NEWTON_ITERATIONS = 20
NEWTON_TOLERANCE = 1e-15


class CouplerError(RthsError, ValueError):
    """A coupler that cannot be used, or strokes no pose of it gives; the message says which."""


@dataclass(frozen=True, kw_only=True)
class Coupler:
    """Horizontal actuators on a rigid coupler at one node (two DOFs: ``x``, ``theta``).

    Attributes:
        attachments_m: ``(xv, yv)`` of each actuator's attachment from the node (m).

    """

    attachments_m: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        """Refuse a geometry that cannot tell the rotation from the translation."""
        points = np.asarray(self.attachments_m, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 2:
            msg = 'attachments_m: expected two or more (xv, yv) pairs in m'
            raise CouplerError(msg)
        if not np.all(np.isfinite(points)) or np.any(np.hypot(points[:, 0], points[:, 1]) == 0):
            msg = 'attachments_m: every attachment must be finite and away from the node'
            raise CouplerError(msg)
        if np.ptp(points[:, 1]) == 0.0:
            msg = 'attachments_m: the attachments are at one height, so a rotation is not seen'
            raise CouplerError(msg)

    @property
    def channels(self) -> int:
        """Number of actuators."""
        return len(self.attachments_m)

    def arms(self) -> tuple[FloatArray, FloatArray]:
        """Each attachment's distance from the node (m) and angle from the horizontal (rad)."""
        return self._arms

    @cached_property
    def _arms(self) -> tuple[FloatArray, FloatArray]:
        """:meth:`arms`, computed once (read-only arrays: every step of a test asks for them)."""
        points = np.asarray(self.attachments_m, dtype=float)
        distance, angle = (
            np.hypot(points[:, 0], points[:, 1]),
            np.arctan2(points[:, 1], points[:, 0]),
        )
        distance.flags.writeable = angle.flags.writeable = False
        return distance, angle

    def to_actuators(self, x: npt.ArrayLike, theta: npt.ArrayLike) -> FloatArray:
        """Each actuator's stroke (m) for the node's ``x`` (m) and ``theta`` (rad).

        ``x`` and ``theta`` may be arrays of one shape; the strokes have that shape with the
        actuators along a new last axis.
        """
        d, alpha = self.arms()
        xs = np.asarray(x, dtype=float)[..., None]
        th = np.asarray(theta, dtype=float)[..., None]
        return xs + d * (np.cos(th + alpha) - np.cos(alpha))

    def jacobian(self) -> FloatArray:
        """``d stroke / d (x, theta)`` at rest, ``(channels, 2)``: rows ``(1, -yv)``."""
        points = np.asarray(self.attachments_m, dtype=float)
        return np.column_stack([np.ones(self.channels), -points[:, 1]])

    def to_frame(self, strokes: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(x, theta)`` whose strokes are ``strokes`` (m; actuators along the last axis).

        With two actuators the pose is exact; with more, the least-squares pose (Gauss-Newton).

        Raises:
            CouplerError: Strokes of the wrong width, not finite, or that no pose gives.

        """
        s = np.asarray(strokes, dtype=float)
        if s.shape[-1:] != (self.channels,) or not np.all(np.isfinite(s)):
            msg = f'strokes: expected finite values, {self.channels} per pose, got shape {s.shape}'
            raise CouplerError(msg)
        flat = s.reshape(-1, self.channels)
        pinv = np.linalg.pinv(self.jacobian())
        pose = flat @ pinv.T  # the linearised inverse: the start
        d, alpha = self.arms()
        for _ in range(NEWTON_ITERATIONS):
            x, th = pose[:, :1], pose[:, 1:]
            residual = x + d * (np.cos(th + alpha) - np.cos(alpha)) - flat
            slope = -d * np.sin(th + alpha)  # d stroke / d theta, per pose and actuator
            normal = np.empty((flat.shape[0], 2, 2))  # J^T J of each pose (J = [1, slope])
            normal[:, 0, 0] = self.channels
            normal[:, 0, 1] = normal[:, 1, 0] = slope.sum(axis=1)
            normal[:, 1, 1] = (slope * slope).sum(axis=1)
            rhs = np.column_stack([residual.sum(axis=1), (slope * residual).sum(axis=1)])
            step = np.linalg.solve(normal, rhs[..., None])[..., 0]
            pose = pose - step
            if np.max(np.abs(step), initial=0.0) <= NEWTON_TOLERANCE * max(
                1.0, float(np.max(np.abs(pose), initial=0.0))
            ):
                break
        else:
            msg = 'strokes: no pose of the coupler gives them (Newton did not converge)'
            raise CouplerError(msg)
        shape = s.shape[:-1]
        return pose[:, 0].reshape(shape), pose[:, 1].reshape(shape)

    def benchmark_to_frame(self, strokes: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The maRTHS model's own inverse: ``theta = asin(D)``, ``x`` with ``D`` for ``theta``.

        ``D = (s1 - s2) / (2 d_2 sin(alpha_2))``; ``x = s1 - d_1 (cos(alpha_1 + D) -
        cos(alpha_1))``. For two actuators only, as the benchmark wires it.

        Raises:
            CouplerError: Not two actuators, or strokes whose ``|D|`` exceeds 1.

        """
        if self.channels != 2:
            msg = 'benchmark_to_frame: the benchmark wires two actuators'
            raise CouplerError(msg)
        s = np.asarray(strokes, dtype=float)
        d, alpha = self.arms()
        ratio = (s[..., 0] - s[..., 1]) / (2.0 * d[1] * math.sin(alpha[1]))
        if np.any(np.abs(ratio) > 1.0):
            msg = 'strokes: the two strokes differ by more than the coupler can turn'
            raise CouplerError(msg)
        theta = np.arcsin(ratio)
        x = s[..., 0] - d[0] * (np.cos(alpha[0] + ratio) - math.cos(alpha[0]))
        return np.asarray(x, dtype=float), np.asarray(theta, dtype=float)


MARTHS_COUPLER = Coupler(attachments_m=((0.2667, -0.127), (0.2667, 0.127)))
"""The maRTHS benchmark's coupler: actuator 1 0.127 m below the controlled node, actuator 2
0.127 m above, both 0.2667 m from it horizontally."""


def read_setup(path: Path) -> Coupler:
    """The experimental setup a file describes (``setup: {type: rigid_coupler, attachments_m}``).

    Raises:
        CouplerError: A missing file, invalid YAML, or a field that cannot be used (named).

    """
    doc = read_mapping(
        path,
        error=CouplerError,
        missing='{path}: no such setup file',
        shape="a mapping with 'setup:'",
    )
    setup = doc.get('setup')
    if not isinstance(setup, dict):
        msg = f'{path}: setup: expected a mapping (type, attachments_m)'
        raise CouplerError(msg)
    if setup.get('type') != 'rigid_coupler':
        msg = f"{path}: setup.type: must be 'rigid_coupler', got {setup.get('type')!r}"
        raise CouplerError(msg)
    attachments = setup.get('attachments_m')
    pairs = []
    for i, pair in enumerate(attachments if isinstance(attachments, list) else [None]):
        if (
            not isinstance(pair, list)
            or len(pair) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in pair)
        ):
            msg = f'{path}: setup.attachments_m[{i}]: expected [xv, yv] in m, got {pair!r}'
            raise CouplerError(msg)
        pairs.append((float(pair[0]), float(pair[1])))
    try:
        return Coupler(attachments_m=tuple(pairs))
    except CouplerError as err:
        raise CouplerError(f'{path}: setup.{err}') from None
