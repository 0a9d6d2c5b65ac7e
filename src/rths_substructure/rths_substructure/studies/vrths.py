"""The vRTHS benchmark control problem (Silva, Gomez, Dyke et al., MSSP 2020) in process.

One trial is the benchmark's loop at its controller rate (4096 Hz): the partitioned frame's
numerical substructure (:mod:`rths_substructure.dynamics.partitioned`) gives the target, the
compensator turns it (and, for a feedback compensator, the last measurement) into the command,
the physical transfer system with its specimen
(:mod:`rths_actuator_sim.models.transfer_system`) imposes it through the D/A, and the measured
displacement (A/D) and force come back, with the benchmark's sensor noise. The force reaches the
numerical substructure one sample later, as in the benchmark.

Timing: the benchmark samples the target and the measured displacement at the same tick. rths's
simulator holds command ``k`` over one interval and measures at its end, so its measurement of
step ``k`` is the displacement at tick ``k + 1``. The trial therefore records, at tick ``k``,
the target ``y1[k]`` beside the measurement of step ``k - 1`` (zero at tick 0), and the
criteria J1-J9 compare samples of the same instant (``docs/methods.md``, The vRTHS benchmark).

Trial 1 is the nominal plant; trial ``i >= 2`` draws ``a3``, ``b1``, ``b2``, ``ke`` (``ce``
follows ``ke``) with a seed; the specimen of the reference structure is the trial's. A trial
whose actuator force reaches the capacity (8900 N) is invalid: the interlock stops it, its data
up to then are kept, and it is reported so.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from rths_actuator_sim.limits import ActuatorLimits, Trip
from rths_actuator_sim.models.transfer_system import TransferSystem
from rths_actuator_sim.sensors import Converters, SensorNoise
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.parameters import AS_GIVEN, running_compensator
from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.retuning import RetuningCompensator
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.specimen import Specimen
from rths_msgs_py.sampling import Sampling, convert_measured
from rths_substructure.analysis.vrths_criteria import (
    VrthsCriteria,
    VrthsCriteriaError,
    vrths_criteria,
)
from rths_substructure.dynamics.frame_cases import FrameCase, load_frame_case
from rths_substructure.dynamics.partitioned import (
    PartitionedSubstructure,
    ground_motion,
    reference_response,
)
from rths_substructure.studies.executor import Executor, LocalExecutor

RATE_HZ = 4096.0
"""The benchmark's controller rate."""
INTENSITY = 0.4
"""The benchmark's scale of the ground motions (``eq_intensity``)."""
RECORDS = ('elcentro', 'kobe', 'morgan_hill')
DISPLACEMENT_NOISE_M = 1.6e-5
FORCE_NOISE_N = 2.18
"""Sensor noise rms (band-limited white noise of power 6.25e-14 and 1.16e-3 at 1/4096 s)."""
FORCE_CAPACITY_N = 8900.0
"""A run whose actuator force reaches this is invalid."""
# The benchmark's own timing: the actuator measures at the end of each hold, the measured force
# reaches the numerical substructure one sample later (PartitionedLoop holds it back) and J1-J9
# take the measurement at each tick; together the tick convention, as the benchmark's Simulink
# model samples it.
SAMPLING: Sampling = 'end_of_hold'
LIMITS = ActuatorLimits(stroke_m=0.1, force_n=FORCE_CAPACITY_N, velocity_m_s=5.0)
"""The interlock: the capacity as the benchmark has it; stroke and velocity are not the
benchmark's criteria of validity (it states +-7 mm and 300 mm/s for the actuator), so they trip
only far beyond."""


class BenchmarkError(RthsError, ValueError):
    """A benchmark run that cannot be made (a bad case, record or trial); the message says why."""


