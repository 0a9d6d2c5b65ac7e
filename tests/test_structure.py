"""The RTHS core: frame model, integrators, ground motions, partition and reference (no ROS)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from rths_compensator.metrics import relative_rms_error
from rths_compensator.runtime.compensator import Compensator
from rths_substructure.analysis.run import tracking_metrics
from rths_substructure.dynamics.frame import (
    FrameError,
    StructuralModel,
    modal_damping_ratios,
    natural_frequencies,
)
from rths_substructure.dynamics.frame_files import frame_from_mapping, load_frame
from rths_substructure.dynamics.ground_motion import (
    G,
    GroundMotionError,
    read_record,
    record_motion,
)
from rths_substructure.dynamics.integrators import (
    ChenRicles,
    EquationOfMotion,
    NewmarkOperatorSplitting,
)
from rths_substructure.dynamics.structure import exact_interface_response
from rths_substructure.experiment.config import ExperimentError, load_experiment
from rths_substructure.experiment.in_process import run_structure
from rths_substructure.studies.executor import LocalExecutor

from helpers import CONFIG, ROOT

RATE = 1024.0
FRAME_FILE = CONFIG / 'frames' / 'paper_frame.yaml'
ELCENTRO = ROOT / 'data' / 'ground_motions' / 'elcentro_ns.csv'
AT2 = ROOT / 'data' / 'ground_motions' / 'RSN6_IMPVALL_I-ELC180.AT2'
E_STEEL = 29000.0 * 6.894757293168e6
W12X19_I = 130.0 * 0.0254**4


@pytest.fixture(scope='module')
def paper_frame():
    return load_frame(FRAME_FILE).partition()


# -- the frame ----------------------------------------------------------------------------------
def test_frame_first_mode_is_0480_hz_and_rayleigh_gives_5_percent_in_modes_1_and_2(paper_frame):
    for model in (paper_frame.whole, paper_frame.reference):
        ratios = modal_damping_ratios(model)
        np.testing.assert_allclose(ratios[:2], 0.05, rtol=1e-6)
        assert ratios[2] > 0.05  # Rayleigh: over-damped above mode 2
    f = natural_frequencies(paper_frame.whole.mass, paper_frame.whole.stiffness)
    assert f[0] == pytest.approx(0.480, rel=5e-3)
    # documented in the README against the paper's 5.64 Hz: the second mode of this model
    assert f[1] == pytest.approx(58.3, rel=1e-2)


def test_slab_mass_agrees_with_the_frames_hand_lateral_stiffness(paper_frame):
    # Lateral stiffness of the bare frame by a static solve, against the slab mass that puts
    # the first mode at 0.480 Hz: m = k / (2 pi f)^2 within the columns' and beam's own mass.
    whole = paper_frame.whole
    i = whole.interface
    k = whole.stiffness
    rest = [j for j in range(whole.size) if j != i]
    k_lat = k[i, i] - k[i, rest] @ np.linalg.solve(k[np.ix_(rest, rest)], k[rest, i])
    slab = paper_frame.summary()['slab_mass_kg']
    assert slab == pytest.approx(k_lat / (2 * np.pi * 0.480) ** 2, rel=2e-3)
    # what the left column adds, fixed at the base and pinned at the top: 3 EI / L^3 (within
    # the axial flexibility the numerical substructure leaves out at the interface)
    col_only = k_lat - _right_column_and_beam_stiffness(paper_frame)
    assert col_only == pytest.approx(3 * E_STEEL * W12X19_I / 3.048**3, rel=3e-3)


def _right_column_and_beam_stiffness(paper_frame) -> float:
    num = paper_frame.numerical  # the frame without the left column
    i = num.interface
    k = num.stiffness
    rest = [j for j in range(num.size) if j != i]
    return float(k[i, i] - k[i, rest] @ np.linalg.solve(k[np.ix_(rest, rest)], k[rest, i]))


def test_a_cantilever_column_matches_euler_bernoulli():
    doc = {
        'units': 'si',
        'elastic_modulus': 2e11,
        'nodes': {'base': [0, 0], 'top': [0, 3.0], 'far': [1.0, 3.0]},
        'sections': {'s': {'area': 1e-2, 'inertia': 1e-5, 'mass_per_length': 50.0}},
        'members': {
            'column': {'start': 'base', 'end': 'top', 'section': 's', 'elements': 8},
            'stub': {'start': 'top', 'end': 'far', 'section': 's', 'releases': ['start']},
        },
        'supports': {'base': 'fixed', 'far': 'fixed'},
        'slab': {'member': 'stub', 'first_frequency_hz': 1.0},
        'damping': {'ratio': 0.05, 'modes': [1, 2]},
        'rths': {
            'experimental_member': 'column',
            'interface_node': 'top',
            'test_bed': {'mass_kg': 1.0, 'stiffness_n_per_m': 1.0},
        },
    }
    frame = frame_from_mapping(doc)
    m, k, _, _ = frame.assemble(0.0, without='stub')
    f1 = natural_frequencies(m, k)[0]
    exact = 1.875104**2 * np.sqrt(2e11 * 1e-5 / (50.0 * 3.0**4)) / (2 * np.pi)
    assert f1 == pytest.approx(exact, rel=1e-4)


@pytest.mark.parametrize(
    ('edit', 'field'),
    [
        (lambda d: d['members']['beam'].update(section='W14x99'), 'frame.members.beam.section'),
        (lambda d: d['members']['beam'].update(elements=0), 'frame.members.beam.elements'),
        (lambda d: d['sections']['W12x19'].update(inertia=-1.0), 'frame.sections.W12x19.inertia'),
        (lambda d: d['slab'].update(first_frequency_hz=100.0), 'slab.first_frequency_hz'),
        (lambda d: d['rths'].update(interface_node='roof'), 'frame.rths.interface_node'),
        (lambda d: d.update(units='furlongs'), 'frame.units'),
    ],
)
def test_a_bad_frame_file_names_the_field(tmp_path, edit, field):
    doc = yaml.safe_load(FRAME_FILE.read_text())
    edit(doc['frame'])
    path = tmp_path / 'frame.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(FrameError, match=field.replace('.', r'\.')):
        load_frame(path).partition()


# -- integrators against the exact damped SDOF -------------------------------------------------
W, ZETA, A0 = 2 * np.pi * 2.0, 0.05, 0.5


def _sdof(measured_spring: bool) -> EquationOfMotion:
    return EquationOfMotion(
        mass=np.array([[1.0]]),
        damping=np.array([[2 * ZETA * W]]),
        stiffness=np.array([[0.0 if measured_spring else W**2]]),
        influence=np.array([1.0]),
        interface=0,
        interface_stiffness=W**2 if measured_spring else 0.0,
    )


def _integrate(cls, eq: EquationOfMotion, ground: np.ndarray, *, spring: float, rate=RATE):
    """Each step's completed displacement; the spring (if measured) acts on the imposed one."""
    integ = cls(eq, dt=1 / rate)
    out = np.empty(ground.size)
    for k, ag in enumerate(ground):
        imposed = integ.interface_displacement()
        integ.complete(ground_acc=ag, restoring=spring * imposed)
        out[k] = integ.completed[0]
    return out


