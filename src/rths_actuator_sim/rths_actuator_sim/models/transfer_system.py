"""The vRTHS benchmark's transfer system as a physical model: servo-valve, actuator, specimen.

Block structure (Silva et al. 2020, Section 3.2; the package's Simulink model): the command
``u`` times ``gain`` minus the measured position drives the servo-valve
``a1b0 / (s^2 + b1 s + b2)``; its flow, less the control-structure interaction ``a2 x'``, drives
the actuator ``1 / (s + a3)`` whose output is the force ``F`` on the specimen
``me x'' + ce x' + ke x = F``. The states are ``[q, q', F, x, x']``; the outputs are the
displacement, velocity, acceleration and the force ``F`` (what a load cell measures). Because the
specimen is part of the states, another specimen changes the plant's dynamics, as in a lab.

Its command-to-displacement transfer function is the paper's Eq. 22,
``G_P(s) = gain a1b0 / (A5 s^5 + ... + A0)`` (:meth:`TransferSystem.closed_form`).

Uncertainty (the benchmark's Table 2): trial 1 is nominal; a later trial draws ``a3``, ``b1``,
``b2`` and ``ke`` from normal distributions (``ce`` follows ``ke`` at the specimen's damping
ratio) with a seed (:meth:`TransferSystem.trial`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.linalg import expm

from rths_actuator_sim.physical_plants import HystereticPlant
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.lti import zero_order_hold
from rths_msgs_py.models.plants import ContinuousPlant, DiscretePlant, PlantError
from rths_msgs_py.models.specimen import specimen_damping

SPECIMEN_DAMPING_RATIO = 0.0097
"""The benchmark specimen's damping ratio: ``ce = 2 zeta sqrt(ke me)``."""

UNCERTAINTY_STD: dict[str, float] = {'a3': 1.3, 'b1': 3.3, 'b2': 3.3e3, 'ke': 50e3}
"""Standard deviations of the perturbed parameters (the benchmark's Table 2)."""