@dataclass(frozen=True, kw_only=True)
class TrialSpec:
    """One trial of the benchmark.

    Attributes:
        case: The partitioning case, 1-4.
        record: ``elcentro``, ``kobe`` or ``morgan_hill``.
        trial: 1 for the nominal plant, later ones perturbed.
        seed: Seed of the perturbation and of the sensor noise.
        compensator: Label of the compensator.
        noise: Sensor noise on (the benchmark's) or off.
        intensity: Scale of the ground motion.
        duration_s: Play only the first seconds of the record (0: all of it).

    """

    case: int
    record: str = 'elcentro'
    trial: int = 1
    seed: int = 1
    compensator: str = 'sample'
    noise: bool = True
    intensity: float = INTENSITY
    duration_s: float = 0.0


@dataclass(frozen=True, kw_only=True)
class TrialResult:
    """A trial's outcome: its plant, validity, criteria and (optionally) its time histories."""

    spec: TrialSpec
    plant: dict[str, float]
    steps: int
    planned_steps: int
    peak_force_n: float
    valid: bool
    outcome: str
    criteria: VrthsCriteria | None
    series: dict[str, FloatArray] = field(default_factory=dict, repr=False)

    def row(self) -> dict[str, Any]:
        """The trial's row of ``benchmark.csv``."""
        j = self.criteria.as_json() if self.criteria else {}
        return {
            'case': self.spec.case,
            'record': self.spec.record,
            'trial': self.spec.trial,
            'compensator': self.spec.compensator,
            **{k: round(v, 6) for k, v in self.plant.items()},
            'peak_force_n': round(self.peak_force_n, 3),
            'valid': self.valid,
            'steps': self.steps,
            'outcome': self.outcome,
            **j,
        }


def case_file(case: int, config_dir: Path) -> Path:
    """The frame file of a partitioning case (``config/vrths/case_N.yaml``).

    Raises:
        BenchmarkError: No such case.

    """
    if case not in (1, 2, 3, 4):
        msg = f'--case: must be 1, 2, 3 or 4, got {case}'
        raise BenchmarkError(msg)
    return config_dir / 'vrths' / f'case_{case}.yaml'


def record_file(record: str, data_dir: Path) -> Path:
    """The unscaled ground acceleration of a record.

    Raises:
        BenchmarkError: Not one of the benchmark's records.

    """
    if record not in RECORDS:
        msg = f'--record: must be one of {", ".join(RECORDS)}, got {record!r}'
        raise BenchmarkError(msg)
    return data_dir / 'ground_motions' / 'vrths' / f'{record}_accel_unscaled.csv'


def write_trial_plants(
    out_dir: Path, *, trials: int, seed: int, rate_hz: float, sampling: Sampling
) -> list[Path]:
    """Write the transfer system of trials ``1..trials`` as model files, for a robust FIR.

    Trial 1 is the nominal plant, the later ones the benchmark's draws of its uncertainty
    (:meth:`~rths_actuator_sim.models.transfer_system.TransferSystem.trial`, as the trials of
    a campaign with ``seed`` are drawn); each is the exact ZOH model at ``rate_hz``, measured
    under ``sampling``, with the drawn parameters in the file. ``rths design --type fir
    --robust-models DIR`` designs one FIR for all of them.

    Raises:
        BenchmarkError: Fewer than one trial.

    """
    from rths_compensator.identification.model_files import write_model

    if trials < 1:
        msg = f'--trials: at least 1 plant to write, got {trials}'
        raise BenchmarkError(msg)
    paths = []
    for index in range(1, trials + 1):
        plant = TransferSystem().trial(index, seed=seed)
        model = plant.discretise(rate_hz=rate_hz).as_sampled(sampling).as_arx()
        path = out_dir / f'trial_{index:03d}.yaml'
        write_model(
            path,
            model,
            sampling=sampling,
            source=f'vRTHS transfer system, trial {index} (seed {seed})',
            drawn={k: float(v) for k, v in plant.drawn_parameters().items()},
        )
        paths.append(path)
    return paths


def _specimen_case(case: FrameCase, plant: TransferSystem) -> FrameCase:
    """The frame with the trial's specimen (its stiffness, and its damping following it)."""
    return case.with_specimen(plant.me, plant.ke, float(plant.ce))  # type: ignore[arg-type]