SDOF = StructuralModel(
    mass=np.array([[1.0]]),
    stiffness=np.array([[W**2]]),
    damping=np.array([[2 * ZETA * W]]),
    influence=np.array([1.0]),
    labels=('x',),
    interface=0,
)


def test_the_exact_solution_is_the_closed_form_damped_sdof_step_response():
    t = np.arange(4 * 1024) / RATE
    wd = W * np.sqrt(1 - ZETA**2)
    closed = -(A0 / W**2) * (
        1 - np.exp(-ZETA * W * t) * (np.cos(wd * t) + ZETA / np.sqrt(1 - ZETA**2) * np.sin(wd * t))
    )
    numeric = exact_interface_response(SDOF, np.full(t.size, A0), rate_hz=RATE)
    np.testing.assert_allclose(numeric, closed, atol=1e-12 * A0 / W**2)


@pytest.mark.parametrize('cls', [ChenRicles, NewmarkOperatorSplitting])
def test_integrators_are_second_order_against_the_exact_damped_sdof(cls):
    errors = []
    for rate in (256.0, 512.0, 1024.0):
        t = np.arange(int(4 * rate)) / rate
        ground = A0 * np.sin(2 * np.pi * 1.3 * t) ** 2
        exact = exact_interface_response(SDOF, ground, rate_hz=rate)
        numeric = _integrate(cls, _sdof(False), ground, spring=0.0, rate=rate)
        errors.append(np.max(np.abs(numeric - exact)) / np.max(np.abs(exact)))
    assert errors[-1] < 2e-4  # at the loop rate
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.05)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.05)
    # the same SDOF with its spring measured (the RTHS partition) gives the same numbers
    t = np.arange(4096) / RATE
    ground = A0 * np.sin(2 * np.pi * 1.3 * t) ** 2
    np.testing.assert_allclose(
        _integrate(cls, _sdof(True), ground, spring=W**2),
        _integrate(cls, _sdof(False), ground, spring=0.0),
        rtol=1e-9,
        atol=1e-15,
    )


