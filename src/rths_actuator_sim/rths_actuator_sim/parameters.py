"""The actuator simulator's parameters and how they build the core (no rclpy)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rths_actuator_sim.models import PHYSICAL_PLANTS
from rths_actuator_sim.simulator import (
    ActuatorLimits,
    ActuatorSimulator,
    Converters,
    SensorNoise,
    Specimen,
)
from rths_msgs_py.files import resolve_path
from rths_msgs_py.models.plants import (
    DiscretePlant,
    discretise,
    load_plant_file,
    named_plant,
    plant_file_kinds,
    plant_names,
)
from rths_msgs_py.params import EXPECTED_RECORDERS, LOOP_RATE, SAMPLING, ParameterSpec, resolve


def _plant_choices() -> tuple[str, ...]:
    """The registered plants, the physical ones, and ``file``."""
    return (*plant_names(), *PHYSICAL_PLANTS, 'file')


PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    EXPECTED_RECORDERS,
    SAMPLING,
    ParameterSpec(
        name='plant',
        default='model1',
        description=(
            'A registered plant (model1, model2: Table 3; ideal: plant = 1), a physical one '
            '(vrths: the benchmark transfer system with the specimen as states), or file.'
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


def build_simulator(given: Mapping[str, Any], *, base_dir: Path | None = None) -> ActuatorSimulator:
    """Build the simulator from parameter values (defaults filled in).

    Raises:
        ParameterError: A refused value (the message names the parameter).
        PlantError: A plant that cannot be simulated.

    """
    values = resolve(PARAMETERS, given)
    return ActuatorSimulator(
        plant=build_plant(values, base_dir=base_dir),
        specimen=Specimen(
            mass_kg=float(values['specimen.mass_kg']),
            stiffness_n_per_m=float(values['specimen.stiffness_n_per_m']),
            damping_n_s_per_m=float(values['specimen.damping_n_s_per_m']),
        ),
        limits=ActuatorLimits(
            stroke_m=float(values['limits.stroke_m']),
            force_n=float(values['limits.force_n']),
            velocity_m_s=float(values['limits.velocity_m_s']),
        ),
        noise=SensorNoise(
            displacement_std_m=float(values['noise.displacement_std_m']),
            force_std_n=float(values['noise.force_std_n']),
            seed=int(values['noise.seed']),
        ),
        converters=Converters() if values['converters.enabled'] else None,
        sampling=values['sampling'],  # type: ignore[arg-type]
    )