def _trial_simulator(spec: TrialSpec, plant: Any) -> ActuatorSimulator:
    """The trial's actuator: the drawn plant at the loop rate, its specimen, the sensors."""
    return ActuatorSimulator(
        plant=plant.discretise(rate_hz=RATE_HZ),
        specimen=Specimen(
            mass_kg=plant.me,
            stiffness_n_per_m=plant.ke,
            damping_n_s_per_m=float(cast(float, plant.ce)),
        ),
        limits=LIMITS,
        noise=SensorNoise(
            displacement_std_m=DISPLACEMENT_NOISE_M if spec.noise else 0.0,
            force_std_n=FORCE_NOISE_N if spec.noise else 0.0,
            seed=spec.seed * 1000 + spec.trial,
        ),
        converters=Converters(),
        sampling=SAMPLING,
    )


def _step_trial(
    substructure: PartitionedSubstructure,
    compensator: RetuningCompensator,
    simulator: ActuatorSimulator,
) -> tuple[tuple[FloatArray, ...], int, str]:
    """The benchmark's loop, step by step, until the record ends or the actuator trips.

    Returns the series (target, measured, force, command, floors), the steps done and the
    outcome.
    """
    steps = substructure.steps
    target, measured, force, command = (np.zeros(steps) for _ in range(4))
    floors = np.zeros((steps, 3))
    x_m = f_m = 0.0  # the measurement at this tick: that of the previous step's command
    done, outcome = steps, 'finished'
    for k in range(steps):
        y1 = substructure.target
        target[k], measured[k], force[k] = y1, x_m, f_m
        floors[k] = substructure.floors
        u = compensator.step(y1, x_m)
        command[k] = u
        m = simulator.step(u)
        if isinstance(m, Trip):
            done, outcome = k + 1, f'invalid: {m.reason} (step {m.step})'
            break
        substructure.advance(f_m)
        x_m, f_m = m.displacement, m.force
    return (target, measured, force, command, floors), done, outcome


def run_trial(
    spec: TrialSpec,
    *,
    design: CompensatorDesign,
    config_dir: Path,
    data_dir: Path,
    keep_series: bool = False,
) -> TrialResult:
    """One trial of the benchmark's loop, in this process.

    Raises:
        BenchmarkError: A bad case or record, or a design for another rate.

    """
    if abs(design.rate_hz - RATE_HZ) > 1e-9:
        msg = f'compensator: designed for {design.rate_hz:g} Hz, the benchmark runs at 4096 Hz'
        raise BenchmarkError(msg)
    plant = TransferSystem().trial(spec.trial, seed=spec.seed)
    case = _specimen_case(load_frame_case(case_file(spec.case, config_dir)), plant)
    accel = ground_motion(record_file(spec.record, data_dir), scale=spec.intensity, rate_hz=RATE_HZ)
    if spec.duration_s:
        accel = accel[: max(1, round(spec.duration_s * RATE_HZ))]
    substructure = PartitionedSubstructure(case, ground_accel=accel, rate_hz=RATE_HZ)
    reference = reference_response(case, ground_accel=accel, rate_hz=RATE_HZ)
    simulator = _trial_simulator(spec, plant)
    (target, measured, force, command, floors), done, outcome = _step_trial(
        # the node's running compensator with the graph trial's values: an adaptive FIR adapts
        substructure,
        running_compensator({'loop_rate_hz': RATE_HZ, **AS_GIVEN}, design),
        simulator,
    )
    peak = float(np.max(np.abs(force[:done]))) if done else 0.0
    valid = outcome == 'finished' and peak < FORCE_CAPACITY_N
    criteria = None
    try:
        criteria = vrths_criteria(
            target=target[:done],
            measured=measured[:done],
            reference=reference[:done],
            floors=floors[:done],
            rate_hz=RATE_HZ,
        )
    except VrthsCriteriaError as err:  # a run cut before the motion began, say
        outcome = f'{outcome}; no criteria: {err}'
    series = (
        {
            'target': target[:done],
            'measured': measured[:done],
            'reference': reference[:done],
            'floors': floors[:done],
            'force': force[:done],
            'command': command[:done],
        }
        if keep_series
        else {}
    )
    return TrialResult(
        spec=spec,
        plant=plant.drawn_parameters(),
        steps=done,
        planned_steps=substructure.steps,
        peak_force_n=peak,
        valid=valid,
        outcome=outcome,
        criteria=criteria,
        series=series,
    )


