"""The vRTHS benchmark's partitioned frame: cases, ground motions, substructure, reference."""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
import pytest
import yaml
from scipy.linalg import eigh
from scipy.signal import cont2discrete, dlsim

from rths_msgs_py.models.specimen import specimen_damping
from rths_substructure.analysis.vrths_criteria import vrths_criteria
from rths_substructure.dynamics.frame_cases import FrameCase, PartitionError, load_frame_case
from rths_substructure.dynamics.integrators import IntegrationError
from rths_substructure.dynamics.partitioned import (
    PartitionedLoop,
    PartitionedSubstructure,
    ground_motion,
    numerical_state_space,
    reference_response,
    reference_specimen_force,
    reference_state_space,
    reference_states,
    zoh,
)
from rths_substructure.plans import PartitionedPlan, SubstructureConfigError, plan_test

from helpers import CONFIG, ROOT

RATE = 4096.0
CASES = [CONFIG / 'vrths' / f'case_{i}.yaml' for i in range(1, 5)]
RECORDS = ROOT / 'data' / 'ground_motions' / 'vrths'
ELCENTRO = RECORDS / 'elcentro_accel_unscaled.csv'


@pytest.fixture(scope='module')
def elcentro() -> np.ndarray:
    return ground_motion(ELCENTRO, scale=0.4, rate_hz=RATE)


