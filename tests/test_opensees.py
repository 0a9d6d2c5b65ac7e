"""Numerical substructures from OpenSees models (rths_substructure.dynamics.opensees_model)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import eigh

from rths_compensator.metrics import relative_rms_error
from rths_substructure.dynamics.frame_files import load_frame
from rths_substructure.dynamics.opensees_model import OpenSeesModelError, load_opensees_model
from rths_substructure.experiment.config import ExperimentError, load_experiment
from rths_substructure.graph.launch import write_run_config
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import CONFIG, assert_no_process_left, isolated_env, run_rths

PAPER_FRAME = CONFIG / 'opensees' / 'paper_frame.py'


def _frequencies_hz(mass, stiffness):
    return np.sqrt(np.clip(eigh(stiffness, mass, eigvals_only=True), 0, None)) / (2 * np.pi)


def test_the_paper_frame_script_is_the_frame_files_numerical_substructure():
    """OpenSees assembles the same M, C and K (up to the order of the equations): the same
    modes, the same interface mass, stiffness and damping, the same ground load."""
    model = load_opensees_model(PAPER_FRAME)
    frame = load_frame(CONFIG / 'frames' / 'paper_frame.yaml').partition().numerical
    assert model.size == frame.size == 23
    np.testing.assert_allclose(
        model.natural_frequencies_hz(), _frequencies_hz(frame.mass, frame.stiffness), rtol=1e-11
    )
    i, j = model.interface, frame.interface
    for name in ('mass', 'stiffness', 'damping'):
        ours, theirs = getattr(model, name), getattr(frame, name)
        assert ours[i, i] == pytest.approx(theirs[j, j], rel=1e-12), name
    np.testing.assert_allclose(
        np.sort(model.mass @ model.influence), np.sort(frame.mass @ frame.influence), rtol=1e-12
    )
    assert model.labels[i] == '1.1'
    assert model.test_bed.stiffness_n_per_m == 1403000.0


def _opensees_config(tmp_path: Path, *, seconds: float | None = None) -> Path:
    config = tmp_path / 'opensees.yaml'
    write_run_config(load_experiment(CONFIG / 'rths_elcentro_fir_opensees.yaml'), config)
    if seconds is not None:
        doc = yaml.safe_load(config.read_text())
        doc['substructure']['ros__parameters']['ground']['max_duration_s'] = seconds
        config.write_text(yaml.safe_dump(doc))
    return config


def _builtin_config(tmp_path: Path, *, seconds: float) -> Path:
    """rths_elcentro_fir.yaml (the frame file) on the record's first ``seconds``."""
    config = tmp_path / 'builtin.yaml'
    write_run_config(load_experiment(CONFIG / 'rths_elcentro_fir.yaml'), config)
    doc = yaml.safe_load(config.read_text())
    doc['substructure']['ros__parameters']['ground']['max_duration_s'] = seconds
    config.write_text(yaml.safe_dump(doc))
    return config


@pytest.mark.slow
def test_the_el_centro_rths_of_the_opensees_frame_is_the_frame_files(tmp_path):
    """The paper's El Centro RTHS with the FIR (its first 10 s), the frame from OpenSees
    against the frame file: the same loop to 1e-9 (1e-11 measured), the same RTHS error."""
    opensees = load_experiment(_opensees_config(tmp_path, seconds=10.0))
    builtin = load_experiment(_builtin_config(tmp_path, seconds=10.0))
    ours, theirs = opensees.run_in_process(), builtin.run_in_process()
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(theirs, name)
        np.testing.assert_allclose(
            getattr(ours, name),
            expected,
            rtol=0,
            atol=1e-9 * np.max(np.abs(expected)),
            err_msg=name,
        )
    error = relative_rms_error(ours.displacement, opensees.plan.reference.displacement)
    assert error == pytest.approx(
        relative_rms_error(theirs.displacement, builtin.plan.reference.displacement), rel=1e-9
    )
    assert 0.5 < error < 0.8  # the frame file's over these 10 s: 0.66 %