def trial_experiment(
    spec: TrialSpec, compensator: CompensatorSpec, *, config_dir: Path, data_dir: Path
) -> dict[str, Any]:
    """The experiment file (ROS 2 parameters) of one trial through the node graph.

    The substructure runs the case in partitioned mode with the trial's specimen in its
    reference; the actuator runs the benchmark's transfer system with the trial's draw, the
    sensor noise (seeded as in :func:`run_trial`) and the converters; the compensator is
    ``compensator``'s type and values. In lock-step it gives :func:`run_trial`'s numbers.
    """
    nominal = TransferSystem()
    plant = nominal.trial(spec.trial, seed=spec.seed)
    values = {
        name: str(Path(str(value)).resolve()) if name.endswith('_file') and value else value
        for name, value in compensator.values.items()
    }
    return {
        '/**': {'ros__parameters': {'loop_rate_hz': RATE_HZ, 'sampling': SAMPLING}},
        'substructure': {
            'ros__parameters': {
                'mode': 'partitioned',
                'partitioned': {
                    'case_file': str(case_file(spec.case, config_dir).resolve()),
                    'ground_file': str(record_file(spec.record, data_dir).resolve()),
                    'ground_scale': float(spec.intensity),
                    'specimen_stiffness_n_per_m': float(plant.ke),
                },
                'ground': {'max_duration_s': float(spec.duration_s)},
            }
        },
        # the benchmark judges each design as given, in process and here alike: no gain guard
        'compensator': {'ros__parameters': {'type': compensator.type, **AS_GIVEN, **values}},
        'actuator_sim': {
            'ros__parameters': {
                'plant': 'vrths',
                'transfer_system': {'trial': spec.trial, 'seed': spec.seed},
                'specimen': {
                    'mass_kg': nominal.me,
                    'stiffness_n_per_m': nominal.ke,
                    'damping_n_s_per_m': float(nominal.ce),  # type: ignore[arg-type]
                },
                'converters': {'enabled': True},
                'limits': {
                    'stroke_m': LIMITS.stroke_m,
                    'force_n': LIMITS.force_n,
                    'velocity_m_s': LIMITS.velocity_m_s,
                },
                # the benchmark's own validity (its force capacity) judges a design as given
                'command_limits': {'enabled': False},
                'noise': {
                    'displacement_std_m': DISPLACEMENT_NOISE_M if spec.noise else 0.0,
                    'force_std_n': FORCE_NOISE_N if spec.noise else 0.0,
                    'seed': spec.seed * 1000 + spec.trial,
                },
            }
        },
        'recorder': {'ros__parameters': {'storage': 'mcap'}},
    }


