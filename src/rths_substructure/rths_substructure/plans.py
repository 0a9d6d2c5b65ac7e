"""The test the substructure's parameters describe (no rclpy).

A signal to play, a frame, an OpenSees model, the vRTHS benchmark's partitioned frame, or the
maRTHS benchmark's multi-axial frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import resolve_path
from rths_msgs_py.models.coupler import Coupler, CouplerError, read_setup
from rths_msgs_py.models.specimen import specimen_damping
from rths_msgs_py.params import resolve
from rths_substructure.dynamics.fe_structure import FeModelError, FeStructure
from rths_substructure.dynamics.frame_cases import FrameCase, load_frame_case
from rths_substructure.dynamics.frame_files import load_frame
from rths_substructure.dynamics.ground_motion import GroundMotion, blwn_motion, record_motion
from rths_substructure.dynamics.integrators import INTEGRATORS, IntegrationError
from rths_substructure.dynamics.marths_frame import (
    MarthsSubstructure,
    marths_ground_motion,
    marths_structure,
)
from rths_substructure.dynamics.partitioned import (
    PartitionedLoop,
    PartitionedSubstructure,
    PartitionError,
    ground_motion,
    reference_specimen_force,
    reference_states,
)
from rths_substructure.dynamics.signals import (
    BandLimitedWhiteNoise,
    CsvSignal,
    SampleArray,
    SignalSamples,
    occupied_band,
)
from rths_substructure.dynamics.structure import (
    NumericalSubstructure,
    ReferenceResponse,
    StructureSetup,
)
from rths_substructure.parameters import PARAMETERS

if TYPE_CHECKING:
    from rths_substructure.dynamics.opensees_model import OpenSeesModel
    from rths_substructure.dynamics.opensees_setup import OpenSeesSetup
    from rths_substructure.dynamics.opensees_stepping import OpenSeesStepper


class SubstructureConfigError(RthsError, ValueError):
    """A refused substructure configuration; the message names the parameter."""


@dataclass(frozen=True, kw_only=True)
class SignalPlan:
    """The desired displacement to play and what the analysis needs to know of it.

    Attributes:
        source: The desired displacement by range of steps: held whole, or made segment by
            segment as it is read (a long band-limited white noise), so that a plan's memory
            does not grow with the test's length.
        rate_hz: The loop rate.
        band_hz: The signal's band.
        description: What the run's description and analysis say of the signal.

    """

    source: SignalSamples
    rate_hz: float
    band_hz: tuple[float, float]
    description: dict[str, Any]

    @property
    def steps(self) -> int:
        """Number of loop steps."""
        return self.source.steps

    @cached_property
    def desired(self) -> FloatArray:
        """The whole desired displacement at once (for in-process runs and studies)."""
        return self.source.samples(0, self.steps)


def plan_signal(given: Mapping[str, Any], *, base_dir: Path | None = None) -> SignalPlan:
    """Build the desired displacement from the substructure's parameter values.

    Args:
        given: Parameter values (defaults filled in for the rest).
        base_dir: Folder that relative CSV paths are taken from (default: the working folder).

    Raises:
        ParameterError: A refused value.
        SignalError: A signal that cannot be made.

    """
    values = resolve(PARAMETERS, given)
    rate = float(values['loop_rate_hz'])
    kind = values['signal.source']
    description: dict[str, Any] = {'source': kind}
    if kind == 'blwn':
        signal = BandLimitedWhiteNoise(
            bandwidth_hz=float(values['signal.bandwidth_hz']),
            peak_m=float(values['signal.peak_m']),
            duration_s=float(values['signal.duration_s']),
            seed=int(values['signal.seed']),
            taper_s=float(values['signal.taper_s']),
        )
        source: SignalSamples = signal.samples(rate)
        band = signal.band_hz()
        description |= {
            'bandwidth_hz': signal.bandwidth_hz,
            'peak_m': signal.peak_m,
            'duration_s': signal.duration_s,
            'seed': signal.seed,
        }
    else:
        raw = str(values['signal.csv_file'])
        if not raw:
            msg = 'signal.csv_file: required when signal.source is csv'
            raise SubstructureConfigError(msg)
        path = resolve_path(raw, base_dir)
        desired = CsvSignal(path=path, scale=float(values['signal.csv_scale'])).generate(rate)
        if not np.all(np.isfinite(desired)):
            msg = 'signal: the desired displacement is not finite'
            raise SubstructureConfigError(msg)
        source = SampleArray(values=desired)
        band = occupied_band(desired, rate)
        description |= {'csv_file': str(path)}
    return SignalPlan(source=source, rate_hz=rate, band_hz=band, description=description)


@dataclass(frozen=True, kw_only=True)
class StructurePlan:
    """A structure-mode test: the partitioned frame and ground motion, and its reference.

    The reference (the whole loop with a perfect transfer system) is simulated when it is
    first asked for: a file is checked, and a run launched, without it; the node that
    publishes it, and the studies that compare against it, compute it once.
    """

    setup: StructureSetup | OpenSeesSetup
    rate_hz: float
    description: dict[str, Any]

    @cached_property
    def reference(self) -> ReferenceResponse:
        """The reference response at the interface.

        Raises:
            SubstructureConfigError: The reference cannot be simulated (its integration
                failed, e.g. an OpenSees model's analysis step): the test cannot be judged.

        """
        try:
            return self.setup.reference()
        except IntegrationError as err:
            msg = f'the reference simulation failed: {err}'
            raise SubstructureConfigError(msg) from err

    @cached_property
    def band_hz(self) -> tuple[float, float]:
        """The band holding 99 % of the reference's interface displacement power."""
        return self.reference.band_hz()

    @property
    def steps(self) -> int:
        """Number of loop steps."""
        return self.setup.steps

    def substructure(self) -> NumericalSubstructure | OpenSeesStepper:
        """A fresh numerical substructure at rest."""
        return self.setup.substructure()


@dataclass(frozen=True, kw_only=True)
class PartitionedPlan:
    """A partitioned-mode test: the frame of M, K, C, its ground motion and its reference.

    Attributes:
        case: The frame with the reference's specimen.
        ground_accel: Ground acceleration per step (m/s^2, scaled).
        reference: The whole structure's displacement and specimen force at the DOF.
        reference_floors: The whole structure's displacements, ``(steps, n)``.

    """

    case: FrameCase
    ground_accel: FloatArray
    reference: ReferenceResponse
    reference_floors: FloatArray
    rate_hz: float
    band_hz: tuple[float, float]
    description: dict[str, Any]
    opensees: OpenSeesModel | None = None

    @property
    def steps(self) -> int:
        """Number of loop steps."""
        return int(self.ground_accel.size)

    def substructure(self) -> PartitionedLoop:
        """A fresh numerical substructure at rest, as the node graph steps it.

        The benchmark's exact discretisation, or OpenSees stepping :attr:`opensees` (its
        domain rebuilt).
        """
        if self.opensees is not None:
            from rths_substructure.dynamics.opensees_stepping import OpenSeesStepper

            stepper = OpenSeesStepper(
                self.opensees, ground_accel=self.ground_accel, rate_hz=self.rate_hz, held=True
            )
            return PartitionedLoop(stepper)
        return PartitionedLoop(
            PartitionedSubstructure(self.case, ground_accel=self.ground_accel, rate_hz=self.rate_hz)
        )


@dataclass(frozen=True, kw_only=True)
class MarthsPlan:
    """A maRTHS-mode test: the benchmark's frame, its setup and ground motion.

    Attributes:
        structure: The reference structure (the numerical substructure is it less the bay).
        coupler: The experimental setup between the interface pose and the strokes.
        ground_accel: Ground acceleration per step (m/s^2, scaled).

    """

    structure: FeStructure
    coupler: Coupler
    ground_accel: FloatArray
    rate_hz: float
    band_hz: tuple[float, float]
    description: dict[str, Any]

    @property
    def steps(self) -> int:
        """Number of loop steps."""
        return int(self.ground_accel.size)

    def substructure(self) -> MarthsSubstructure:
        """A fresh numerical substructure at rest, with the reference beside it."""
        return MarthsSubstructure(
            reference=self.structure,
            coupler=self.coupler,
            ground_accel=self.ground_accel,
            rate_hz=self.rate_hz,
        )


TestPlan = SignalPlan | StructurePlan | PartitionedPlan | MarthsPlan


def plan_ground_motion(values: Mapping[str, Any], *, base_dir: Path | None = None) -> GroundMotion:
    """The ground motion the (resolved) parameter values describe, at the loop rate."""
    rate = float(values['loop_rate_hz'])
    peak = float(values['ground.peak_g'])
    if values['ground.source'] == 'blwn':
        return blwn_motion(
            rate_hz=rate,
            peak_g=peak,
            bandwidth_hz=float(values['ground.bandwidth_hz']),
            duration_s=float(values['ground.duration_s']),
            seed=int(values['ground.seed']),
            taper_s=float(values['ground.taper_s']),
        )
    raw = str(values['ground.file'])
    if not raw:
        msg = 'ground.file: required when ground.source is file'
        raise SubstructureConfigError(msg)
    step = float(values['ground.time_step_s'])
    return record_motion(
        resolve_path(raw, base_dir),
        rate_hz=rate,
        peak_g=peak,
        time_step_s=step or None,
        max_duration_s=float(values['ground.max_duration_s']) or None,
    )


def plan_structure(given: Mapping[str, Any], *, base_dir: Path | None = None) -> StructurePlan:
    """Build a structure-mode test (frame, ground motion, reference) from parameter values.

    Raises:
        ParameterError, FrameError, GroundMotionError: A refused value, named.

    """
    values = resolve(PARAMETERS, given)
    raw = str(values['structure.frame_file'])
    if not raw:
        msg = 'structure.frame_file: required in structure mode'
        raise SubstructureConfigError(msg)
    if values['structure.integrator'] not in INTEGRATORS:
        msg = (
            f'structure.integrator: {values["structure.integrator"]} steps OpenSees models '
            f'(mode opensees); a frame file takes {" or ".join(INTEGRATORS)}'
        )
        raise SubstructureConfigError(msg)
    frame = load_frame(resolve_path(raw, base_dir)).partition()
    ground = plan_ground_motion(values, base_dir=base_dir)
    setup = StructureSetup(
        frame=frame, ground=ground, integrator=str(values['structure.integrator'])
    )
    return StructurePlan(
        setup=setup,
        rate_hz=setup.rate_hz,
        description={'source': 'structure', **setup.describe()},
    )


def plan_opensees(given: Mapping[str, Any], *, base_dir: Path | None = None) -> StructurePlan:
    """Build an OpenSees-mode test (the model script's substructure, ground motion, reference).

    Raises:
        ParameterError, OpenSeesModelError, GroundMotionError: A refused value, named.

    """
    from rths_substructure.dynamics.opensees_model import load_opensees_model
    from rths_substructure.dynamics.opensees_setup import OpenSeesSetup

    values = resolve(PARAMETERS, given)
    raw = str(values['opensees.model'])
    if not raw:
        msg = 'opensees.model: required in opensees mode'
        raise SubstructureConfigError(msg)
    model = load_opensees_model(resolve_path(raw, base_dir))
    if values['structure.integrator'] == 'opensees' and model.stepping is None:
        msg = (
            f'structure.integrator: opensees needs the model to say how OpenSees steps it: '
            f'{model.path} calls no rths.analysis(integrator=...)'
        )
        raise SubstructureConfigError(msg)
    ground = plan_ground_motion(values, base_dir=base_dir)
    setup = OpenSeesSetup(
        model=model,
        ground=ground,
        integrator=str(values['structure.integrator']),
        reference_from=str(values['opensees.reference']),
    )
    return StructurePlan(
        setup=setup,
        rate_hz=setup.rate_hz,
        description={'source': 'structure', **setup.describe()},
    )


def plan_partitioned(given: Mapping[str, Any], *, base_dir: Path | None = None) -> PartitionedPlan:
    """Build a partitioned-mode test (frame of M, K, C, ground motion, reference).

    Raises:
        ParameterError, PartitionError: A refused value, named.

    """
    values = resolve(PARAMETERS, given)
    if values['sampling'] != 'end_of_hold':
        # PartitionedLoop holds the measured force back one sample and J1-J9 read the
        # measurement at each tick: the benchmark's timing, built on end-of-hold measurements
        msg = (
            "sampling: partitioned mode runs the vRTHS benchmark's own timing, which needs "
            f'end_of_hold (set it under /**), got {values["sampling"]!r}'
        )
        raise SubstructureConfigError(msg)
    files = {}
    for name in ('partitioned.case_file', 'partitioned.ground_file'):
        raw = str(values[name])
        if not raw:
            msg = f'{name}: required in partitioned mode'
            raise SubstructureConfigError(msg)
        files[name] = resolve_path(raw, base_dir)
    rate = float(values['loop_rate_hz'])
    case = load_frame_case(files['partitioned.case_file'])
    stepped = (
        _partitioned_opensees(files['partitioned.case_file'], case)
        if values['partitioned.integrator'] == 'opensees'
        else None
    )
    stiffness = float(values['partitioned.specimen_stiffness_n_per_m'])
    if stiffness:
        ratio = case.specimen_damping_n_s_per_m / (
            2 * np.sqrt(case.specimen_stiffness_n_per_m * case.specimen_mass_kg)
        )
        case = case.with_specimen(
            case.specimen_mass_kg,
            stiffness,
            specimen_damping(
                mass_kg=case.specimen_mass_kg, stiffness_n_per_m=stiffness, damping_ratio=ratio
            ),
        )
    scale = float(values['partitioned.ground_scale'])
    accel = ground_motion(files['partitioned.ground_file'], scale=scale, rate_hz=rate)
    duration = float(values['ground.max_duration_s'])
    if duration:
        accel = accel[: max(1, round(duration * rate))]
    states = reference_states(case, ground_accel=accel, rate_hz=rate)
    interface = states[:, case.experimental_dof]
    reference = ReferenceResponse(
        displacement=interface,
        force=reference_specimen_force(case, states, ground_accel=accel),
        rate_hz=rate,
    )
    return PartitionedPlan(
        case=case,
        ground_accel=accel,
        reference=reference,
        reference_floors=states[:, : case.size],
        rate_hz=rate,
        band_hz=reference.band_hz(),
        opensees=stepped,
        description={
            'source': 'partitioned',
            'case_file': str(files['partitioned.case_file']),
            'ground_file': str(files['partitioned.ground_file']),
            'ground_scale': scale,
            'duration_s': accel.size / rate,
            'experimental_dof': case.experimental_dof,
            'floors': case.size,
            'integrator': str(values['partitioned.integrator']),
            'specimen': {
                'mass_kg': case.specimen_mass_kg,
                'stiffness_n_per_m': case.specimen_stiffness_n_per_m,
                'damping_n_s_per_m': case.specimen_damping_n_s_per_m,
            },
        },
    )


PARTITION_TOLERANCE = 1e-9
"""Relative difference allowed between a script's numerical part and the case's ``MN, KN, CN``."""


def _partitioned_opensees(path: Path, case: FrameCase) -> OpenSeesModel:
    """The case script's numerical part, for OpenSees to step (``partitioned.integrator``).

    The script builds it when ``rths.part == 'numerical'``: the whole structure without its
    specimen, which must be the case's ``(MN, KN, CN)``.

    Raises:
        SubstructureConfigError: Not a script, no declared analysis, or a numerical part that
            is not the whole structure without its specimen (the matrix and the difference).

    """
    from rths_substructure.dynamics.opensees_model import load_opensees_model

    if path.suffix != '.py':
        msg = (
            'partitioned.integrator: opensees needs an OpenSees model as the case file (a .py '
            f'script), got {path}'
        )
        raise SubstructureConfigError(msg)
    model = load_opensees_model(path, part='numerical')
    if model.stepping is None:
        msg = (
            f'partitioned.integrator: opensees needs the model to say how OpenSees steps it: '
            f'{path} calls no rths.analysis(integrator=...)'
        )
        raise SubstructureConfigError(msg)
    for name, ours, theirs in zip(
        ('M', 'K', 'C'),
        (model.mass, model.stiffness, model.damping),
        case.numerical(),
        strict=True,
    ):
        scale = float(np.max(np.abs(theirs)))
        gap = float(np.max(np.abs(ours - theirs))) if ours.shape == theirs.shape else math.inf
        if gap > PARTITION_TOLERANCE * scale:
            msg = (
                f"partitioned.integrator: {path}: with rths.part == 'numerical' the script must "
                f'build the whole structure without its specimen; its {name} differs from the '
                f"whole {name} less the specimen's by {gap:.3g} (of {scale:.3g})"
            )
            raise SubstructureConfigError(msg)
    return model


def plan_marths(given: Mapping[str, Any], *, base_dir: Path | None = None) -> MarthsPlan:
    """Build a maRTHS-mode test (the frame, the coupler, the ground motion).

    Raises:
        SubstructureConfigError: A missing file or a field that cannot be used (named).

    """
    values = resolve(PARAMETERS, given)
    files = {}
    for name in ('marths.structure_file', 'marths.setup_file', 'marths.ground_file'):
        raw = str(values[name])
        if not raw:
            msg = f'{name}: required in marths mode'
            raise SubstructureConfigError(msg)
        files[name] = resolve_path(raw, base_dir)
    rate = float(values['loop_rate_hz'])
    scale = float(values['marths.ground_scale'])
    if scale <= 0:
        msg = f'marths.ground_scale: must be positive, got {scale!r}'
        raise SubstructureConfigError(msg)
    try:
        structure = marths_structure(files['marths.structure_file'])
        coupler = read_setup(files['marths.setup_file'])
        accel = marths_ground_motion(
            files['marths.ground_file'],
            scale=scale,
            rate_hz=rate,
            duration_s=float(values['ground.max_duration_s']),
        )
    except (FeModelError, CouplerError, PartitionError) as err:
        raise SubstructureConfigError(str(err)) from None
    return MarthsPlan(
        structure=structure,
        coupler=coupler,
        ground_accel=accel,
        rate_hz=rate,
        band_hz=occupied_band(accel, rate),
        description={
            'source': 'marths',
            'structure_file': str(files['marths.structure_file']),
            'setup_file': str(files['marths.setup_file']),
            'ground_file': str(files['marths.ground_file']),
            'ground_scale': scale,
            'duration_s': accel.size / rate,
        },
    )


def plan_test(given: Mapping[str, Any], *, base_dir: Path | None = None) -> TestPlan:
    """The test the substructure's parameters describe, by ``mode``."""
    values = resolve(PARAMETERS, given)
    if values['mode'] == 'structure':
        return plan_structure(values, base_dir=base_dir)
    if values['mode'] == 'opensees':
        return plan_opensees(values, base_dir=base_dir)
    if values['mode'] == 'partitioned':
        return plan_partitioned(values, base_dir=base_dir)
    if values['mode'] == 'marths':
        return plan_marths(values, base_dir=base_dir)
    return plan_signal(values, base_dir=base_dir)