def _script(tmp_path: Path, body: str) -> Path:
    path = tmp_path / 'model.py'
    path.write_text(body)
    return path


ONE_DOF = """
def build(ops, rths):
    ops.model('basic', '-ndm', 1, '-ndf', 1)
    ops.node(1, 0.0)
    ops.node(2, 1.0, '-mass', 1000.0)
    ops.fix(1, 1)
    ops.uniaxialMaterial('Elastic', 1, 1.0e6)
    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)
"""


@pytest.mark.parametrize(
    ('body', 'match'),
    [
        (ONE_DOF + "    raise RuntimeError('no column here')\n", r'model\.py:9: RuntimeError'),
        (ONE_DOF + '    ops.node(2, 3.0)\n', r'model\.py:9: OpenSeesError'),
        (ONE_DOF, r'does not declare rths\.interface\(\.\.\.\), rths\.ground'),
        (
            ONE_DOF
            + '    rths.interface(node=7, dof=1)\n    rths.ground(direction=1)\n'
            + '    rths.test_bed(mass_kg=1.0, stiffness_n_per_m=1.0)\n',
            'rths.interface: the model has no node 7',
        ),
        (
            ONE_DOF
            + '    rths.interface(node=1, dof=1)\n    rths.ground(direction=1)\n'
            + '    rths.test_bed(mass_kg=1.0, stiffness_n_per_m=1.0)\n',
            'DOF 1 of node 1 is fixed',
        ),
        ('x = 1\n', r'defines no build\(ops, rths\) function'),
    ],
    ids=['raises', 'opensees-error', 'undeclared', 'no-node', 'fixed-dof', 'no-build'],
)
def test_a_bad_model_script_is_refused_naming_the_file_and_why(tmp_path, body, match):
    with pytest.raises(OpenSeesModelError, match=match):
        load_opensees_model(_script(tmp_path, body))


def test_a_one_dof_script_gives_its_equation_of_motion(tmp_path):
    path = _script(
        tmp_path,
        ONE_DOF
        + '    ops.rayleigh(0.5, 0.0, 0.0, 0.0)\n'
        + '    rths.interface(node=2, dof=1)\n    rths.ground(direction=1)\n'
        + '    rths.test_bed(mass_kg=10.0, stiffness_n_per_m=2.0e5)\n',
    )
    equation = load_opensees_model(path).equation()
    assert equation.mass.tolist() == [[1000.0]]
    assert equation.stiffness.tolist() == [[1.0e6]]
    assert equation.damping.tolist() == [[500.0]]
    assert equation.ground_load().tolist() == [-1010.0]  # the test bed's mass moves too
    assert equation.initial_stiffness().tolist() == [[1.2e6]]


def test_a_bad_model_file_in_an_experiment_is_refused_before_the_test_starts(tmp_path):
    config = _opensees_config(tmp_path)
    doc = yaml.safe_load(config.read_text())
    broken = _script(tmp_path, ONE_DOF + "    raise ValueError('a typo')\n")
    doc['substructure']['ros__parameters']['opensees']['model'] = str(broken)
    config.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, env=isolated_env())
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'model.py:9: ValueError: a typo' in proc.stderr
    assert not (out / 'bag').exists()


@pytest.mark.ros
def test_the_opensees_frame_through_the_graph_gives_the_in_process_numbers(tmp_path):
    config = _opensees_config(tmp_path, seconds=4.0)
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    recorded = loop_arrays(read_run(out / 'bag'))
    reference = load_experiment(config).run_in_process()
    assert recorded['desired'].size == 4096
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(reference, name)
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['signal']['opensees_model'].endswith('paper_frame.py')
    assert_no_process_left(out)


