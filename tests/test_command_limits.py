"""The controller's limits on the command (issue 32, case 3): checked before a command is applied.

A command beyond the displacement, velocity or jump limit trips the interlock at its step and
is never applied; the limits of a test are derived from its planned motion unless the file
sets them, and the in-process run and the node graph apply the same ones.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rths_actuator_sim.limits import COMMAND_VELOCITY_WINDOW_S, CommandLimits, Trip
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.design.compensator_design import CompensatorDesign, write_design
from rths_msgs_py.models.plants import MODEL_2, PlantError, discretise
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.experiment.command_limits import FLOORS, MARGINS, planned_displacement
from rths_substructure.experiment.config import load_experiment
from rths_substructure.graph.launch import write_run_config

from helpers import CONFIG, isolated_env, run_rths

RATE = 1024.0


def simulator(limits: CommandLimits) -> ActuatorSimulator:
    return ActuatorSimulator(
        plant=discretise(MODEL_2, rate_hz=RATE),
        specimen=Specimen(mass_kg=580.0, stiffness_n_per_m=1.403e6),
        command_limits=limits,
    )


def first_trip(sim: ActuatorSimulator, commands: np.ndarray) -> tuple[int, str] | None:
    for k, c in enumerate(commands):
        m = sim.step(float(c))
        if isinstance(m, Trip):
            return k, m.reason
    return None


def test_a_command_beyond_the_displacement_limit_trips_before_it_is_applied():
    sim = simulator(CommandLimits(displacement_m=0.01))
    ramp = np.linspace(0.0, 0.02, 2001)  # 10 um a step: no jump or velocity limit
    k, reason = first_trip(sim, ramp)
    assert ramp[k] > 0.01 >= ramp[k - 1]
    assert reason.startswith(f'command {ramp[k]:.4g} m beyond the command limit +-0.01 m')
    held = sim.last.displacement
    assert sim.step(0.0) is sim.trip  # tripped: holds
    assert sim.last.displacement == held


def test_a_jump_beyond_the_step_limit_trips_and_a_smaller_one_does_not():
    sim = simulator(CommandLimits(step_m=1e-3))
    commands = np.r_[np.zeros(20), 0.9e-3 * np.ones(20), 2.0e-3 * np.ones(5)]
    k, reason = first_trip(sim, commands)
    assert k == 40  # the jump of 1.1 mm, not the one of 0.9 mm
    assert 'command jumped 0.0011 m in one step, beyond the command limit 0.001 m' in reason


def test_a_run_away_under_the_step_limit_trips_on_the_velocity_over_the_window():
    window = round(COMMAND_VELOCITY_WINDOW_S * RATE)
    sim = simulator(CommandLimits(step_m=1e-3, velocity_m_s=0.5))
    slope = 0.9e-3  # a step: under the jump limit; 0.92 m/s: over the velocity limit
    k, reason = first_trip(sim, slope * np.arange(1, 200))
    assert k == math.ceil(0.5 * window / RATE / slope) - 1  # first over the window's 0.5 m/s
    assert f'over {window} steps, beyond the command limit +-0.5 m/s' in reason


@pytest.mark.parametrize('limits', [{'displacement_m': 0.004}, {'step_m': 5e-5}])
def test_the_whole_record_run_trips_where_the_stepped_run_does(limits):
    t = np.arange(4096) / RATE
    commands = 0.005 * np.sin(2 * np.pi * 2.0 * t) * np.minimum(1.0, t)
    stepped = first_trip(simulator(CommandLimits(**limits)), commands)
    whole = simulator(CommandLimits(**limits)).run(commands, whole_record=True)
    assert stepped is not None
    assert whole.trip is not None
    assert (whole.trip.step, whole.trip.reason) == stepped
    assert whole.displacement.size == stepped[0]


def test_within_the_limits_the_whole_record_run_equals_the_one_without():
    t = np.arange(4096) / RATE
    commands = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    limited = simulator(CommandLimits(displacement_m=0.01, step_m=1e-3, velocity_m_s=0.2))
    free = simulator(CommandLimits())
    a, b = limited.run(commands, whole_record=True), free.run(commands, whole_record=True)
    assert a.trip is None
    np.testing.assert_array_equal(a.displacement, b.displacement)
    # and the next command is checked against the ones the whole-record run applied
    assert isinstance(limited.step(float(commands[-1]) + 2e-3), Trip)


@pytest.mark.parametrize('bad', [0.0, -1.0, float('nan')])
def test_a_limit_that_is_not_positive_is_refused_naming_it(bad):
    with pytest.raises(PlantError, match='command_limits.step_m: must be positive'):
        CommandLimits(step_m=bad)


def test_the_limits_of_a_structure_test_come_from_its_reference_and_reach_the_graph(tmp_path):
    experiment = load_experiment(CONFIG / 'rths_elcentro_fir.yaml')
    motion = planned_displacement(experiment.plan)
    x = motion.samples(0, motion.steps)
    derived = experiment.derived['actuator_sim']
    assert derived['command_limits.displacement_m'] == pytest.approx(
        MARGINS['displacement_m'] * np.max(np.abs(x)), rel=1e-3
    )
    # El Centro's steps (63 um at most) times the margin are under the floor: the floor holds
    assert MARGINS['step_m'] * np.max(np.abs(np.diff(x))) < FLOORS['step_m']
    assert derived['command_limits.step_m'] == FLOORS['step_m']
    assert 0.02 < derived['command_limits.displacement_m'] < 0.1  # El Centro's 14.5 mm peak
    write_run_config(experiment, tmp_path / 'run.yaml')  # what the nodes read
    as_run = load_experiment(tmp_path / 'run.yaml')
    assert as_run.derived['actuator_sim'] == {}  # set in the file now: none derived again
    assert {k: as_run.parameters['actuator_sim'][k] for k in derived} == derived
    # the paper's FIR stays well inside them
    record = experiment.run_in_process()
    assert record.trip is None
    assert np.max(np.abs(record.command)) < derived['command_limits.displacement_m'] / 2


def test_a_limit_the_file_sets_is_kept_and_not_derived(tmp_path):
    doc = yaml.safe_load((CONFIG / 'rths_elcentro_fir.yaml').read_text())
    actuator = doc.setdefault('actuator_sim', {}).setdefault('ros__parameters', {})
    actuator['command_limits'] = {'displacement_m': 0.05}
    path = CONFIG / f'_test_limits_{tmp_path.name}.yaml'  # beside its relative files
    try:
        path.write_text(yaml.safe_dump(doc))
        experiment = load_experiment(path)
    finally:
        path.unlink()
    assert 'command_limits.displacement_m' not in experiment.derived['actuator_sim']
    assert set(experiment.derived['actuator_sim']) == {
        'command_limits.velocity_m_s',
        'command_limits.step_m',
    }


def gain_design(path: Path, gain: float) -> Path:
    write_design(
        path,
        CompensatorDesign(type='file', rate_hz=RATE, num=np.array([gain]), den=np.array([1.0])),
    )
    return path


def elcentro_with(tmp_path: Path, design: Path) -> Path:
    """The main job's El Centro test (its paths absolute) with the compensator of ``design``."""
    path = tmp_path / 'elcentro.yaml'
    write_run_config(load_experiment(CONFIG / 'rths_elcentro.yaml'), path)
    doc = yaml.safe_load(path.read_text())
    doc['compensator'] = {
        'ros__parameters': {'type': 'file', 'design_file': str(design), 'gain_limit': 100.0}
    }
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_command_eight_times_the_test_trips_in_process_and_keeps_the_steps_before(tmp_path):
    experiment = load_experiment(elcentro_with(tmp_path, gain_design(tmp_path / 'g8.yaml', 8.0)))
    record = experiment.run_in_process()
    assert record.trip is not None
    assert 'beyond the command limit' in record.trip.reason
    assert record.desired.size == record.trip.step  # every step before the trip is kept
    limit = experiment.parameters['actuator_sim']['command_limits.displacement_m']
    derived = load_experiment(CONFIG / 'rths_elcentro.yaml').derived['actuator_sim']
    assert limit == derived['command_limits.displacement_m']  # the test's own, as derived
    assert np.max(np.abs(record.command)) <= limit  # the one beyond it was not applied


