"""The actuator simulator's parameters and how they build the core (no rclpy)."""

from __future__ import annotations

import array
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from rths_actuator_sim.limits import ActuatorLimits, CommandLimits
from rths_actuator_sim.models import PHYSICAL_MODELS, PHYSICAL_PLANTS
from rths_actuator_sim.models.transfer_system import TransferSystem
from rths_actuator_sim.multi_axial import MarthsTestBed
from rths_actuator_sim.sensors import Converters, SensorNoise
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_msgs_py.files import resolve_path
from rths_msgs_py.models.coupler import read_setup
from rths_msgs_py.models.plant_files import load_plant_file, plant_file_kinds
from rths_msgs_py.models.plants import DiscretePlant, discretise, named_plant, plant_names
from rths_msgs_py.models.specimen import (
    SCHEDULE_MODES,
    SPECIMEN_MODELS,
    BoucWen,
    Specimen,
    StiffnessSchedule,
)
from rths_msgs_py.params import (
    EXPECTED_RECORDERS,
    LOOP_RATE,
    SAMPLING,
    ParameterError,
    ParameterSpec,
    ParameterValue,
    resolve,
)
from rths_msgs_py.runtime.realtime import REALTIME_PARAMETERS


class DoubleArray(tuple[float, ...]):
    """A ``double_array`` parameter's value, written as a parameters file writes it."""

    __slots__ = ()

    def __repr__(self) -> str:
        return '[' + ', '.join(repr(v) for v in self) + ']'


@dataclass(frozen=True, kw_only=True)
class DoubleArraySpec(ParameterSpec):
    """A ``double_array`` parameter (ROS 2 has no list of pairs: parallel arrays instead).

    The node declares it as ``Parameter.Type.DOUBLE_ARRAY`` (an empty default would otherwise
    be taken for a byte array). A whole number is refused: ROS 2 reads ``[10]`` as an integer
    array, which the node could not take, so the experiment file is refused before the run.
    """

    def check(self, value: Any) -> DoubleArray:  # type: ignore[override]
        """``value`` as a :class:`DoubleArray` of finite numbers, or ParameterError."""
        if not isinstance(value, (list, tuple, array.array)):
            msg = f'{self.name}: expected a list of doubles, got {value!r}'
            raise ParameterError(msg)
        out: list[float] = []
        for i, v in enumerate(value):
            if not isinstance(v, float):
                hint = f' (write {float(v)!r}: ROS 2 reads {v!r} as an integer)'
                whole = isinstance(v, int) and not isinstance(v, bool)
                msg = f'{self.name}[{i}]: expected a double{hint if whole else ""}, got {v!r}'
                raise ParameterError(msg)
            if not math.isfinite(v):
                msg = f'{self.name}[{i}]: must be finite, got {v!r}'
                raise ParameterError(msg)
            out.append(float(v))
        return DoubleArray(out)


MARTHS_PLANT = 'marths'
"""The ``plant`` of the maRTHS benchmark's test bed (:mod:`rths_actuator_sim.multi_axial`)."""


def _plant_choices() -> tuple[str, ...]:
    """The registered plants, the physical ones, ``file`` and the multi-axial ``marths``."""
    return (*plant_names(), *PHYSICAL_PLANTS, 'file', MARTHS_PLANT)


PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    EXPECTED_RECORDERS,
    SAMPLING,
    *REALTIME_PARAMETERS,
    ParameterSpec(
        name='plant',
        default='model1',
        description=(
            'A registered plant (model1, model2: Table 3; ideal: plant = 1), a physical one '
            '(vrths: the benchmark transfer system with the specimen as states), file, or '
            "marths: the maRTHS benchmark's two actuators, coupler and bay specimen "
            '(transfer_system.trial and .seed, noise.seed, marths.*).'
        ),
        read_only=True,
        choices_from=_plant_choices,
    ),
    ParameterSpec(
        name='plant_file',
        default='',
        description=(
            'YAML plant file when plant is file; plant.type one of '
            + ', '.join(kind.name for kind in plant_file_kinds())
        ),
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='marths.setup_file',
        default='',
        description=(
            'plant marths: the experimental setup (config/marths/setup.yaml: the coupler between '
            "the strokes and the pose the specimen takes); the substructure's own must match."
        ),
        read_only=True,
        path=True,
    ),
    ParameterSpec(
        name='marths.sensor_noise',
        default=True,
        description=(
            "plant marths: the benchmark's stroke sensor noise (one sequence on both channels, "
            'seeded by noise.seed for trial 1, by [noise.seed, seed, trial] for the others).'
        ),
        read_only=True,
    ),
    ParameterSpec(
        name='delay_s',
        default=0.0,
        description='Transport delay added in front of a named plant (s).',
        read_only=True,
        min_value=0.0,
        max_value=1.0,
    ),
    ParameterSpec(
        name='specimen.mass_kg',
        default=580.0,
        description='Specimen mass in kg.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='specimen.stiffness_n_per_m',
        default=1.403e6,
        description='Specimen stiffness in N/m.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='specimen.damping_n_s_per_m',
        default=0.0,
        description='Specimen viscous damping in N s/m.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='specimen.model',
        default='linear',
        description=(
            'The specimen: linear (k x + c v + m a) or bouc_wen (hysteretic, specimen.bouc_wen.*; '
            "the initial stiffness is specimen.stiffness_n_per_m, a trial's ke for vrths)."
        ),
        read_only=True,
        choices=SPECIMEN_MODELS,
    ),
    DoubleArraySpec(
        name='specimen.schedule.times_s',
        default=cast('ParameterValue', DoubleArray()),  # ParameterValue names scalars only
        description=(
            "Times (s, increasing, >= 0) of the stiffness schedule's points; empty: no change. "
            'With vrths the plant is re-discretised (exact ZOH) for each factor before the run.'
        ),
        read_only=True,
    ),
    DoubleArraySpec(
        name='specimen.schedule.factors',
        default=cast('ParameterValue', DoubleArray()),  # ParameterValue names scalars only
        description='Stiffness factors (> 0, 1 = nominal) at specimen.schedule.times_s.',
        read_only=True,
    ),
    ParameterSpec(
        name='specimen.schedule_mode',
        default='step',
        description=(
            'step: each factor holds from its time on; ramp: linear between points (1 before the '
            'first), held over segments of specimen.schedule.ramp_step_s.'
        ),
        read_only=True,
        choices=SCHEDULE_MODES,
    ),
    ParameterSpec(
        name='specimen.schedule.ramp_step_s',
        default=0.01,
        description=(
            'A ramp is constant over segments this long, each at its midpoint value '
            '(0: every loop step).'
        ),
        read_only=True,
        min_value=0.0,
        max_value=10.0,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.alpha',
        default=0.1,
        description='Bouc-Wen: post-yield stiffness ratio (1: linear).',
        read_only=True,
        min_value=0.0,
        max_value=1.0,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.A',
        default=1.0,
        description='Bouc-Wen: A (> 0); the ultimate z is (A / (beta + gamma))^(1/n).',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.beta',
        default=0.5,
        description='Bouc-Wen: beta (beta + gamma > 0, beta - gamma >= 0).',
        read_only=True,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.gamma',
        default=0.5,
        description='Bouc-Wen: gamma.',
        read_only=True,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.n',
        default=1.0,
        description='Bouc-Wen: smoothness of the yield transition (>= 1).',
        read_only=True,
        min_value=1.0,
        max_value=50.0,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.yield_displacement_m',
        default=0.005,
        description='Bouc-Wen: yield displacement x_y (m); the yield force is k x_y.',
        read_only=True,
        min_value=0.0,
    ),
    ParameterSpec(
        name='specimen.bouc_wen.substeps',
        default=4,
        description=(
            'Bouc-Wen: sub-steps per loop step (RK4 of z; with vrths also of the force coupling).'
        ),
        read_only=True,
        min_value=1,
        max_value=64,
    ),
    ParameterSpec(
        name='transfer_system.trial',
        default=1,
        description='A physical plant: 1 nominal, later trials drawn (the benchmark uncertainty).',
        read_only=True,
        min_value=1,
    ),
    ParameterSpec(
        name='transfer_system.seed',
        default=1,
        description='A physical plant: seed of the drawn trials.',
        read_only=True,
        min_value=0,
    ),
    ParameterSpec(
        name='converters.enabled',
        default=False,
        description='18-bit D/A on the command and A/D on the displacement, +-3.8 (the benchmark).',
        read_only=True,
    ),
    ParameterSpec(
        name='noise.displacement_std_m',
        default=0.0,
        description='Standard deviation of the displacement sensor noise (m).',
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='noise.force_std_n',
        default=0.0,
        description='Standard deviation of the force sensor noise (N).',
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='noise.seed',
        default=0,
        description='Seed of the sensor noise.',
        min_value=0,
        read_only=True,
    ),
    ParameterSpec(
        name='limits.stroke_m',
        default=0.254,
        description='Stroke limit, +- (m).',
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='limits.velocity_m_s',
        default=5.0,
        description='Velocity limit, +- (m/s).',
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='command_limits.enabled',
        default=True,
        description=(
            'Whether the command limits apply (false: only the actuator limits, as a benchmark '
            'that judges each design as given runs).'
        ),
        read_only=True,
    ),
    ParameterSpec(
        name='command_limits.displacement_m',
        default=0.0,
        description=(
            'Command limit, +- (m): a command beyond it trips the interlock before it is '
            'applied. 0: none of its own (rths run and the studies derive it from the test).'
        ),
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='command_limits.velocity_m_s',
        default=0.0,
        description=(
            'Command velocity limit, +- (m/s), over 10 ms: trips the interlock before the '
            'command is applied. 0: none of its own (derived from the test by rths run).'
        ),
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='command_limits.step_m',
        default=0.0,
        description=(
            'Command jump limit (m): the most a command may differ from the one before. '
            '0: none of its own (derived from the test by rths run).'
        ),
        min_value=0.0,
        read_only=True,
    ),
    ParameterSpec(
        name='command_timeout_s',
        default=1.0,
        description='Watchdog: hold position and trip when commands stop this long mid-run (s).',
        min_value=0.001,
    ),
    ParameterSpec(
        name='limits.force_n',
        default=489e3,
        description='Force capacity (N).',
        min_value=0.0,
        read_only=True,
    ),
)


