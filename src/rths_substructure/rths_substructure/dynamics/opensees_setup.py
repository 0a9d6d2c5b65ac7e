"""A structure-mode test whose numerical substructure is an OpenSees model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.fe_structure import static_condensation
from rths_substructure.dynamics.frame import StructuralModel
from rths_substructure.dynamics.ground_motion import GroundMotion
from rths_substructure.dynamics.integrators import EquationOfMotion
from rths_substructure.dynamics.opensees_model import OpenSeesModel
from rths_substructure.dynamics.opensees_stepping import OpenSeesStepper, opensees_reference
from rths_substructure.dynamics.structure import (
    LoopSetup,
    NumericalSubstructure,
    ReferenceResponse,
    exact_interface_response,
)


@dataclass(frozen=True, kw_only=True)
class OpenSeesSetup(LoopSetup):
    """An OpenSees model, its ground motion and rths's integrator for it.

    Attributes:
        model: The model read from its script.
        ground: The ground motion at the loop rate.
        integrator: ``cr`` or ``newmark`` (rths's integrators on the model's ``M``, ``C``,
            ``K``), or ``opensees`` (OpenSees steps the model, as its script declares).
        reference_from: ``loop`` (the loop with a perfect transfer system and the declared
            test bed) or ``model`` (the script's whole structure, its specimen modelled,
            stepped by OpenSees: :func:`opensees_reference`).

    """

    model: OpenSeesModel
    ground: GroundMotion
    integrator: str = 'cr'
    reference_from: str = 'loop'

    def reference(self, *, whole_record: bool = True) -> ReferenceResponse:
        """The reference, from the loop (:meth:`LoopSetup.reference`) or from the model."""
        if self.reference_from != 'model':
            return super().reference(whole_record=whole_record)
        displacement, force = opensees_reference(
            self.model, ground_accel=self.ground.acceleration, rate_hz=self.rate_hz
        )
        return ReferenceResponse(
            displacement=displacement,
            force=force,
            rate_hz=self.rate_hz,
            simulation='by OpenSees (the model with its specimen)',
        )

    @property
    def test_bed(self) -> Specimen:
        """The test bed the script declares."""
        return self.model.test_bed

    def equation(self) -> EquationOfMotion:
        """The model's equation of motion."""
        return self.model.equation()

    def substructure(self) -> NumericalSubstructure | OpenSeesStepper:  # type: ignore[override]
        """A fresh numerical substructure at rest (OpenSees's domain rebuilt for ``opensees``)."""
        if self.integrator == 'opensees':
            return OpenSeesStepper(
                self.model, ground_accel=self.ground.acceleration, rate_hz=self.rate_hz
            )
        return NumericalSubstructure(self)

    def exact_reference(self) -> FloatArray:
        """The interface displacement of the model with the test bed in it, solved exactly.

        Of the model as assembled at rest (its linear part); DOFs without mass (a force-based
        element's rotations) are condensed out statically first.
        """
        model, bed = self.model, self.model.test_bed
        e = np.zeros(model.size)
        e[model.interface] = 1.0
        outer = np.outer(e, e)
        mass = model.mass + bed.mass_kg * outer
        stiffness = model.stiffness + bed.stiffness_n_per_m * outer
        damping = model.damping + bed.damping_n_s_per_m * outer
        # the interface is imposed: kept whatever its mass
        transform, kept = static_condensation(mass, stiffness, keep=model.interface)
        whole = StructuralModel(
            mass=transform.T @ mass @ transform,
            stiffness=transform.T @ stiffness @ transform,
            damping=transform.T @ damping @ transform,
            influence=model.influence[kept],
            labels=tuple(model.labels[i] for i in kept),
            interface=int(np.flatnonzero(kept == model.interface)[0]),
        )
        return exact_interface_response(whole, self.ground.acceleration, rate_hz=self.rate_hz)

    def describe(self) -> dict[str, Any]:
        """The model's description for the run's record (its records when OpenSees steps it)."""
        stepped = self.integrator == 'opensees'
        return {
            'opensees_model': str(self.model.path),
            'integrator': self.integrator,
            'reference_from': self.reference_from,
            'interface': self.model.labels[self.model.interface],
            'equations': self.model.size,
            'frequencies_hz': [float(f) for f in self.model.natural_frequencies_hz()[:2]],
            'ground': self.ground.description,
            'records': [r.name for r in self.model.records] if stepped else [],
            'hysteresis': [
                [r.against, r.name] for r in self.model.records if stepped and r.against
            ],
        }