def _stepped(tmp_path: Path, model: Path, *, seconds: float, peak_g: float | None = None) -> Path:
    """The El Centro FIR test with ``model`` stepped by OpenSees (a shortened record)."""
    config = _opensees_config(tmp_path, seconds=seconds)
    doc = yaml.safe_load(config.read_text())
    sub = doc['substructure']['ros__parameters']
    sub['opensees']['model'] = str(model)
    sub['structure']['integrator'] = 'opensees'
    if peak_g is not None:
        sub['ground']['peak_g'] = peak_g
    config.write_text(yaml.safe_dump(doc))
    return config


@pytest.mark.slow
def test_opensees_stepping_the_paper_frame_gives_the_frame_files_rths_error(tmp_path):
    """OpenSees's Newmark (operator-splitting form of the measured force) against rths's CR on
    the frame file: the El Centro RTHS error within 0.05 percentage points (10 s of record)."""
    opensees = load_experiment(_stepped(tmp_path, PAPER_FRAME, seconds=10.0))
    builtin = load_experiment(_builtin_config(tmp_path, seconds=10.0))
    ours, theirs = opensees.run_in_process(), builtin.run_in_process()
    assert ours.error == ''
    ours_pct = relative_rms_error(ours.displacement, opensees.plan.reference.displacement)
    theirs_pct = relative_rms_error(theirs.displacement, builtin.plan.reference.displacement)
    assert abs(ours_pct - theirs_pct) < 0.05, (ours_pct, theirs_pct)
    assert ours_pct != theirs_pct  # another integrator: close, not the same numbers


def _perfect_loop(model_file: Path, *, peak_g: float, seconds: float) -> dict[str, np.ndarray]:
    """The model stepped by OpenSees under El Centro with a perfect transfer system."""
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_msgs_py.models.plants import IDEAL, discretise
    from rths_substructure.dynamics.ground_motion import record_motion
    from rths_substructure.dynamics.opensees_stepping import OpenSeesStepper
    from rths_substructure.dynamics.structure import REFERENCE_LIMITS

    ground = record_motion(
        CONFIG.parent / 'data' / 'ground_motions' / 'elcentro_ns.csv',
        rate_hz=1024.0,
        peak_g=peak_g,
        max_duration_s=seconds,
    )
    model = load_opensees_model(model_file)
    stepper = OpenSeesStepper(model, ground_accel=ground.acceleration, rate_hz=1024.0)
    perfect = ActuatorSimulator(
        plant=discretise(IDEAL, rate_hz=1024.0),
        specimen=model.test_bed,
        limits=REFERENCE_LIMITS,
        sampling='end_of_hold',
    )
    recorded: dict[str, list[float]] = {record.name: [] for record in model.records}
    for _ in range(stepper.steps):
        stepper.advance(perfect.step(stepper.desired()).force)
        for name, value in stepper.responses().items():  # after each completed step
            recorded[name].append(value)
    return {name: np.array(values) for name, values in recorded.items()}


@pytest.mark.slow
def test_the_fibre_column_yields_where_the_elastic_one_does_not():
    """El Centro at 0.15 g, 8 s: the Steel02 column's base shear saturates and its hysteresis
    dissipates energy; the elastic column's shear grows on and its loop stores, not spends."""
    nonlinear = PAPER_FRAME.with_name('paper_frame_nonlinear.py')
    elastic = _perfect_loop(PAPER_FRAME, peak_g=0.15, seconds=8.0)
    fibre = _perfect_loop(nonlinear, peak_g=0.15, seconds=8.0)
    assert elastic['base_shear_n'].size == fibre['drift_m'].size == 8 * 1024

    def dissipated(rec):  # the work done on the column, less what it stores at the end
        work = -np.trapezoid(rec['base_shear_n'], rec['drift_m'])
        stored = -0.5 * rec['base_shear_n'][-1] * rec['drift_m'][-1]
        return work - stored

    assert np.max(np.abs(fibre['base_shear_n'])) < 0.7 * np.max(np.abs(elastic['base_shear_n']))
    assert dissipated(fibre) > 5000.0  # J (8.4 kJ)
    assert abs(dissipated(elastic)) < 0.05 * dissipated(fibre)