@dataclass(frozen=True, kw_only=True)
class TransferSystem:
    """The benchmark's servo-hydraulic actuator and specimen (nominal values by default).

    Attributes:
        gain: Multiplies the command (the outer loop's gain).
        a1b0: Servo-valve gain.
        a2: Control-structure interaction coefficient.
        a3: Actuator pole (1/s).
        b1: Servo-valve damping term.
        b2: Servo-valve stiffness term.
        me: Specimen mass (kg).
        ke: Specimen stiffness (N/m).
        ce: Specimen damping (N s/m); by default ``2 zeta sqrt(ke me)``, zeta 0.0097.

    """

    gain: float = 1.0261
    a1b0: float = 2.1283e13
    a2: float = 4.2297e6
    a3: float = 3.3
    b1: float = 425.0
    b2: float = 9.9976e4
    me: float = 29.13
    ke: float = 1190e3
    ce: float | None = None

    def __post_init__(self) -> None:
        if self.ce is None:
            ce = specimen_damping(
                mass_kg=self.me, stiffness_n_per_m=self.ke, damping_ratio=SPECIMEN_DAMPING_RATIO
            )
            object.__setattr__(self, 'ce', ce)
        for name in ('gain', 'a1b0', 'a2', 'a3', 'b1', 'b2', 'me', 'ke', 'ce'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0 or (value == 0 and name in ('me', 'a1b0')):
                msg = f'transfer_system.{name}: must be finite and positive, got {value!r}'
                raise PlantError(msg)

    def state_space(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(A, B, C, D)`` of states ``[q, q', F, x, x']``, outputs ``[x, x', x'', F]``."""
        ce = float(self.ce)  # type: ignore[arg-type]
        a = np.array(
            [
                [0.0, 1.0, 0.0, 0.0, 0.0],
                [-self.b2, -self.b1, 0.0, -self.a1b0, 0.0],  # unity inner position loop
                [1.0, 0.0, -self.a3, 0.0, -self.a2],  # actuator, minus the CSI term
                [0.0, 0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 1.0 / self.me, -self.ke / self.me, -ce / self.me],
            ]
        )
        b = np.array([0.0, self.a1b0 * self.gain, 0.0, 0.0, 0.0])
        c = np.vstack([np.eye(5)[3], np.eye(5)[4], a[4], np.eye(5)[2]])
        d = np.zeros(4)
        return a, b, c, d

    def closed_form(self) -> ContinuousPlant:
        """The command-to-displacement transfer function of the paper's Eq. 22."""
        me, ke, ce = self.me, self.ke, float(self.ce)  # type: ignore[arg-type]
        a1, a2, a3, b1, b2 = self.a1b0, self.a2, self.a3, self.b1, self.b2
        k1 = ke + ce * a3 + a2
        k2 = ce + me * a3
        den = (
            me,
            k2 + me * b1,
            k1 + k2 * b1 + me * b2,
            ke * a3 + k1 * b1 + k2 * b2,
            ke * a3 * b1 + k1 * b2,
            ke * a3 * b2 + a1,
        )
        return ContinuousPlant(name='vrths_transfer_system', num=(self.gain * a1,), den=den)

    def discretise(self, *, rate_hz: float) -> DiscretePlant:
        """Exact zero-order hold at the loop rate; the outputs read at the end of the interval.

        Raises:
            PlantError: A rate that is not positive.

        """
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'loop_rate_hz: must be positive, got {rate_hz!r}'
            raise PlantError(msg)
        a_c, b_c, c_c, d_c = self.state_space()
        phi, gamma = zero_order_hold(a_c, b_c, 1.0 / rate_hz)  # outputs at the interval's end
        return DiscretePlant(
            name='vrths_transfer_system',
            rate_hz=rate_hz,
            a=phi,
            b=gamma,
            c=c_c @ phi,
            d=c_c @ gamma + d_c,
        )

    @property
    def stiffness_n_per_m(self) -> float:
        """The specimen's stiffness ``ke`` (N/m)."""
        return self.ke

    def with_stiffness(self, stiffness_n_per_m: float) -> TransferSystem:
        """The same plant with the specimen's stiffness ``ke`` changed; ``ce`` and ``me`` kept.

        A softening or a stiffening of the spring alone: the damping stays what it was.
        """
        return replace(self, ke=stiffness_n_per_m)

    def discretise_stiffnesses(
        self, stiffnesses: Sequence[float], *, rate_hz: float
    ) -> list[DiscretePlant]:
        """:meth:`discretise` of this plant with each specimen stiffness, in one batched ``expm``.

        The plants a stiffness schedule needs, built before the run (a ramp can need
        thousands): one ``scipy.linalg.expm`` of the stacked augmented matrices.

        Raises:
            PlantError: A rate that is not positive.

        """
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'loop_rate_hz: must be positive, got {rate_hz!r}'
            raise PlantError(msg)
        if not stiffnesses:
            return []
        dt = 1.0 / rate_hz
        a_c, b_c, c_c, d_c = self.state_space()
        big = np.zeros((len(stiffnesses), 6, 6))
        big[:, :5, :5] = a_c * dt
        big[:, 4, 3] = -np.asarray(stiffnesses, dtype=float) / self.me * dt
        big[:, :5, 5] = b_c * dt
        e = expm(big)
        plants = []
        for k, e_k in zip(stiffnesses, e, strict=True):
            c_k = c_c.copy()
            c_k[2, 3] = -k / self.me  # the acceleration row is the specimen's row of A
            phi, gamma = e_k[:5, :5].copy(), e_k[:5, 5].copy()
            plants.append(
                DiscretePlant(
                    name='vrths_transfer_system',
                    rate_hz=rate_hz,
                    a=phi,
                    b=gamma,
                    c=c_k @ phi,
                    d=c_k @ gamma + d_c,
                )
            )
        return plants

    def discretise_hysteretic(self, *, rate_hz: float, substeps: int) -> HystereticPlant:
        """Exact ZOH over ``dt / substeps`` with a second input: a force on the specimen.

        The specimen becomes ``me x'' + ce x' + ke x + f_h = F``: ``ke`` is its linear part (a
        Bouc-Wen specimen's ``alpha k``), ``f_h`` the hysteretic force, held over each sub-step.

        Raises:
            PlantError: A rate that is not positive or fewer than one sub-step.

        """
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'loop_rate_hz: must be positive, got {rate_hz!r}'
            raise PlantError(msg)
        if substeps < 1:
            msg = f'specimen.bouc_wen.substeps: must be >= 1, got {substeps!r}'
            raise PlantError(msg)
        a_c, b_c, c_c, _d = self.state_space()
        h = 1.0 / (rate_hz * substeps)
        phi, g_u = zero_order_hold(a_c, b_c, h)
        b_f = np.zeros(5)
        b_f[4] = -1.0 / self.me
        _phi, g_f = zero_order_hold(a_c, b_f, h)
        d_f = np.zeros(4)
        d_f[2] = -1.0 / self.me  # the acceleration row
        return HystereticPlant(substeps=substeps, phi=phi, g_u=g_u, g_f=g_f, c=c_c, d_f=d_f)

    def trial(self, index: int, *, seed: int) -> TransferSystem:
        """The plant of trial ``index`` (1: nominal; later: drawn with ``seed`` and the index).

        A draw below zero (not physical) is drawn again.

        Raises:
            PlantError: An index below 1.

        """
        if index < 1:
            msg = f'trial: must be >= 1, got {index}'
            raise PlantError(msg)
        if index == 1:
            return self
        rng = np.random.default_rng([seed, index])
        drawn: dict[str, float] = {}
        for name, std in UNCERTAINTY_STD.items():
            value = -1.0
            while value < 0:  # a truncated normal: a3 would be negative in 0.55 % of draws
                value = float(getattr(self, name) + std * rng.standard_normal())
            drawn[name] = value
        ratio = float(self.ce) / (2 * math.sqrt(self.ke * self.me))  # type: ignore[arg-type]
        drawn['ce'] = specimen_damping(
            mass_kg=self.me, stiffness_n_per_m=drawn['ke'], damping_ratio=ratio
        )
        return replace(self, **drawn)

    def drawn_parameters(self) -> dict[str, Any]:
        """The parameters a trial draws, for the run's record."""
        return {name: getattr(self, name) for name in (*UNCERTAINTY_STD, 'ce')}