def build_plant(values: Mapping[str, Any], *, base_dir: Path | None = None) -> DiscretePlant:
    """The plant the (resolved) parameter values describe, at the loop rate."""
    rate = float(values['loop_rate_hz'])
    if values['plant'] == 'file':
        raw = str(values['plant_file'])
        if not raw:
            msg = 'plant_file: required when plant is file'
            raise ValueError(msg)
        plant = load_plant_file(resolve_path(raw, base_dir), rate_hz=rate)
        if float(values['delay_s']):
            msg = 'delay_s: give the delay of a plant file inside the file'
            raise ValueError(msg)
        return plant
    if values['plant'] in PHYSICAL_PLANTS:
        if float(values['delay_s']):
            msg = 'delay_s: a physical plant has no added delay'
            raise ValueError(msg)
        return PHYSICAL_PLANTS[str(values['plant'])](
            rate_hz=rate,
            mass_kg=float(values['specimen.mass_kg']),
            stiffness_n_per_m=float(values['specimen.stiffness_n_per_m']),
            damping_n_s_per_m=float(values['specimen.damping_n_s_per_m']),
            trial=int(values['transfer_system.trial']),
            seed=int(values['transfer_system.seed']),
        )
    return discretise(
        named_plant(str(values['plant'])).model, rate_hz=rate, delay_s=float(values['delay_s'])
    )


def build_physical(values: Mapping[str, Any]) -> TransferSystem | None:
    """The continuous model of a physical plant (``None`` for the others)."""
    if values['plant'] not in PHYSICAL_MODELS:
        return None
    return PHYSICAL_MODELS[str(values['plant'])](
        mass_kg=float(values['specimen.mass_kg']),
        stiffness_n_per_m=float(values['specimen.stiffness_n_per_m']),
        damping_n_s_per_m=float(values['specimen.damping_n_s_per_m']),
        trial=int(values['transfer_system.trial']),
        seed=int(values['transfer_system.seed']),
    )