FAILING = """
def build(ops, rths):
    ops.model('basic', '-ndm', 1, '-ndf', 1)
    ops.node(1, 0.0)
    ops.node(2, 1.0, '-mass', 1000.0)
    ops.node(3, 2.0)  # no mass: held by the two springs only
    ops.fix(1, 1)
    ops.uniaxialMaterial('ENT', 1, 1.0e6)  # no stiffness in tension
    ops.element('zeroLength', 1, 1, 3, '-mat', 1, '-dir', 1)
    ops.element('zeroLength', 2, 3, 2, '-mat', 1, '-dir', 1)
    rths.interface(node=2, dof=1)
    rths.ground(direction=1)
    rths.test_bed(mass_kg=580.0, stiffness_n_per_m=1403000.0)
    rths.analysis(integrator=('Newmark', 0.5, 0.25))
"""


def test_a_failed_analysis_step_stops_the_run_at_that_step_with_opensees_message(tmp_path):
    """Two no-tension springs in series hold a massless node: once they are pulled, it is held
    by nothing and OpenSees cannot solve the step; the run stops there with its message, the
    steps before it kept."""
    config = _stepped(tmp_path, _script(tmp_path, FAILING), seconds=8.0)
    record = load_experiment(config).run_in_process()
    steps = record.displacement.size
    assert 0 < steps < 8 * 1024
    assert f'OpenSees could not complete step {steps - 1}' in record.error
    assert 'model.py: analyze failed: ' in record.error
    assert np.all(np.isfinite(record.displacement))


@pytest.mark.ros
def test_the_yielding_frame_through_the_graph_records_its_hysteresis(tmp_path, saved_figures):
    """The nonlinear example (Steel02 fibre column, OpenSees stepping, the FIR), 3 s through the
    node graph: the in-process loop to 1e-9, the column's drift and base shear recorded at
    every step, and the report's hysteresis drawn from them."""
    config = tmp_path / 'nonlinear.yaml'
    write_run_config(load_experiment(CONFIG / 'rths_elcentro_fir_opensees_nonlinear.yaml'), config)
    doc = yaml.safe_load(config.read_text())
    doc['substructure']['ros__parameters']['ground']['max_duration_s'] = 3.0
    config.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, env=isolated_env(), timeout=300, figures=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = read_run(out / 'bag')
    recorded = loop_arrays(run)
    reference = load_experiment(config).run_in_process()
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(reference, name)
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    assert run.run_info['signal']['reference_from'] == 'model'  # the whole frame, by OpenSees
    records = run.records_on_grid()
    assert sorted(records) == ['base_shear_n', 'drift_m']
    assert all(np.all(np.isfinite(v)) and v.size == 3072 for v in records.values())
    assert records['drift_m'][0] == 0.0  # step 0: the model at rest
    assert np.max(np.abs(records['drift_m'])) > 1e-3
    assert 'paper: ' not in proc.stdout  # a user's model is not the paper's frame file
    (panel,) = saved_figures['substructure_hysteresis.png']
    x, y = panel.lines['base_shear_n against drift_m']
    np.testing.assert_array_equal(x, records['drift_m'])
    np.testing.assert_array_equal(y, records['base_shear_n'])
    assert_no_process_left(out)


@pytest.mark.ros
def test_a_model_whose_reference_fails_is_refused_before_the_test_starts(tmp_path):
    """The FAILING model breaks under the perfect transfer system too: its reference (the node
    simulates it before step 0) cannot be made, so the test is refused with OpenSees's reason,
    before any step is sent."""
    config = _stepped(tmp_path, _script(tmp_path, FAILING), seconds=8.0)
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    said = proc.stdout + proc.stderr
    assert 'refused its configuration: the reference simulation failed: OpenSees could not' in said
    assert 'analyze failed: ' in said
    assert not (out / 'analysis.json').exists()
    assert_no_process_left(out)