# -- ground motions --------------------------------------------------------------------------
def test_el_centro_is_read_scaled_and_resampled():
    t, acc = read_record(ELCENTRO)
    assert acc.size == 1560
    assert t[1] == pytest.approx(0.02)
    assert acc.min() == pytest.approx(-0.31882)
    assert t[np.argmin(acc)] == pytest.approx(2.04)
    motion = record_motion(ELCENTRO, rate_hz=RATE, peak_g=0.033)
    assert motion.steps == round(31.18 * RATE) + 1
    assert motion.peak_g == pytest.approx(0.033, rel=1e-12)  # the motion as played
    scale = motion.description['scale']
    assert scale * 0.31882 == pytest.approx(0.033, rel=1e-3)  # the record's peak is off-grid
    # resampled linearly: the samples on the record's grid (every 0.5 s) are the record's
    np.testing.assert_allclose(
        motion.acceleration[::512][:10], acc[::25][:10] * scale * G, rtol=1e-12
    )


def test_the_peer_at2_record_is_read():
    t, acc = read_record(AT2)
    assert acc.size == 5372
    assert t[1] == pytest.approx(0.01)
    assert np.max(np.abs(acc)) == pytest.approx(0.2808, abs=5e-4)
    assert t[np.argmax(np.abs(acc))] == pytest.approx(2.18, abs=0.011)