def ideal_run(case: FrameCase, ag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An ideal transfer system: the specimen follows the target exactly.

    The force measured at step k is ``ke x + ce v + me a`` with ``v`` and ``a`` the backward
    differences of the target history; the substructure applies it one sample later.
    """
    h = 1.0 / RATE
    me = case.specimen_mass_kg
    ke, ce = case.specimen_stiffness_n_per_m, case.specimen_damping_n_s_per_m
    sub = PartitionedSubstructure(case, ground_accel=ag, rate_hz=RATE)
    target, floors = np.empty(sub.steps), np.empty((sub.steps, 3))
    x1 = x2 = 0.0
    for k in range(sub.steps):
        assert sub.step == k
        x = sub.target
        target[k], floors[k] = x, sub.floors
        sub.advance(ke * x + ce * (x - x1) / h + me * (x - 2 * x1 + x2) / h**2)
        x2, x1 = x1, x
    return target, floors


# -- data -------------------------------------------------------------------------------------
def test_the_cases_hold_the_benchmark_values():
    for i, path in enumerate(CASES, start=1):
        case = load_frame_case(path)
        assert case.m.shape == case.k.shape == case.c.shape == (3, 3)
        assert case.experimental_dof == 0
        assert case.specimen_mass_kg == 29.13
        assert case.specimen_stiffness_n_per_m == 1190e3
        assert case.specimen_damping_n_s_per_m == pytest.approx(
            2 * 0.0097 * math.sqrt(1190e3 * 29.13), rel=1e-15
        )
        assert case.m[0, 0] == {1: 1000.0, 2: 1100.0, 3: 1300.0, 4: 1000.0}[i]
        assert case.k[0, 0] == 26054883.879603837
    assert specimen_damping(mass_kg=29.13, stiffness_n_per_m=1190e3, damping_ratio=0.0097) == (
        pytest.approx(114.22086714782, rel=1e-12)
    )


def test_the_substructure_matrices_take_the_specimen_out_of_its_dof():
    case = load_frame_case(CASES[0])
    mn, kn, cn = case.numerical()
    me, ke, ce = case.experimental()
    for whole, num, exp, value in (
        (case.m, mn, me, case.specimen_mass_kg),
        (case.k, kn, ke, case.specimen_stiffness_n_per_m),
        (case.c, cn, ce, case.specimen_damping_n_s_per_m),
    ):
        assert np.count_nonzero(exp) == 1
        assert exp[0, 0] == value
        np.testing.assert_array_equal(num + exp, whole)


def test_with_specimen_keeps_the_numerical_substructure():
    case = load_frame_case(CASES[0])
    ke = 1.25e6
    ce = specimen_damping(mass_kg=29.13, stiffness_n_per_m=ke, damping_ratio=0.0097)
    trial = case.with_specimen(29.13, ke, ce)
    assert (trial.specimen_stiffness_n_per_m, trial.specimen_damping_n_s_per_m) == (ke, ce)
    for a, b in zip(trial.numerical(), case.numerical(), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-15)
    assert trial.k[0, 0] == pytest.approx(case.k[0, 0] + ke - 1190e3, rel=1e-15)
    with pytest.raises(PartitionError, match=r'^specimen\.stiffness: must be a positive'):
        case.with_specimen(29.13, -1.0, ce)


def test_the_ground_motions_resample_to_the_loop_rate(elcentro):
    raw = np.loadtxt(ELCENTRO, delimiter=',', skiprows=1)
    assert elcentro.size == math.floor(41.18 * RATE) + 1 == 168674
    # every 0.5 s (25 record samples, 2048 loop steps) the grids coincide
    np.testing.assert_allclose(elcentro[::2048], 0.4 * raw[::25, 1], rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(elcentro)) <= 0.4 * 3.13493
    mid = ground_motion(ELCENTRO, scale=1.0, rate_hz=100.0)  # halfway between samples
    np.testing.assert_allclose(mid[1::2][:-1], 0.5 * (raw[:-1, 1] + raw[1:, 1])[:-1], atol=1e-12)
    for name, samples in (('kobe', 5095), ('morgan_hill', 7995)):
        ag = ground_motion(RECORDS / f'{name}_accel_unscaled.csv', scale=0.4, rate_hz=RATE)
        assert np.all(np.isfinite(ag))
        assert ag.size > samples


# -- the partitioned substructure against the reference -----------------------------------------
@pytest.mark.parametrize(('path', 'bound'), [(CASES[0], 2.0), (CASES[3], 3.5)], ids=['1', '4'])
@pytest.mark.slow
def test_an_ideal_transfer_system_approaches_the_reference(path, bound, elcentro):
    """Measured: J4, J6, J7 1.76 %, J5, J8, J9 0.94 % (case 1); 3.0 % and 1.5 % (case 4).

    What is left is the one-sample force delay and the finite differences, the partition's own
    error with a perfect actuator (cases 2 and 3: 1.7 % and 2.5 %).
    """
    case = load_frame_case(path)
    reference = reference_response(case, ground_accel=elcentro, rate_hz=RATE)
    target, floors = ideal_run(case, elcentro)
    np.testing.assert_array_equal(target, floors[:, 0])
    j = vrths_criteria(
        target=target, measured=target, reference=reference, floors=floors, rate_hz=RATE
    )
    print(path.name, j.as_json())
    assert j.j1_ms == j.j2_pct == j.j3_pct == 0.0
    assert max(j.j4_pct, j.j6_pct, j.j7_pct) < bound
    assert max(j.j5_pct, j.j8_pct, j.j9_pct) < bound / 2
    assert min(j.j4_pct, j.j5_pct) > 0.1  # the delay is there: not the reference itself


@pytest.mark.slow
def test_an_exact_coupling_without_delay_matches_the_reference(elcentro):
    """The specimen force of the reference itself, with the one-sample delay undone.

    Held at each interval's start it leaves only the hold's error (J4-like 0.35 %); the mean
    of the interval's end forces leaves 0.002 %.
    """
    case = load_frame_case(CASES[0])
    a, b = reference_state_space(case)
    ad, bd = zoh(a, b, rate_hz=RATE)
    z = np.zeros((elcentro.size, 6))
    for k in range(elcentro.size - 1):
        z[k + 1] = ad @ z[k] + bd[:, 0] * elcentro[k]
    accel = z @ a[3:].T + np.outer(elcentro, b[3:, 0])
    force = (
        case.specimen_stiffness_n_per_m * z[:, 0]
        + case.specimen_damping_n_s_per_m * z[:, 3]
        + case.specimen_mass_kg * accel[:, 0]
    )
    force = np.append(force, [0.0, 0.0])
    reference = reference_response(case, ground_accel=elcentro, rate_hz=RATE)
    np.testing.assert_allclose(reference, z[:, :3], rtol=0, atol=1e-15)
    scale = np.std(reference, axis=0, ddof=1)
    for held, bound in (('start', 0.5), ('mean', 0.01)):
        sub = PartitionedSubstructure(case, ground_accel=elcentro, rate_hz=RATE)
        floors = np.empty((sub.steps, 3))
        for k in range(sub.steps):
            floors[k] = sub.floors
            # what is passed at step k is used over interval k + 1
            f_next = force[k + 1] if held == 'start' else 0.5 * (force[k + 1] + force[k + 2])
            sub.advance(float(f_next))
        error = 100 * np.std(floors - reference, axis=0, ddof=1) / scale
        print(held, error)
        assert np.all(error < bound)


# -- exact ZOH and the one-sample delay --------------------------------------------------------
def test_the_discretisation_is_the_exact_zoh_of_scipy_and_control():
    case = load_frame_case(CASES[1])
    a, b = numerical_state_space(case)
    mn, _, _ = case.numerical()
    np.testing.assert_allclose(b[3:, 1], -np.linalg.inv(mn)[:, 0], rtol=1e-15)
    np.testing.assert_allclose(b[3:, 0], -np.linalg.solve(mn, case.m @ np.ones(3)), rtol=1e-14)
    sub = PartitionedSubstructure(case, ground_accel=np.zeros(10), rate_hz=RATE)
    ad, bd = sub.discrete
    c, d = np.eye(6), np.zeros((6, 2))
    sp_ad, sp_bd, *_ = cont2discrete((a, b, c, d), 1.0 / RATE, method='zoh')
    ct = control.sample_system(control.ss(a, b, c, d), 1.0 / RATE, method='zoh')
    for other_a, other_b in ((sp_ad, sp_bd), (ct.A, ct.B)):
        np.testing.assert_allclose(ad, other_a, rtol=0, atol=1e-12)
        for j in range(2):
            np.testing.assert_allclose(bd[:, j], other_b[:, j], rtol=1e-12, atol=0)


def test_the_measured_force_enters_one_sample_later():
    case = load_frame_case(CASES[2])
    rng = np.random.default_rng(5)
    ag, force = rng.normal(size=200), rng.normal(scale=1e3, size=200)
    a, b = numerical_state_space(case)
    sp_ad, sp_bd, *_ = cont2discrete((a, b, np.eye(6), np.zeros((6, 2))), 1 / RATE, method='zoh')
    delayed = np.concatenate([[0.0], force[:-1]])  # interval k uses the force of step k - 1
    _, expected, _ = dlsim(
        (sp_ad, sp_bd, np.eye(6), np.zeros((6, 2)), 1 / RATE), np.c_[ag, delayed]
    )
    sub = PartitionedSubstructure(case, ground_accel=ag, rate_hz=RATE)
    assert (sub.step, sub.steps) == (0, 200)
    got = np.empty((200, 6))
    for k in range(200):
        got[k] = sub.state
        assert sub.target == got[k, 0]
        np.testing.assert_array_equal(sub.floors, got[k, :3])
        sub.advance(float(force[k]))
    assert sub.step == 200
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    with pytest.raises(PartitionError, match=r'^advance: the test has 200 steps'):
        sub.advance(0.0)


def test_the_reference_is_the_whole_structure_zoh(elcentro):
    case = load_frame_case(CASES[0])
    a, b = reference_state_space(case)
    np.testing.assert_allclose(b[3:, 0], -np.ones(3), rtol=1e-14)  # -M^-1 M iota
    ag = elcentro[:20000]
    c, d = np.r_[np.eye(3), np.zeros((3, 3))].T, np.zeros((3, 1))
    system = cont2discrete((a, b, c, d), 1 / RATE, method='zoh')
    _, expected, _ = dlsim((*system[:4], 1 / RATE), ag)
    got = reference_response(case, ground_accel=ag, rate_hz=RATE)
    assert got.shape == (20000, 3)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_the_reference_vibrates_freely_at_the_eigenfrequencies_of_k_and_m():
    """The first mode of case 1 is at 3.6123933 Hz."""
    for path in CASES:
        case = load_frame_case(path)
        omega2, phi = eigh((case.k + case.k.T) / 2, case.m)  # phi^T M phi = I
        expected_hz = np.sqrt(omega2) / (2 * np.pi)
        ag = np.zeros(4096)
        ag[:20] = 1.0  # a pulse, then free vibration
        x = reference_response(case, ground_accel=ag, rate_hz=RATE)[40:]
        q = x @ case.m @ phi  # modal coordinates
        found = []
        for i in range(3):
            # a sampled damped oscillation obeys q_{k+1} = a1 q_k + a2 q_{k-1} exactly
            lhs = np.c_[q[1:-1, i], q[:-2, i]]
            a1, a2 = np.linalg.lstsq(lhs, q[2:, i], rcond=None)[0]
            root = np.roots([1.0, -a1, -a2])[0]
            found.append(abs(np.log(root)) * RATE / (2 * np.pi))  # |s| = omega_n
        np.testing.assert_allclose(found, expected_hz, rtol=1e-6)
        if path.name == 'case_1.yaml':
            print(f'case 1 first mode {found[0]:.7f} Hz')
            assert found[0] == pytest.approx(3.6123933, rel=1e-6)


# -- refusals ----------------------------------------------------------------------------------
def _write_case(tmp_path: Path, change: dict) -> Path:
    doc = yaml.safe_load(CASES[0].read_text(encoding='utf-8'))
    for key, value in change.items():
        if key.startswith('specimen.'):
            doc['specimen'][key.removeprefix('specimen.')] = value
        elif value is None:
            del doc[key]
        else:
            doc[key] = value
    path = tmp_path / 'case.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path


@pytest.mark.parametrize(
    ('change', 'field'),
    [
        ({'M_kg': None}, 'M_kg: missing'),
        ({'K_n_per_m': [[1.0, 2.0], [2.0, 1.0]]}, 'K_n_per_m: expected 3 x 3'),
        ({'C_n_s_per_m': [[1.0, 2.0, 3.0]]}, 'C_n_s_per_m: expected a square'),
        ({'C_n_s_per_m': [[1.0, 2.0, 0], [0, 1.0, 0], [0, 0, 1.0]]}, 'C_n_s_per_m: must be sym'),
        ({'K_n_per_m': [[1.0, 'x', 0], [0, 1.0, 0], [0, 0, 1.0]]}, 'K_n_per_m: expected a square'),
        ({'M_kg': [[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]}, 'M_kg: must be positive definite'),
        ({'experimental_dof': 3}, 'experimental_dof: must be an integer in 0..2'),
        ({'experimental_dof': True}, 'experimental_dof: must be an integer'),
        ({'specimen': None}, 'specimen: expected a mapping'),
        ({'specimen.mass_kg': -1.0}, 'specimen.mass_kg: must be > 0'),
        ({'specimen.mass_kg': 2000.0}, 'specimen.mass_kg: 2000.0 kg is not less than'),
        ({'specimen.stiffness_n_per_m': 'stiff'}, 'specimen.stiffness_n_per_m: must be a finite'),
        ({'specimen.damping_ratio': -0.1}, 'specimen.damping_ratio: must be >= 0'),
        ({'specimen.zeta': 0.1}, 'specimen.zeta: unknown field'),
        ({'mass': 1.0}, 'mass: unknown field'),
    ],
)
def test_a_bad_case_file_is_refused_naming_the_field(tmp_path, change, field):
    path = _write_case(tmp_path, change)
    with pytest.raises(PartitionError) as err:
        load_frame_case(path)
    message = str(err.value)
    assert message.startswith(f'{path}: {field}'), message
    assert '\n' not in message


def test_a_missing_or_broken_case_file_is_refused(tmp_path):
    with pytest.raises(PartitionError, match='no such building-case file'):
        load_frame_case(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('M_kg: [1, 2\n', encoding='utf-8')
    with pytest.raises(PartitionError, match='bad.yaml: not valid YAML'):
        load_frame_case(bad)
    bad.write_text('- 1\n', encoding='utf-8')
    with pytest.raises(PartitionError, match='bad.yaml: expected a mapping'):
        load_frame_case(bad)


@pytest.mark.parametrize(
    ('lines', 'reason'),
    [
        (['0,0', '0.01,x'], ':3: expected two numbers'),
        (['0,0', '0.01,1,2'], ':3: expected two numbers'),
        (['0,0', '0.01,1', '0.01,2'], ':4: time 0.01 s does not increase'),
        (['0.5,0', '0.6,1'], ':2: the record must start at time 0'),
        (['0,0'], ': fewer than two samples'),
    ],
)
def test_a_bad_ground_motion_is_refused_naming_the_line(tmp_path, lines, reason):
    path = tmp_path / 'gm.csv'
    path.write_text('\n'.join(['time_s,accel_m_per_s2', *lines]) + '\n', encoding='utf-8')
    with pytest.raises(PartitionError) as err:
        ground_motion(path, scale=0.4, rate_hz=RATE)
    assert str(err.value).startswith(f'{path}{reason}'), str(err.value)


def test_bad_arguments_are_refused_naming_them(tmp_path):
    case = load_frame_case(CASES[0])
    with pytest.raises(PartitionError, match='no such ground-motion file'):
        ground_motion(tmp_path / 'none.csv', scale=0.4, rate_hz=RATE)
    with pytest.raises(PartitionError, match='^rate_hz: must be a positive'):
        ground_motion(ELCENTRO, scale=0.4, rate_hz=0.0)
    with pytest.raises(PartitionError, match='^scale: must be a finite'):
        ground_motion(ELCENTRO, scale=math.nan, rate_hz=RATE)
    with pytest.raises(PartitionError, match='^ground_accel: expected a non-empty'):
        PartitionedSubstructure(case, ground_accel=np.array([0.0, np.inf]), rate_hz=RATE)
    with pytest.raises(PartitionError, match='^rate_hz: must be a positive'):
        reference_response(case, ground_accel=np.zeros(3), rate_hz=-1.0)
    sub = PartitionedSubstructure(case, ground_accel=np.zeros(3), rate_hz=RATE)
    with pytest.raises(PartitionError, match='^measured_force: must be finite, got nan at step 0'):
        sub.advance(math.nan)


# -- the loop as the node graph steps it, the reference force, the node's plan ----------------
def test_the_loop_holds_one_measurement_back() -> None:
    """Forces f0, f1, ... into the loop give exactly the bare substructure's targets for 0, f0, ...

    And not those of f0, f1, ... fed directly: the one-measurement hold is there.
    """
    case = load_frame_case(CASES[0])
    rng = np.random.default_rng(11)
    ag, force = rng.normal(size=300), rng.normal(scale=2e3, size=300)
    loop = PartitionedLoop(PartitionedSubstructure(case, ground_accel=ag, rate_hz=RATE))
    held = PartitionedSubstructure(case, ground_accel=ag, rate_hz=RATE)
    unheld = PartitionedSubstructure(case, ground_accel=ag, rate_hz=RATE)
    assert (loop.step, loop.steps, loop.rate_hz) == (0, 300, RATE)
    assert loop.desired() == 0.0
    got, expected, direct = np.empty(300), np.empty(300), np.empty(300)
    previous = 0.0
    for k in range(300):
        assert loop.step == k
        assert loop.desired() == held.target
        np.testing.assert_array_equal(loop.floors, held.floors)
        got[k] = loop.advance(float(force[k]))
        held.advance(previous)
        unheld.advance(float(force[k]))
        previous = float(force[k])
        expected[k], direct[k] = held.target, unheld.target
    assert loop.step == 300
    np.testing.assert_array_equal(got, expected)
    assert np.max(np.abs(got - direct)) > 1e-3 * np.max(np.abs(got))


def test_the_loop_refuses_a_non_finite_force_naming_the_step() -> None:
    """A nan or inf force raises IntegrationError at its step, and the loop does not move."""
    case = load_frame_case(CASES[0])
    loop = PartitionedLoop(PartitionedSubstructure(case, ground_accel=np.ones(10), rate_hz=RATE))
    for _ in range(3):
        loop.advance(1.0)
    for bad in (math.nan, math.inf):
        with pytest.raises(IntegrationError, match=r'measured force .* at step 3 is not finite'):
            loop.advance(bad)
    assert loop.step == 3
    assert math.isfinite(loop.advance(1.0))


def test_the_reference_specimen_force_is_me_a_plus_ce_v_plus_ke_x(elcentro: np.ndarray) -> None:
    """El Centro, 7 s: ``(F - ce v - ke x) / me`` is the acceleration of the velocity states.

    The held ground acceleration jumps at each sample, so the central difference of ``v`` is the
    mean of the accelerations either side: ``a(k+) + (ag[k] - ag[k-1]) / 2``. Corrected so,
    it agrees to 1.3e-5 of the peak (measured; 1.6e-3 uncorrected).
    """
    case = load_frame_case(CASES[0])
    ag = elcentro[: 7 * 4096]  # the record is 0 for its first 5 s
    states = reference_states(case, ground_accel=ag, rate_hz=RATE)
    force = reference_specimen_force(case, states, ground_accel=ag)
    assert force.shape == (ag.size,)
    me, ke = case.specimen_mass_kg, case.specimen_stiffness_n_per_m
    ce = case.specimen_damping_n_s_per_m
    x, v = states[:, 0], states[:, 3]
    accel = (force - ce * v - ke * x) / me
    central = (v[2:] - v[:-2]) * RATE / 2 - (ag[1:-1] - ag[:-2]) / 2
    peak = np.max(np.abs(accel))
    assert peak > 0.5  # m/s^2: the motion is there
    np.testing.assert_allclose(accel[1:-1], central, rtol=0, atol=1e-3 * peak)


def test_the_reference_specimen_force_is_ke_x_at_rest_under_a_steady_ground_acceleration() -> None:
    """After 16 s of a constant 0.5 m/s^2 the specimen carries ``ke x`` (measured to 4e-11).

    The frame sits at ``x = -K^-1 M iota ag``: the inertial and damping terms have vanished.
    """
    case = load_frame_case(CASES[0])
    ag = np.full(16 * 4096, 0.5)
    states = reference_states(case, ground_accel=ag, rate_hz=RATE)
    force = reference_specimen_force(case, states, ground_accel=ag)
    static = -np.linalg.solve(case.k, case.m @ np.ones(3) * 0.5)
    np.testing.assert_allclose(states[-1, :3], static, rtol=1e-8)
    assert force[-1] == pytest.approx(case.specimen_stiffness_n_per_m * static[0], rel=1e-8)


PLAN = {
    'mode': 'partitioned',
    'loop_rate_hz': RATE,
    'sampling': 'end_of_hold',
    'partitioned.case_file': str(CASES[0]),
    'partitioned.ground_file': str(ELCENTRO),
}


def test_partitioned_mode_plans_the_case_its_ground_motion_and_reference(
    elcentro: np.ndarray,
) -> None:
    """7 s of El Centro at 0.4: 28672 steps, the reference of the case file, the node's loop."""
    plan = plan_test({**PLAN, 'ground.max_duration_s': 7.0})
    assert isinstance(plan, PartitionedPlan)
    assert plan.steps == 28672
    np.testing.assert_array_equal(plan.ground_accel, elcentro[:28672])
    assert plan.reference_floors.shape == (28672, 3)
    np.testing.assert_array_equal(plan.reference.displacement, plan.reference_floors[:, 0])
    assert np.max(np.abs(plan.reference.displacement)) > 1e-3  # m: not at rest
    case = load_frame_case(CASES[0])
    np.testing.assert_allclose(
        plan.reference_floors,
        reference_response(case, ground_accel=elcentro[:28672], rate_hz=RATE),
        rtol=0,
        atol=1e-15,
    )
    loop = plan.substructure()
    assert isinstance(loop, PartitionedLoop)
    assert (loop.step, loop.steps, loop.rate_hz) == (0, 28672, RATE)
    short = plan_test({**PLAN, 'ground.max_duration_s': 2.0})
    assert short.steps == 8192
    assert short.reference_floors.shape == (8192, 3)
    np.testing.assert_array_equal(short.reference.displacement, short.reference_floors[:, 0])


def test_partitioned_mode_needs_its_files() -> None:
    """Without ``partitioned.case_file`` (or ground file) the plan is refused, naming it.

    So is the tick convention: the benchmark's timing is built on end-of-hold measurements.
    """
    with pytest.raises(SubstructureConfigError, match='^sampling: partitioned mode runs the vRTHS'):
        plan_test({**PLAN, 'sampling': 'tick'})
    for name in ('partitioned.case_file', 'partitioned.ground_file'):
        given = {key: value for key, value in PLAN.items() if key != name}
        with pytest.raises(SubstructureConfigError, match=rf'^{name}: required'):
            plan_test(given)


def test_a_specimen_stiffness_override_scales_the_damping_at_the_files_ratio() -> None:
    """``ke = 1.3e6``: ``ce`` grows by ``sqrt(1.3e6 / 1.19e6)``, ``K[0, 0]`` by 0.11e6."""
    case = load_frame_case(CASES[0])
    plan = plan_test(
        {**PLAN, 'ground.max_duration_s': 2.0, 'partitioned.specimen_stiffness_n_per_m': 1.3e6}
    )
    assert plan.steps == 8192
    assert plan.case.specimen_stiffness_n_per_m == 1.3e6
    assert plan.case.specimen_mass_kg == case.specimen_mass_kg
    assert plan.case.specimen_damping_n_s_per_m == pytest.approx(
        case.specimen_damping_n_s_per_m * math.sqrt(1.3e6 / 1.19e6), rel=1e-12
    )
    assert plan.case.k[0, 0] == pytest.approx(case.k[0, 0] + 0.11e6, rel=1e-14)
    for a, b in zip(plan.case.numerical(), case.numerical(), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-6)
