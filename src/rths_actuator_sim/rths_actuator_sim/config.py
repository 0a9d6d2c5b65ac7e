"""The actuator simulator's parameters and how they build the core (no rclpy)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rths_actuator_sim.core import (
    BUILTIN_PLANTS,
    ActuatorSimulator,
    DiscretePlant,
    Specimen,
)
from rths_msgs_py.params import EXPECTED_RECORDERS, LOOP_RATE, ParameterSpec, resolve

PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    EXPECTED_RECORDERS,
    ParameterSpec(
        name='plant',
        default='model1',
        description='Plant model: a built-in model of the paper (Table 3).',
        read_only=True,
        choices=tuple(BUILTIN_PLANTS),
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
)


def build_simulator(given: Mapping[str, Any]) -> ActuatorSimulator:
    """Build the simulator from parameter values (defaults filled in).

    Raises:
        ParameterError: A refused value (the message names the parameter).
        PlantError: A plant that cannot be simulated.

    """
    values = resolve(PARAMETERS, given)
    plant = DiscretePlant.from_continuous(
        BUILTIN_PLANTS[str(values['plant'])], rate_hz=float(values['loop_rate_hz'])
    )
    specimen = Specimen(
        mass_kg=float(values['specimen.mass_kg']),
        stiffness_n_per_m=float(values['specimen.stiffness_n_per_m']),
        damping_n_s_per_m=float(values['specimen.damping_n_s_per_m']),
    )
    return ActuatorSimulator(plant=plant, specimen=specimen)