def test_the_opensees_bench_times_every_case_beside_the_built_in_frame(capsys):
    from rths_substructure.bench.opensees import CASES, bench_opensees

    costs = bench_opensees(config_dir=CONFIG, steps=64)
    assert list(costs) == [label for label, _, _ in CASES]
    assert all(0.0 < cost < 1e5 for cost in costs.values())
    printed = capsys.readouterr().out
    assert 'x the built-in frame' in printed
    assert printed.count('\n') == 1 + len(CASES)


@pytest.mark.slow
def test_the_reference_from_the_model_is_the_frame_with_its_test_bed_solved_by_opensees(tmp_path):
    """``opensees.reference: model``: the script's whole frame (the test bed modelled) stepped
    by OpenSees. It is the monolithic frame's exact response to 1e-3 of its peak, and the RTHS
    error against it is the loop reference's to 0.05 percentage points."""
    config = _opensees_config(tmp_path, seconds=10.0)
    doc = yaml.safe_load(config.read_text())
    doc['substructure']['ros__parameters']['opensees']['reference'] = 'model'
    by_model = tmp_path / 'by_model.yaml'
    by_model.write_text(yaml.safe_dump(doc))
    loop, model = load_experiment(config), load_experiment(by_model)
    assert model.plan.description['reference_from'] == 'model'
    ours = model.plan.reference
    exact = model.plan.setup.exact_reference()
    peak = np.max(np.abs(exact))
    assert np.max(np.abs(ours.displacement - exact)) < 1e-3 * peak
    assert not np.array_equal(ours.displacement, loop.plan.reference.displacement)
    run = loop.run_in_process()
    against_model = relative_rms_error(run.displacement, ours.displacement)
    against_loop = relative_rms_error(run.displacement, loop.plan.reference.displacement)
    assert abs(against_model - against_loop) < 0.05, (against_model, against_loop)
    # the specimen's force is its spring's: the test bed's stiffness times the displacement
    np.testing.assert_allclose(ours.force, 1403000.0 * ours.displacement, rtol=1e-9, atol=1e-9)


VRTHS_CASE1 = CONFIG / 'opensees' / 'vrths_case1.py'


def test_the_vrths_case_script_is_the_benchmark_case_file():
    """The vRTHS building (case 1) from OpenSees: the case file's M, K, C to 1e-15 of their
    largest entries, its experimental DOF and its specimen."""
    from rths_substructure.dynamics.frame_cases import load_frame_case

    ours = load_frame_case(VRTHS_CASE1)
    theirs = load_frame_case(CONFIG / 'vrths' / 'case_1.yaml')
    for name in ('m', 'k', 'c'):
        expected = getattr(theirs, name)
        np.testing.assert_allclose(
            getattr(ours, name),
            expected,
            rtol=0,
            atol=1e-15 * np.max(np.abs(expected)),
            err_msg=name,
        )
    assert ours.experimental_dof == theirs.experimental_dof == 0
    assert ours.specimen_mass_kg == theirs.specimen_mass_kg
    assert ours.specimen_stiffness_n_per_m == theirs.specimen_stiffness_n_per_m
    assert ours.specimen_damping_n_s_per_m == pytest.approx(
        theirs.specimen_damping_n_s_per_m, rel=1e-15
    )


def _vrths_config(
    tmp_path: Path, name: str, *, case: Path, integrator: str = 'zoh', seconds: float | None = None
) -> Path:
    """config/vrths/rths_case1_sample.yaml with another case file, integrator and length."""
    config = tmp_path / f'{name}.yaml'
    write_run_config(load_experiment(CONFIG / 'vrths' / 'rths_case1_sample.yaml'), config)
    doc = yaml.safe_load(config.read_text())
    params = doc['substructure']['ros__parameters']
    params['partitioned'].update(case_file=str(case), integrator=integrator)
    if seconds is not None:
        params.setdefault('ground', {})['max_duration_s'] = seconds
    config.write_text(yaml.safe_dump(doc))
    return config