def run_trial_graph(
    spec: TrialSpec,
    *,
    compensator: CompensatorSpec,
    config_dir: Path,
    data_dir: Path,
    out_dir: Path,
    domain_id: int | None = None,
    keep_series: bool = False,
) -> TrialResult:
    """One trial through the node graph (lock-step, loop nodes composed in one process).

    The run's folder (``out_dir``: experiment file, bag, ``analysis.json``, logs) is kept. A
    trial whose actuator trips (the force capacity) ends aborted, with its steps up to the
    trip in the bag, and is invalid.

    Raises:
        BenchmarkError: A bad case or record, or a run that could not start.

    """
    import yaml

    from rths_substructure.analysis.run import analyze_run
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import run_experiment
    from rths_substructure.recording.recorded_run import loop_arrays, read_run

    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / 'experiment.yaml'
    doc = trial_experiment(spec, compensator, config_dir=config_dir, data_dir=data_dir)
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    result = run_experiment(
        load_experiment(path),
        out_dir / 'run',
        domain_id=domain_id,
        compose=True,
        say=lambda _: None,
    )
    try:
        run = read_run(result.bag)
    except RthsError as err:
        msg = f'trial {spec.trial} (case {spec.case}, {spec.compensator}): {err}'
        raise BenchmarkError(msg) from None
    analysis = analyze_run(run)
    (out_dir / 'run' / 'analysis.json').write_text(
        json.dumps(analysis.as_json(), indent=2), encoding='utf-8'
    )
    arrays = loop_arrays(run)
    force = convert_measured(arrays['force'], recorded=SAMPLING, wanted='tick')
    done = run.steps_run
    peak = float(np.nanmax(np.abs(force))) if done else 0.0
    outcome = run.outcome if not result.fault else f'{run.outcome}; fault: {result.fault}'
    if run.outcome.startswith('aborted'):
        outcome = f'invalid: {run.outcome.removeprefix("aborted: ")}'
    valid = run.outcome == 'finished' and not result.fault and peak < FORCE_CAPACITY_N
    if analysis.benchmark_note:
        outcome = f'{outcome}; {analysis.benchmark_note}'
    series: dict[str, FloatArray] = {}
    floors = run.floors_on_grid()
    if keep_series and floors is not None:
        series = {
            'target': arrays['desired'],
            'measured': convert_measured(arrays['displacement'], recorded=SAMPLING, wanted='tick'),
            'reference': floors[1],
            'floors': floors[0],
            'force': force,
            'command': arrays['command'],
        }
    return TrialResult(
        spec=spec,
        plant=TransferSystem().trial(spec.trial, seed=spec.seed).drawn_parameters(),
        steps=done,
        planned_steps=int(run.run_info['steps']),
        peak_force_n=peak,
        valid=valid,
        outcome=outcome,
        criteria=analysis.benchmark,
        series=series,
    )


def run_trials_graph(
    specs: Sequence[TrialSpec],
    *,
    compensators: dict[str, CompensatorSpec],
    config_dir: Path,
    data_dir: Path,
    out_dir: Path,
    domain_id: int | None = None,
    progress: Callable[[TrialResult], None] | None = None,
) -> list[TrialResult]:
    """Every trial through the node graph, one after another (each run takes the machine).

    Trial ``i``'s folder is ``out_dir/trials/<compensator>-case<c>-trial<i>``; the first trial
    keeps its time histories (for the figures).
    """
    results = []
    for i, spec in enumerate(specs):
        name = f'{_slug(spec.compensator)}-case{spec.case}-{spec.record}-trial{spec.trial}'
        results.append(
            run_trial_graph(
                spec,
                compensator=compensators[spec.compensator],
                config_dir=config_dir,
                data_dir=data_dir,
                out_dir=out_dir / 'trials' / name,
                domain_id=domain_id,
                keep_series=i == 0,
            )
        )
        if progress:
            progress(results[-1])
    return results


def _slug(label: str) -> str:
    return ''.join(c if c.isalnum() or c in '-_.' else '_' for c in label)[:80]


def _trial_job(job: tuple[TrialSpec, CompensatorDesign, Path, Path, bool]) -> TrialResult:
    spec, design, config_dir, data_dir, keep_series = job
    return run_trial(
        spec, design=design, config_dir=config_dir, data_dir=data_dir, keep_series=keep_series
    )


def run_trials(
    specs: Sequence[TrialSpec],
    *,
    designs: dict[str, CompensatorDesign],
    config_dir: Path,
    data_dir: Path,
    executor: Executor | None = None,
    progress: Callable[[TrialResult], None] | None = None,
) -> list[TrialResult]:
    """Every trial through ``executor`` (default: in this process), in the order given.

    The first trial keeps its time histories (for the figures).
    """
    jobs = [
        (s, designs[s.compensator], config_dir.resolve(), data_dir.resolve(), i == 0)
        for i, s in enumerate(specs)
    ]
    return (executor or LocalExecutor()).map(_trial_job, jobs, progress=progress)


def design_for(label: str, spec: CompensatorSpec) -> CompensatorDesign:
    """The compensator ``spec`` asks for, at the benchmark's rate.

    Raises:
        BenchmarkError: The design is refused (the reason, named).

    """
    try:
        return build_design(spec, rate_hz=RATE_HZ)
    except ValueError as err:
        msg = f'{label}: {err}'
        raise BenchmarkError(msg) from None