def build_specimen(values: Mapping[str, Any]) -> Specimen:
    """The specimen the (resolved) parameter values describe: schedule and hysteresis.

    Raises:
        SpecimenError: A refused schedule or hysteresis (the message names the field).

    """
    bouc_wen = None
    if values['specimen.model'] == 'bouc_wen':
        bouc_wen = BoucWen(
            alpha=float(values['specimen.bouc_wen.alpha']),
            a=float(values['specimen.bouc_wen.A']),
            beta=float(values['specimen.bouc_wen.beta']),
            gamma=float(values['specimen.bouc_wen.gamma']),
            n=float(values['specimen.bouc_wen.n']),
            yield_displacement_m=float(values['specimen.bouc_wen.yield_displacement_m']),
            substeps=int(values['specimen.bouc_wen.substeps']),
        )
    return Specimen(
        mass_kg=float(values['specimen.mass_kg']),
        stiffness_n_per_m=float(values['specimen.stiffness_n_per_m']),
        damping_n_s_per_m=float(values['specimen.damping_n_s_per_m']),
        schedule=StiffnessSchedule(
            times_s=tuple(values['specimen.schedule.times_s']),
            factors=tuple(values['specimen.schedule.factors']),
            mode=values['specimen.schedule_mode'],
            ramp_step_s=float(values['specimen.schedule.ramp_step_s']),
        ),
        bouc_wen=bouc_wen,
    )


def build_actuator(
    given: Mapping[str, Any], *, base_dir: Path | None = None
) -> ActuatorSimulator | MarthsTestBed:
    """The actuator the parameter values describe: one simulated actuator, or the test bed.

    Raises:
        ParameterError: A refused value (the message names the parameter).
        PlantError: A plant that cannot be simulated, or a refused specimen (``SpecimenError``).
        TestBedError, CouplerError: A test bed that cannot be built (``plant: marths``).

    """
    values = resolve(PARAMETERS, given)
    if values['plant'] == MARTHS_PLANT:
        return build_test_bed(values, base_dir=base_dir)
    return build_simulator(values, base_dir=base_dir)


def build_test_bed(given: Mapping[str, Any], *, base_dir: Path | None = None) -> MarthsTestBed:
    """The maRTHS benchmark's test bed the parameter values describe (``plant: marths``).

    Raises:
        ParameterError: A refused value, or the setup file not given.
        TestBedError: A trial, seed or rate the plant model refuses.
        CouplerError: A setup file that cannot be used (the field named).

    """
    values = resolve(PARAMETERS, given)
    raw = str(values['marths.setup_file'])
    if not raw:
        msg = 'marths.setup_file: required when plant is marths'
        raise ParameterError(msg)
    if float(values['delay_s']):
        msg = 'delay_s: the maRTHS plant has no added delay'
        raise ParameterError(msg)
    return MarthsTestBed(
        coupler=read_setup(resolve_path(raw, base_dir)),
        trial=int(values['transfer_system.trial']),
        seed=int(values['transfer_system.seed']),
        rate_hz=float(values['loop_rate_hz']),
        noise_seed=int(values['noise.seed']) if values['marths.sensor_noise'] else None,
    )


def build_simulator(given: Mapping[str, Any], *, base_dir: Path | None = None) -> ActuatorSimulator:
    """Build the simulator from parameter values (defaults filled in).

    Raises:
        ParameterError: A refused value (the message names the parameter), or ``plant:
            marths``, which is the test bed of two actuators (:func:`build_actuator`).
        PlantError: A plant that cannot be simulated, or a refused specimen (``SpecimenError``).

    """
    values = resolve(PARAMETERS, given)
    if values['plant'] == MARTHS_PLANT:
        msg = (
            'plant: marths is the test bed of two actuators, not one simulated actuator '
            '(a multi-axial test: substructure mode marths)'
        )
        raise ParameterError(msg)
    return ActuatorSimulator(
        plant=build_plant(values, base_dir=base_dir),
        specimen=build_specimen(values),
        physical=build_physical(values),
        limits=ActuatorLimits(
            stroke_m=float(values['limits.stroke_m']),
            force_n=float(values['limits.force_n']),
            velocity_m_s=float(values['limits.velocity_m_s']),
        ),
        command_limits=CommandLimits(
            **{
                name: float(values[f'command_limits.{name}']) or math.inf
                for name in ('displacement_m', 'velocity_m_s', 'step_m')
            }
        )
        if values['command_limits.enabled']
        else CommandLimits(),
        noise=SensorNoise(
            displacement_std_m=float(values['noise.displacement_std_m']),
            force_std_n=float(values['noise.force_std_n']),
            seed=int(values['noise.seed']),
        ),
        converters=Converters() if values['converters.enabled'] else None,
        sampling=values['sampling'],  # type: ignore[arg-type]
    )