@pytest.mark.ros
def test_a_command_eight_times_the_test_trips_the_graphs_interlock_at_the_same_step(tmp_path):
    config = elcentro_with(tmp_path, gain_design(tmp_path / 'g8.yaml', 8.0))
    expected = load_experiment(config).run_in_process()
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert 'Traceback' not in proc.stderr
    analysis = yaml.safe_load((out / 'analysis.json').read_text())
    # the outcome may go on with a note on the run's own timing (a starved substructure)
    assert analysis['outcome'].startswith(
        f'aborted: interlock of actuator_sim at step {expected.trip.step}: {expected.trip.reason}'
    )
    assert analysis['steps_run'] == expected.trip.step  # every step before the trip recorded
    assert analysis['steps_missing'] == 0


def test_command_limits_switched_off_are_neither_derived_nor_applied(tmp_path):
    """``command_limits.enabled: false`` (the vRTHS benchmark judges designs as given)."""
    path = tmp_path / 'off.yaml'
    write_run_config(load_experiment(CONFIG / 'rths_elcentro.yaml'), path)
    doc = yaml.safe_load(path.read_text())
    doc['actuator_sim']['ros__parameters'] = {'command_limits': {'enabled': False}}
    doc['compensator'] = {
        'ros__parameters': {
            'type': 'file',
            'design_file': str(gain_design(tmp_path / 'g8.yaml', 8.0)),
            'gain_limit': 100.0,
        }
    }
    path.write_text(yaml.safe_dump(doc))
    experiment = load_experiment(path)
    assert experiment.derived['actuator_sim'] == {}
    record = experiment.run_in_process()
    assert record.trip is None or 'command limit' not in record.trip.reason
