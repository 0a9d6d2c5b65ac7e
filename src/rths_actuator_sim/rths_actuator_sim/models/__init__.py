"""Physical plant models the simulator runs: the transfer system with its specimen as states.

:data:`PHYSICAL_PLANTS` names them for the simulator's ``plant`` parameter; each builds the
discrete plant from the specimen's parameters (a change of specimen changes the dynamics) and
the trial of the plant's uncertainty.
"""

from __future__ import annotations

from collections.abc import Callable

from rths_actuator_sim.models.transfer_system import TransferSystem
from rths_msgs_py.models.plants import DiscretePlant


def vrths_model(
    *,
    mass_kg: float,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    trial: int,
    seed: int,
) -> TransferSystem:
    """The vRTHS benchmark's transfer system with this specimen, trial ``trial`` (continuous)."""
    nominal = TransferSystem(me=mass_kg, ke=stiffness_n_per_m, ce=damping_n_s_per_m)
    return nominal.trial(trial, seed=seed)


def vrths_plant(
    *,
    rate_hz: float,
    mass_kg: float,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    trial: int,
    seed: int,
) -> DiscretePlant:
    """The vRTHS benchmark's transfer system with this specimen, trial ``trial``."""
    model = vrths_model(
        mass_kg=mass_kg,
        stiffness_n_per_m=stiffness_n_per_m,
        damping_n_s_per_m=damping_n_s_per_m,
        trial=trial,
        seed=seed,
    )
    return model.discretise(rate_hz=rate_hz)


PHYSICAL_PLANTS: dict[str, Callable[..., DiscretePlant]] = {'vrths': vrths_plant}
"""Physical plants by name (the simulator's ``plant`` parameter)."""

PHYSICAL_MODELS: dict[str, Callable[..., TransferSystem]] = {'vrths': vrths_model}
"""The continuous models of :data:`PHYSICAL_PLANTS`, for a specimen that changes during a test."""