@pytest.mark.slow
def test_opensees_stepping_the_vrths_frame_gives_the_benchmarks_rths_error(tmp_path):
    """The vRTHS sample-controller test on case 1 (8 s of El Centro x 0.4): the OpenSees case
    script under the benchmark's exact discretisation is the case file's run to 1e-12; stepped
    by OpenSees (Newmark, the held inputs as step loads) its RTHS error is within 0.05
    percentage points of the case file's, and the run is another (within 0.5 %)."""
    runs = {}
    for name, case, integrator in (
        ('case_file', CONFIG / 'vrths' / 'case_1.yaml', 'zoh'),
        ('script', VRTHS_CASE1, 'zoh'),
        ('opensees', VRTHS_CASE1, 'opensees'),
    ):
        config = _vrths_config(tmp_path, name, case=case, integrator=integrator, seconds=8.0)
        experiment = load_experiment(config)
        assert experiment.plan.description['integrator'] == integrator
        record = experiment.run_in_process()
        assert record.error == ''
        assert record.displacement.size == 8 * 4096
        runs[name] = (record, experiment.plan.reference.displacement)
    (theirs, reference) = runs['case_file']
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(theirs, name)
        np.testing.assert_allclose(
            getattr(runs['script'][0], name),
            expected,
            rtol=0,
            atol=1e-12 * np.max(np.abs(expected)),
            err_msg=name,
        )
    stepped, stepped_reference = runs['opensees']
    np.testing.assert_allclose(  # the whole structure, exact, from the script's matrices
        stepped_reference, reference, rtol=0, atol=1e-12 * np.max(np.abs(reference))
    )
    error = relative_rms_error(theirs.displacement, reference)
    assert error > 10.0  # the sample controller leaves a large error: the loop is sensitive
    assert abs(relative_rms_error(stepped.displacement, reference) - error) < 0.05
    assert 0.0 < relative_rms_error(stepped.displacement, theirs.displacement) < 0.5


def test_opensees_stepping_a_partitioned_test_is_refused_without_a_fitting_script(tmp_path):
    """``partitioned.integrator: opensees`` needs a script, its analysis, and a numerical part
    that is the whole structure without its specimen; each refusal says which."""
    with pytest.raises(ExperimentError, match=r'needs an OpenSees model as the case'):
        load_experiment(
            _vrths_config(
                tmp_path, 'yaml', case=CONFIG / 'vrths' / 'case_1.yaml', integrator='opensees'
            )
        )
    text = VRTHS_CASE1.read_text()
    for name, (old, new), match in (
        (
            'no_analysis',
            ("    rths.analysis(integrator=('Newmark', 0.5, 0.25))", ''),
            r'calls no rths\.analysis',
        ),
        (
            'whole',
            ("whole = rths.part == 'reference'", 'whole = True'),
            r"its M differs from the whole M less the specimen's by 29\.1",
        ),
    ):
        assert old in text
        script = tmp_path / f'{name}.py'
        script.write_text(text.replace(old, new))
        with pytest.raises(ExperimentError, match=match):
            load_experiment(_vrths_config(tmp_path, name, case=script, integrator='opensees'))


@pytest.mark.ros
def test_the_vrths_frame_stepped_by_opensees_through_the_graph_gives_the_in_process_numbers(
    tmp_path,
):
    """The benchmark's sample controller on case 1, the building from OpenSees and stepped by
    OpenSees, 2 s of El Centro through the node graph: no step lost, the in-process numbers."""
    config = _vrths_config(
        tmp_path, 'opensees', case=VRTHS_CASE1, integrator='opensees', seconds=2.0
    )
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env())
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = read_run(out / 'bag')
    experiment = load_experiment(config)
    assert experiment.plan.steps == 2 * 4096
    assert all(a.clean and a.received == experiment.plan.steps for a in run.audits.values())
    recorded = loop_arrays(run)
    in_process = experiment.run_in_process()
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(in_process, name)
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    floors = run.floors_on_grid()
    assert floors is not None
    numerical = floors[0]
    assert numerical.shape == (experiment.plan.steps, 3)  # OpenSees's three floor nodes
    np.testing.assert_array_equal(numerical[:, 0], recorded['desired'])
    assert_no_process_left(out)