@pytest.mark.parametrize(
    ('name', 'text', 'message'),
    [
        ('empty.csv', '', 'empty.csv:1: needs at least 2 samples'),
        ('words.csv', 'time_s,accel_g\n0.0,0.1\n0.02,abc\n', 'words.csv:3: not a number'),
        ('step.csv', 'time_s,accel_g\n0,0\n0.02,0.1\n0.05,0.2\n', 'step.csv:4: time step'),
        ('short.AT2', 'a\nb\nc\nNPTS= 3, DT= .01 SEC\n0.1 0.2\n', 'short.AT2:5: 2 values'),
        ('bad.AT2', 'a\nb\nc\nNPTS= 2, DT= .01 SEC\n0.1 x\n', 'bad.AT2:5: not a number'),
        ('nodt.AT2', 'a\nb\nc\nno step here\n0.1 0.2\n', 'nodt.AT2:4: expected "NPTS='),
    ],
)
def test_a_bad_ground_motion_file_is_refused_with_its_line(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(GroundMotionError, match=message.replace('.', r'\.')):
        record_motion(path, rate_hz=RATE, peak_g=0.033)


def test_a_record_with_another_time_step_than_declared_is_refused(tmp_path):
    with pytest.raises(GroundMotionError, match=r'elcentro_ns\.csv:3: time step'):
        record_motion(ELCENTRO, rate_hz=RATE, peak_g=0.033, time_step_s=0.01)


# -- RTHS in process ---------------------------------------------------------------------------
def _absolute(doc: dict) -> None:
    sub = doc['substructure']['ros__parameters']
    sub['structure']['frame_file'] = str(CONFIG / sub['structure']['frame_file'])
    if sub['ground'].get('file'):
        sub['ground']['file'] = str((CONFIG / sub['ground']['file']).resolve())
    comp = doc['compensator']['ros__parameters']
    if comp.get('model_file'):
        comp['model_file'] = str(CONFIG / comp['model_file'])


@pytest.fixture
def experiment_file(tmp_path):
    """A copy of a config file (paths made absolute) with some sections' values replaced."""
    count = iter(range(100))

    def make(base: str, **substitutions: dict) -> Path:
        doc = yaml.safe_load((CONFIG / base).read_text())
        _absolute(doc)
        for node, params in substitutions.items():
            target = doc[node]['ros__parameters']
            for key, value in params.items():
                if isinstance(value, dict):
                    target.setdefault(key, {}).update(value)
                else:
                    target[key] = value
        path = tmp_path / f'experiment{next(count)}.yaml'
        path.write_text(yaml.safe_dump(doc))
        return path

    return make


@pytest.mark.parametrize('integrator', ['cr', 'newmark'])
def test_the_reference_as_one_linear_recurrence_is_the_stepped_loop_to_round_off(integrator):
    setup = dataclasses.replace(
        load_experiment(CONFIG / 'rths_elcentro.yaml').plan.setup, integrator=integrator
    )
    stepped = setup.reference(whole_record=False)
    whole = setup.reference()
    assert stepped.simulation == 'stepped (asked)'
    assert whole.simulation == 'whole record (a linear loop)'
    for ours, theirs in ((whole.displacement, stepped.displacement), (whole.force, stepped.force)):
        assert np.max(np.abs(ours - theirs)) <= 1e-12 * np.max(np.abs(theirs))
    # the record is not trivial: the frame moves 14.5 mm at the interface
    assert np.max(np.abs(stepped.displacement)) == pytest.approx(0.0145, rel=0.05)


@pytest.mark.parametrize('where', [100, 2999])
def test_the_reference_stops_at_the_step_the_stepped_loop_stops_at(where):
    """A ground acceleration that is not finite stops either way at its own step (the last one
    included)."""
    from rths_substructure.dynamics.integrators import IntegrationError

    setup = load_experiment(CONFIG / 'rths_elcentro.yaml').plan.setup
    ground = setup.ground.acceleration[:3000].copy()
    ground[where] = np.nan
    broken = dataclasses.replace(
        setup, ground=dataclasses.replace(setup.ground, acceleration=ground)
    )
    for whole_record in (False, True):
        with pytest.raises(IntegrationError, match=f'non-finite at step {where}$'):
            broken.reference(whole_record=whole_record)
    single = dataclasses.replace(
        setup, ground=dataclasses.replace(setup.ground, acceleration=ground[:1])
    )
    assert single.reference().simulation == 'stepped (a record of fewer than two steps)'


def test_the_perfect_transfer_system_follows_beyond_the_actuators_velocity_limit():
    setup = load_experiment(CONFIG / 'rths_elcentro.yaml').plan.setup
    strong = dataclasses.replace(
        setup,
        ground=dataclasses.replace(setup.ground, acceleration=100 * setup.ground.acceleration),
    )
    stepped, whole = strong.reference(whole_record=False), strong.reference()
    assert np.max(np.abs(np.diff(stepped.displacement))) * 1024.0 > 5.0  # beyond 5 m/s
    assert np.max(np.abs(whole.displacement - stepped.displacement)) <= 1e-12 * np.max(
        np.abs(stepped.displacement)
    )


def test_the_reference_of_a_hysteretic_test_bed_is_stepped_and_says_so():
    from rths_msgs_py.models.specimen import BoucWen

    setup = load_experiment(CONFIG / 'rths_elcentro.yaml').plan.setup
    bed = dataclasses.replace(setup.test_bed, bouc_wen=BoucWen())
    frame = dataclasses.replace(
        setup.frame, frame=dataclasses.replace(setup.frame.frame, test_bed=bed)
    )
    short = dataclasses.replace(setup.ground, acceleration=setup.ground.acceleration[:2048])
    reference = dataclasses.replace(setup, frame=frame, ground=short).reference()
    assert reference.simulation == 'stepped (a hysteretic (Bouc-Wen) specimen)'
    assert reference.displacement.size == 2048


@pytest.mark.slow
def test_with_an_ideal_actuator_rths_equals_the_reference(experiment_file):
    """Plant 1 measured at the end of the hold: the measurement of step k is its desired."""
    exp = load_experiment(
        experiment_file(
            'rths_elcentro.yaml',
            actuator_sim={'plant': 'ideal'},
            **{'/**': {'sampling': 'end_of_hold'}},
        )
    )
    record = exp.run_in_process()
    assert record.steps == exp.plan.steps
    assert record.trip is None
    np.testing.assert_allclose(
        record.displacement, exp.plan.reference.displacement, rtol=0, atol=1e-9 * 0.0145
    )
    # the reference itself is within 0.01 % of the exact monolithic solution
    exact = exp.plan.setup.exact_reference()
    assert relative_rms_error(exp.plan.reference.displacement, exact) < 0.01


@pytest.mark.slow
def test_fir_compensator_brings_the_el_centro_rths_error_under_3_percent():
    results = {}
    for name in ('rths_elcentro.yaml', 'rths_elcentro_fir.yaml'):
        exp = load_experiment(CONFIG / name)
        record = exp.run_in_process()
        assert record.steps == exp.plan.steps
        results[name] = tracking_metrics(
            record.desired,
            record.displacement,
            rate_hz=RATE,
            band_hz=exp.plan.band_hz,
            reference=exp.plan.reference.displacement,
        )
    none, fir = results['rths_elcentro.yaml'], results['rths_elcentro_fir.yaml']
    assert 14.0 < none.delay_ms < 18.0  # the paper: 16.03 ms
    assert 10.0 < none.rmse_rths_percent < 20.0  # the paper: 16.39 %
    assert abs(fir.delay_ms) < 1.0
    assert fir.rmse_rths_percent < 3.0
    assert fir.rmse_rths_percent <= none.rmse_rths_percent / 3


@pytest.mark.slow
def test_newmark_gives_the_same_rths_as_cr_within_the_integration_error(experiment_file):
    cr = load_experiment(CONFIG / 'rths_elcentro.yaml')
    nm = load_experiment(
        experiment_file(
            'rths_elcentro.yaml',
            substructure={'structure': {'integrator': 'newmark'}},
        )
    )
    a, b = cr.run_in_process(), nm.run_in_process()
    assert relative_rms_error(b.displacement, a.displacement) < 0.1


class _ForceSensorFailsAt:
    """The simulated actuator whose force reading becomes ``nan`` at one step."""

    def __init__(self, actuator, step: int) -> None:
        self.actuator, self.fail_at, self.k = actuator, step, 0

    def step(self, command: float):
        m = self.actuator.step(command)
        self.k += 1
        return dataclasses.replace(m, force=float('nan')) if self.k > self.fail_at else m


@pytest.mark.slow
def test_a_non_finite_integration_stops_the_test_and_keeps_the_steps():
    exp = load_experiment(CONFIG / 'rths_elcentro.yaml')
    sensor = _ForceSensorFailsAt(exp.actuator, 500)
    record = run_structure(
        exp.plan.setup.substructure(), compensator=Compensator(exp.compensator), actuator=sensor
    )
    assert 'non-finite at step 500' in record.error
    assert record.steps == 501  # step 500 was measured: it is kept
    assert np.all(np.isfinite(record.displacement))
    full = exp.run_in_process()
    np.testing.assert_array_equal(record.displacement, full.displacement[:501])


def test_a_bad_ground_motion_in_an_experiment_names_the_file(tmp_path, experiment_file):
    bad = tmp_path / 'quake.csv'
    bad.write_text('time_s,accel_g\n0,0\n0.02,0.1\n0.03,0.2\n')
    path = experiment_file(
        'rths_elcentro.yaml',
        substructure={'ground': {'file': str(bad)}},
    )
    with pytest.raises(ExperimentError, match=r'quake\.csv:4: time step'):
        load_experiment(path)


def test_frame_file_is_data_other_frames_can_use(tmp_path):
    # a taller frame described the same way: lower first mode for the same slab target
    doc = yaml.safe_load(FRAME_FILE.read_text())
    doc['frame']['nodes']['top_left'] = [0.0, 14.0]
    doc['frame']['nodes']['top_right'] = [15.0, 14.0]
    frame = frame_from_mapping(doc['frame'])
    taller = frame.partition()
    base = load_frame(FRAME_FILE).partition()
    assert taller.slab_mass_per_length < base.slab_mass_per_length  # softer: less mass needed
    assert dataclasses.replace(frame, first_frequency_hz=0.3).slab_mass_per_length() > (
        taller.slab_mass_per_length
    )


@pytest.mark.slow
def test_the_rths_study_writes_its_table_and_figures(tmp_path, saved_figures):
    from rths_substructure.studies.rths_campaign import run_study, write_figures, write_tables

    rows = run_study(
        CONFIG,
        CONFIG / 'models' / 'model2_identified.yaml',
        only={'none', 'fir-ls-n75', 'zpetc', 'model_ff-model2-a10'},
        executor=LocalExecutor(workers=1),
    )  # in this process: the suite's workers keep the cores busy, a pool would only add its start
    by = {r.label: r.results for r in rows}
    for ground in ('elcentro', 'blwn'):
        assert 14.0 < by['none'][ground]['delay_ms'] < 19.0  # the paper: 16.03 / 16.33 ms
        assert abs(by['fir-ls-n75'][ground]['delay_ms']) < 1.0
        assert by['fir-ls-n75'][ground]['rmse_rths_percent'] < 3.0
        # alpha = 10 leaves a small lag: the delay falls as alpha grows (Section 6.2.2)
        assert 0.0 < by['model_ff-model2-a10'][ground]['delay_ms'] < 3.0
    write_tables(rows, tmp_path)
    write_figures(rows, tmp_path)
    table = (tmp_path / 'rths_study.md').read_text()
    assert '| paper (no compensation) | 16.03 | 4.7 | 16.39 |' in table
    lines = (tmp_path / 'rths_study.csv').read_text().splitlines()
    assert len(lines) == 1 + 4 * 2
    # Figs. 10-12: a bar per compensator, its metric under each motion (El Centro, then BLWN)
    for name, metric in (
        ('fig10_delay.png', 'delay_ms'),
        ('fig11_rmse.png', 'rmse_percent'),
        ('fig12_rmse_rths.png', 'rmse_rths_percent'),
    ):
        for ax, ground in zip(saved_figures[name], ('elcentro', 'blwn'), strict=True):
            assert ax.bars == pytest.approx([r.results[ground][metric] for r in rows], rel=1e-12)