OWN_PATTERN = (
    ONE_DOF
    + """    ops.rayleigh(0.5, 0.0, 0.0, 0.0)
    rths.interface(node=2, dof=1)
    rths.test_bed(mass_kg=580.0, stiffness_n_per_m=1403000.0)
    rths.analysis(integrator=('Newmark', 0.5, 0.25))
    if OWN:  # the record as the script's own pattern: the mass's inertial force, -m a_g
        rths.ground(direction=1, own_pattern=True)
        if rths.ground_accel is not None:
            ops.timeSeries('Path', 7, '-dt', rths.dt, '-values', *rths.ground_accel)
            ops.pattern('Plain', 7, 7)
            ops.load(2, -1000.0)
    else:
        rths.ground(direction=1)
"""
)


@pytest.mark.slow
def test_a_script_that_applies_the_ground_motion_itself_gives_the_uniform_excitations_rths(
    tmp_path,
):
    """``rths.ground(own_pattern=True)``: the script's own load pattern of the record (the
    mass's inertial force) in place of rths's uniform excitation, OpenSees stepping: the same
    loop to 1e-12, and the same matrices read without the record."""
    records = {}
    for own in (True, False):
        folder = tmp_path / str(own)
        folder.mkdir()
        script = _script(folder, f'OWN = {own}\n' + OWN_PATTERN)
        assert load_opensees_model(script).own_pattern is own
        records[own] = load_experiment(_stepped(folder, script, seconds=4.0)).run_in_process()
    assert records[True].error == records[False].error == ''
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(records[False], name)
        assert np.max(np.abs(expected)) > 0
        np.testing.assert_allclose(
            getattr(records[True], name), expected, rtol=0, atol=1e-12 * np.max(np.abs(expected))
        )


@pytest.mark.slow
def test_an_explicit_opensees_integrator_steps_the_model_once_a_step(tmp_path):
    """Central difference stepped by OpenSees, the measured force of step k closing step k as
    rths's Chen-Ricles does: on the one-DOF model the two runs agree to 3 % (1.7 % measured)
    and their RTHS errors to half a point; they are not the same run."""
    runs = {}
    for integrator in ('opensees', 'cr'):
        folder = tmp_path / integrator
        folder.mkdir()
        body = f'OWN = False\n{OWN_PATTERN}'.replace(
            "rths.analysis(integrator=('Newmark', 0.5, 0.25))",
            "rths.analysis(integrator=('CentralDifference',))",
        )
        config = _stepped(folder, _script(folder, body), seconds=4.0)
        doc = yaml.safe_load(config.read_text())
        doc['substructure']['ros__parameters']['structure']['integrator'] = integrator
        config.write_text(yaml.safe_dump(doc))
        experiment = load_experiment(config)
        record = experiment.run_in_process()
        assert record.error == ''
        runs[integrator] = (record, experiment.plan.reference.displacement)
    (explicit, explicit_ref), (cr, cr_ref) = runs['opensees'], runs['cr']
    assert explicit.displacement.size == cr.displacement.size == 4 * 1024
    assert relative_rms_error(explicit.displacement, cr.displacement) < 3.0
    assert (
        abs(
            relative_rms_error(explicit.displacement, explicit_ref)
            - relative_rms_error(cr.displacement, cr_ref)
        )
        < 0.5
    )
    assert not np.array_equal(explicit.displacement, cr.displacement)
