"""The maRTHS benchmark's parts: the 2x2 plant and its draws, the coupler's kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy.signal import cont2discrete

from rths_msgs_py.models.coupler import MARTHS_COUPLER, Coupler, CouplerError
from rths_msgs_py.models.marths_plant import (
    NOMINAL,
    RELATIVE_DEVIATIONS,
    ContinuousStateSpace,
    MarthsPlantError,
    draw_plant,
    sensor_noise_std_mm,
    trial_plant,
)
from rths_msgs_py.models.marths_specimen import BAY_SPECIMEN, BayForces
from rths_substructure.analysis.marths_criteria import (
    MarthsCriteriaError,
    find_delay,
    marths_criteria,
)
from rths_substructure.dynamics.fe_structure import (
    FeModelError,
    NewmarkAverageAcceleration,
    rayleigh_coefficients,
    read_joint_dofs,
    read_matrix_csv,
    static_condensation,
)
from rths_substructure.dynamics.marths_frame import ideal_bay, marths_numerical, marths_reference
from rths_substructure.studies.marths import (
    MarthsTrial,
    identified_mimo_fir,
    marths_setup,
    noise_floor_j2,
    record_motion_ratios,
    run_marths_trial,
)

from helpers import CONFIG, run_rths

FREQUENCIES_HZ = np.concatenate([[0.0], np.geomspace(0.01, 500.0, 400)])


def _relative_gap(ours: np.ndarray, theirs: np.ndarray) -> float:
    return float(np.max(np.abs(ours - theirs) / np.abs(theirs)))


def test_the_plants_state_space_is_its_zpk():
    """The modal realisation's frequency response is each entry's zpk to 1e-9 (relative, 0 to
    500 Hz), for the nominal plant and for drawn ones."""
    for plant in (NOMINAL, trial_plant(2, seed=5), trial_plant(7, seed=5)):
        ours = plant.state_space().frequency_response(FREQUENCIES_HZ)
        assert _relative_gap(ours, plant.zpk_response(FREQUENCIES_HZ)) < 1e-9


# The benchmark package's own realisation (plantFRAME_SS, facts sheet section 3.3).
_BENCHMARK_A = np.zeros((8, 8))
for (_row, _col), _value in {
    (0, 0): -16.6504410640259,
    (0, 1): 256.0,
    (1, 1): -251.32741228718345,
    (1, 2): 2048.0,
    (2, 2): -314.1592653589793,
    (2, 3): 2048.0,
    (3, 2): -76.50871067953841,
    (3, 3): -314.1592653589793,
    (4, 4): -21.991148575128552,
    (4, 5): 64.0,
    (5, 5): -116.23892818282235,
    (5, 6): 16777216.0,
    (6, 6): -314.1592653589793,
    (6, 7): 1.0,
    (7, 6): -156689.83947169466,
    (7, 7): -314.1592653589793,
}.items():
    _BENCHMARK_A[_row, _col] = _value
_BENCHMARK_B = np.zeros((8, 2))
_BENCHMARK_B[3, 0] = _BENCHMARK_B[7, 1] = 1.0
_BENCHMARK_C = np.array(
    [
        [0.8160257972998122, 0.5428048242607264, 1.0572265625, 0, -0.013281540658050685,
         0.2705693244934082, 0, 0],
        [0.13188999989149702, 0.08773071690838778, 0.1708740234375, 0, 0.16886170805364972,
         1.1466741561889648, 0, 0],
    ]
)  # fmt: skip


def test_the_nominal_plant_is_the_benchmarks_own_state_space_and_dc_gains():
    """The benchmark's 8-state realisation has our nominal plant's response to 1e-9 (its
    printed digits allow no closer); the DC gains are the facts sheet's to its 8 digits."""
    theirs = ContinuousStateSpace(
        a=_BENCHMARK_A, b=_BENCHMARK_B, c=_BENCHMARK_C, d=np.zeros((2, 2))
    ).frequency_response(FREQUENCIES_HZ)
    assert _relative_gap(NOMINAL.state_space().frequency_response(FREQUENCIES_HZ), theirs) < 1e-9
    np.testing.assert_allclose(
        NOMINAL.dc_gain(), [[0.86381158, 0.13106996], [0.13961337, 0.92579194]], atol=6e-9
    )
    # the denominators' polynomials as the facts sheet prints them
    np.testing.assert_allclose(
        np.poly(NOMINAL.entry(0, 0)[1]).real,
        [1, 896.29638407, 4.2794604683e5, 7.1067093094e7, 1.0687164392e9],
        rtol=1e-10,
    )
    np.testing.assert_allclose(
        np.poly(NOMINAL.entry(0, 1)[1]).real,
        [1, 766.54860748, 3.4479462975e5, 3.6908135409e7, 6.5282442866e8],
        rtol=1e-10,
    )


def test_the_zero_order_hold_is_scipys():
    """At 1024 Hz the exact hold equals scipy.signal.cont2discrete's (zoh) to 1e-12."""
    continuous = NOMINAL.state_space()
    discrete = NOMINAL.discretise(rate_hz=1024.0)
    ad, bd, *_ = cont2discrete(
        (continuous.a, continuous.b, continuous.c, continuous.d), 1 / 1024.0, method='zoh'
    )
    np.testing.assert_allclose(discrete.a, ad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(discrete.b, bd, rtol=0, atol=1e-12 * np.max(np.abs(bd)))
    # the held plant at low frequency is the continuous one, half a sample late
    f = np.array([0.5, 1.0, 2.0])
    held = discrete.frequency_response(f)
    late = continuous.frequency_response(f) * np.exp(-1j * np.pi * f / 1024.0)[:, None, None]
    assert _relative_gap(held, late) < 1e-5
    with pytest.raises(MarthsPlantError, match='rate_hz'):
        NOMINAL.discretise(rate_hz=0.0)


def test_a_drawn_plant_keeps_the_frame_damping_and_the_dc_gains():
    """Trial 1 is nominal; a later trial scales each pole and zero, keeps the frame pole's
    damping ratio and each entry's DC gain, and is the same for the same seed."""
    assert trial_plant(1, seed=3) is NOMINAL
    drawn = trial_plant(4, seed=3)
    assert drawn == trial_plant(4, seed=3)
    assert drawn != trial_plant(4, seed=4)
    assert drawn != trial_plant(5, seed=3)
    np.testing.assert_allclose(drawn.dc_gain(), NOMINAL.dc_gain(), rtol=1e-12)

    def zeta(pole: complex) -> float:
        return -pole.real / abs(pole)

    assert zeta(drawn.frame_pole) == pytest.approx(zeta(NOMINAL.frame_pole), rel=1e-14)
    assert drawn.frame_pole != NOMINAL.frame_pole
    # the same nine normals by hand: trial 4 is the third group of the stream
    normals = np.random.default_rng(3).standard_normal(27)[18:]
    assert draw_plant(normals) == drawn
    assert drawn.column1_zeros[0] == pytest.approx(
        NOMINAL.column1_zeros[0] * (1 + 0.055 * normals[0]), rel=1e-15
    )


def test_the_draws_spread_as_the_benchmarks_deviations():
    """Over 400 trials each parameter's relative change has the stated deviation (within 12 %)."""
    plants = [trial_plant(t, seed=11) for t in range(2, 402)]
    values = {
        'column 1 zero 1': [p.column1_zeros[0] for p in plants],
        'column 1 pole 2': [p.column1_poles[1] for p in plants],
        'frame pole': [abs(p.frame_pole) for p in plants],
        'H22 zero': [p.h22_zero for p in plants],
    }
    nominal = {
        'column 1 zero 1': NOMINAL.column1_zeros[0],
        'column 1 pole 2': NOMINAL.column1_poles[1],
        'frame pole': abs(NOMINAL.frame_pole),
        'H22 zero': NOMINAL.h22_zero,
    }
    deviation = dict(RELATIVE_DEVIATIONS)
    for name, drawn in values.items():
        spread = np.std(np.asarray(drawn) / nominal[name] - 1.0, ddof=1)
        assert spread == pytest.approx(deviation[name], rel=0.12), name


def test_bad_draws_and_trials_are_refused():
    with pytest.raises(MarthsPlantError, match='expected 9 finite numbers'):
        draw_plant([0.0] * 8)
    with pytest.raises(MarthsPlantError, match='column 1 pole 1 scaled by'):
        draw_plant([0, 0, -20.0, 0, 0, 0, 0, 0, 0])
    for trial in (0, 1.5, True):
        with pytest.raises(MarthsPlantError, match='trial'):
            trial_plant(trial, seed=1)  # type: ignore[arg-type]
    with pytest.raises(MarthsPlantError, match='seed'):
        trial_plant(2, seed=-1)


def test_the_sensor_noise_is_the_benchmarks_band_limited_white_noise():
    """sqrt(1.5e-7 fs) mm: the facts sheet's 0.012394 mm at 1024 Hz and 0.024787 at 4096."""
    assert sensor_noise_std_mm(1024.0) == pytest.approx(0.012394, abs=5e-7)
    assert sensor_noise_std_mm(4096.0) == pytest.approx(0.024787, abs=5e-7)


def test_the_coupler_round_trips_to_1e_12():
    """Frame to actuators and back, exact: 1e-12 m and rad for |theta| <= 0.05 rad."""
    x, theta = np.meshgrid(np.linspace(-0.05, 0.05, 41), np.linspace(-0.05, 0.05, 41))
    strokes = MARTHS_COUPLER.to_actuators(x, theta)
    assert strokes.shape == (41, 41, 2)
    back_x, back_theta = MARTHS_COUPLER.to_frame(strokes)
    assert np.max(np.abs(back_x - x)) < 1e-12
    assert np.max(np.abs(back_theta - theta)) < 1e-12


def test_the_coupler_is_the_benchmarks_geometry_and_linearisation():
    """d = 0.29539446508 m, alpha = 25.46335 deg; at rest a stroke is x -+ 0.127 theta."""
    d, alpha = MARTHS_COUPLER.arms()
    np.testing.assert_allclose(d, 0.29539446508, rtol=1e-11)
    np.testing.assert_allclose(np.degrees(alpha), [-25.46335, 25.46335], atol=1e-5)
    np.testing.assert_array_equal(MARTHS_COUPLER.jacobian(), [[1.0, 0.127], [1.0, -0.127]])
    small = MARTHS_COUPLER.to_actuators(0.001, 1e-5)
    np.testing.assert_allclose(small, [0.001 + 0.127e-5, 0.001 - 0.127e-5], rtol=1e-6)


def test_the_benchmarks_wired_inverse_is_exact_in_theta_and_third_order_in_x():
    """The benchmark's own actuator-to-frame block: theta to 1e-15, x off by O(theta^3)."""
    theta = np.array([0.0125, 0.025, 0.05])
    strokes = MARTHS_COUPLER.to_actuators(0.01, theta)
    x, back_theta = MARTHS_COUPLER.benchmark_to_frame(strokes)
    np.testing.assert_allclose(back_theta, theta, rtol=1e-13)
    error = np.abs(x - 0.01)
    assert 1e-7 < error[-1] < 3e-6  # at 0.05 rad: 2.7e-6 m, under 3 um
    # to first order, d |sin(alpha_1 + theta)| (theta - sin theta): theta^3 / 6 times the arm
    d, alpha = MARTHS_COUPLER.arms()
    leading = d[0] * np.abs(np.sin(alpha[0] + theta)) * (theta - np.sin(theta))
    np.testing.assert_allclose(error, leading, rtol=0.02)


def test_a_coupler_that_cannot_see_a_rotation_is_refused():
    with pytest.raises(CouplerError, match='one height'):
        Coupler(attachments_m=((0.3, 0.1), (0.2, 0.1)))
    with pytest.raises(CouplerError, match='two or more'):
        Coupler(attachments_m=((0.3, 0.1),))
    with pytest.raises(CouplerError, match='strokes: expected finite values, 2 per pose'):
        MARTHS_COUPLER.to_frame([0.0, 0.0, 0.0])
    assert math.isclose(float(MARTHS_COUPLER.to_frame([0.001, 0.001])[1]), 0.0, abs_tol=1e-18)


# -- the frame -----------------------------------------------------------------------------------


def test_the_reference_frame_is_the_benchmarks():
    """29 equations, 61 285.26 kg (30 642.63 kg on the three floor translations), Rayleigh
    damping of the facts sheet, and the condensed frequencies it derives (rad/s)."""
    frame = marths_reference(CONFIG)
    assert frame.size == 29
    assert float(np.trace(frame.mass)) == pytest.approx(61285.26, abs=0.01)
    assert float(frame.influence @ frame.mass @ frame.influence) == pytest.approx(
        30642.63, abs=0.01
    )
    assert [frame.labels[i] for i in (26, 25, 12, 20, 28)] == [
        '5.Ux',
        '9.Ux',
        '13.Ux',
        '7.Ry',
        '6.Ry',
    ]
    a_m, a_k = rayleigh_coefficients(omega_i=13.493, omega_j=165.125, zeta=0.05)
    assert a_m == pytest.approx(1.2473723952793112, rel=1e-12)
    assert a_k == pytest.approx(5.598539900793874e-4, rel=1e-12)
    np.testing.assert_allclose(
        frame.natural_frequencies_rad_s()[:5],
        [14.3964, 80.0981, 165.1242, 166.7253, 187.9452],
        atol=5e-5,
    )
    i = [frame.index(label) for label in ('5.Ux', '6.Ry', '7.Ry')]
    np.testing.assert_allclose(
        frame.stiffness[np.ix_(i, i)],
        [[2.75653872e8, 1.39583868e7, 1.15460324e7],
         [1.39583868e7, 7.84766895e6, 2.26110978e5],
         [1.15460324e7, 2.26110978e5, 8.96290245e6]],
        rtol=5e-9,
    )  # fmt: skip


def test_the_ideal_bay_and_the_numerical_substructure_are_the_benchmarks():
    """KP, MP, CP of the facts sheet's 2.5 to its digits; the numerical substructure's first
    floor mass 6778.37554 kg and its condensed frequencies (2.6)."""
    bay = ideal_bay()
    np.testing.assert_allclose(np.diag(bay.mass), [902.52738, 17.86506, 17.86506], atol=5e-6)
    np.testing.assert_allclose(
        bay.stiffness,
        [[4915814.4, -1560771.072, -1560771.072],
         [-1560771.072, 1259050.901248, -133980.635264],
         [-1560771.072, -133980.635264, 1259050.901248]],
        rtol=1e-9,
    )  # fmt: skip
    np.testing.assert_allclose(
        bay.damping,
        [[3654.225386, -513.7797085, -513.7797085],
         [-513.7797085, 454.7604709, -44.1041822],
         [-513.7797085, -44.1041822, 454.7604709]],
        rtol=1e-8,
    )  # fmt: skip
    reference = marths_reference(CONFIG)
    numerical = marths_numerical(reference)
    x = numerical.index('5.Ux')
    assert numerical.mass[x, x] == pytest.approx(6778.37554, abs=1e-5)
    assert np.count_nonzero(numerical.mass != reference.mass) == 1  # no rotational mass taken
    np.testing.assert_allclose(
        numerical.natural_frequencies_rad_s()[:3], [13.9843, 80.1302, 165.1240], atol=5e-5
    )
    assert not np.allclose(numerical.damping, 1.2473723952793112 * numerical.mass
                           + 5.598539900793874e-4 * numerical.stiffness)  # fmt: skip


def test_newmark_steps_the_reference_as_its_exact_solution():
    """Newmark's average acceleration at 1024 Hz against the exact response of the condensed
    frame (its ground acceleration linear between samples): 1e-3 of the peak on 10 s of El
    Centro x 0.4, and second order (the error falls about four times at 2048 Hz)."""
    from rths_substructure.dynamics.partitioned import ground_motion

    frame = marths_reference(CONFIG)
    record = CONFIG.parent / 'data' / 'ground_motions' / 'vrths' / 'elcentro_accel_unscaled.csv'
    errors = []
    for rate in (1024.0, 2048.0):
        accel = ground_motion(record, scale=0.4, rate_hz=rate)[: int(10 * rate)]
        stepped = NewmarkAverageAcceleration(frame, rate_hz=rate).response(accel)
        x = frame.index('13.Ux')
        exact = _exact_condensed(frame, accel, rate)[:, x]
        peak = float(np.max(np.abs(exact)))
        errors.append(float(np.max(np.abs(stepped[:, x] - exact))) / peak)
    assert errors[0] < 1e-3
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)


def _exact_condensed(frame, accel, rate):
    """The frame's displacements, exactly for a piecewise-linear ground acceleration."""
    from scipy.linalg import expm

    t, _ = static_condensation(frame.mass, frame.stiffness)
    m, kk, c = (t.T @ a @ t for a in (frame.mass, frame.stiffness, frame.damping))
    load = t.T @ frame.mass @ frame.influence
    n = m.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, kk), -np.linalg.solve(m, c)]])
    b = np.concatenate([np.zeros(n), -np.linalg.solve(m, load)])
    dt = 1.0 / rate
    # augmented with the input and its slope: exact for a first-order hold
    big = np.zeros((2 * n + 2, 2 * n + 2))
    big[: 2 * n, : 2 * n] = a
    big[: 2 * n, 2 * n] = b
    big[2 * n, 2 * n + 1] = 1.0
    phi = expm(big * dt)
    z = np.zeros(2 * n)
    out = np.empty((accel.size, frame.size))
    for k_step in range(accel.size):
        previous = accel[k_step - 1] if k_step else 0.0
        slope = (accel[k_step] - previous) / dt
        z = (
            phi[: 2 * n, : 2 * n] @ z
            + phi[: 2 * n, 2 * n] * previous
            + phi[: 2 * n, 2 * n + 1] * slope
        )
        out[k_step] = t @ z[:n]
    return out


def test_bad_matrix_files_and_joint_tables_are_refused(tmp_path):
    bad = tmp_path / 'k.csv'
    bad.write_text('1,2\n2,x\n')
    with pytest.raises(FeModelError, match=r'k\.csv:2: column 2: not a finite number'):
        read_matrix_csv(bad)
    bad.write_text('1,2\n3,4\n')
    with pytest.raises(FeModelError, match='not symmetric'):
        read_matrix_csv(bad)
    bad.write_text('1,2,3\n2,4\n')
    with pytest.raises(FeModelError, match=r'k\.csv:2: 2 numbers, the first row has 3'):
        read_matrix_csv(bad)
    with pytest.raises(FeModelError, match='expected 3 x 3'):
        read_matrix_csv(CONFIG / 'marths' / 'reference_M.csv', size=3)
    table = tmp_path / 'joints.csv'
    table.write_text('Joint,Ux,Uy,Uz,Rx,Ry,Rz\n1,0,0,0,0,40,0\n')
    with pytest.raises(FeModelError, match=r'joints\.csv:2: equation 40 outside 1\.\.29'):
        read_joint_dofs(table, equations=29)
    with pytest.raises(FeModelError, match='no such equation'):
        marths_reference(CONFIG).index('99.Ux')


# -- the specimen, the criteria and a trial ------------------------------------------------------


def test_the_true_specimen_is_the_benchmarks():
    """K5, M5, C5 and the condensation G of the facts sheet's 2.7 to its digits."""
    np.testing.assert_allclose(
        BAY_SPECIMEN.stiffness,
        [[13359474.87, 2142024.802, 2142024.802, 2142024.802, 2142024.802],
         [2142024.802, 1358243.706, 221192.6509, 0, 457929.2023],
         [2142024.802, 221192.6509, 1358243.706, 457929.2023, 0],
         [2142024.802, 0, 457929.2023, 915858.4046, 0],
         [2142024.802, 457929.2023, 0, 0, 915858.4046]],
        rtol=2e-9,
    )  # fmt: skip
    np.testing.assert_allclose(
        np.diag(BAY_SPECIMEN.mass),
        [8.453988996, 0.8904444862, 0.8904444862, 0.4090536697, 0.4090536697],
        rtol=1e-8,
    )
    np.testing.assert_allclose(
        BAY_SPECIMEN.damping,
        [[810.1034312, 86.71576774, 86.71576774, 89.40011812, 89.40011812],
         [86.71576774, 103.8403528, 6.749806416, -3.599057471, 14.31020255],
         [86.71576774, 6.749806416, 103.8403528, 14.31020255, -3.599057471],
         [89.40011812, -3.599057471, 14.31020255, 57.01541026, -2.976381915],
         [89.40011812, 14.31020255, -3.599057471, -2.976381915, 57.01541026]],
        rtol=2e-8, atol=1e-8,
    )  # fmt: skip
    np.testing.assert_allclose(
        BAY_SPECIMEN.condensation,
        [[-0.9484036286, -0.1958706664], [-1.864614745, 0.0979353332], [-2.338816559, -0.5]],
        rtol=1e-9,
    )


def test_the_specimen_forces_are_stiffness_then_backward_differences():
    """At rest the forces are K q with q from the condensation (f3's stiffness part is 0); a
    pose held for two steps then moved gives the backward differences' damping and inertia."""
    forces = BayForces(rate_hz=1000.0)
    f_x, m_7, m_6 = forces.step(0.002, 0.001)
    q = np.concatenate([[0.002, 0.001], BAY_SPECIMEN.condensation @ [0.002, 0.001]])
    k_q = BAY_SPECIMEN.stiffness @ q
    assert (f_x, m_7, m_6) == pytest.approx((k_q[0], -k_q[1], -k_q[2]), rel=1e-12)
    assert abs(k_q[2]) < 1e-9 * abs(k_q[0])
    forces.step(0.002, 0.001)
    moved = forces.step(0.003, 0.001)
    q2 = np.concatenate([[0.003, 0.001], BAY_SPECIMEN.condensation @ [0.003, 0.001]])
    velocity = (q2 - q) * 1000.0
    accel = velocity * 1000.0  # the previous velocity was 0
    f = BAY_SPECIMEN.stiffness @ q2 + BAY_SPECIMEN.damping @ velocity + BAY_SPECIMEN.mass @ accel
    assert moved == pytest.approx((f[0], -f[1], -f[2]), rel=1e-12)


def test_find_delay_is_matlabs():
    """The lag of the largest |normalised correlation|, positive when the second is late."""
    rng = np.random.default_rng(4)
    x = rng.standard_normal(2000)
    assert find_delay(x, np.concatenate([np.zeros(7), x[:-7]])) == 7
    assert find_delay(x, np.concatenate([x[5:], np.zeros(5)])) == -5
    assert find_delay(x, -np.concatenate([np.zeros(3), x[:-3]])) == 3  # absolute correlation
    assert find_delay(np.zeros(10), x[:10]) == 0


def test_the_criteria_are_the_benchmarks_formulas():
    """S (sample std of the difference over the reference's) and P (peaks) on known signals."""
    t = np.arange(4096) / 1024.0
    base = np.column_stack([np.sin(2 * np.pi * t), np.cos(3 * t)])
    late = np.roll(base, 20, axis=0) * 1.1
    storeys = np.column_stack([base, 2 * base])
    criteria = marths_criteria(
        {
            'target_mm': base,
            'measured_mm': late,
            'estimate': base * 1.02,
            'numerical': base,
            'reference': base * 0.5,
            'numerical_storeys': storeys,
            'reference_storeys': storeys * 0.8,
        },
        rate_hz=1024.0,
    )
    assert criteria.j1_ms[0] == pytest.approx(20 / 1024 * 1000)
    assert criteria.j4_ms == criteria.j1_ms
    expected = np.std(late[:, 0] - base[:, 0], ddof=1) / np.std(base[:, 0], ddof=1) * 100
    assert criteria.j2_pct[0] == pytest.approx(expected, rel=1e-12)
    assert criteria.j5_pct == pytest.approx((2.0, 2.0), rel=1e-9)
    assert criteria.j6_pct == pytest.approx((2.0, 2.0), rel=1e-9)
    assert criteria.j7_pct == pytest.approx((104.0, 104.0), rel=1e-9)  # (1.02 - 0.5) / 0.5
    assert criteria.j8_pct == pytest.approx((25.0,) * 4, rel=1e-9)
    assert criteria.j10_pct == pytest.approx((25.0,) * 4, rel=1e-9)
    with pytest.raises(MarthsCriteriaError, match='reference: a component does not move'):
        marths_criteria(
            {
                'target_mm': base,
                'measured_mm': late,
                'estimate': base,
                'numerical': base,
                'reference': np.zeros_like(base),
                'numerical_storeys': storeys,
                'reference_storeys': storeys,
            },
            rate_hz=1024.0,
        )


def test_a_trials_signals_are_its_parts_stepped_in_the_benchmarks_order():
    """12 s of El Centro x 0.4, nominal, no compensation: the measured strokes are the plant's
    exact hold of the commands plus one noise sequence on both; the estimate is the benchmark's
    inverse of them; the numerical substructure is Newmark under the logged specimen forces;
    the reference is Newmark alone; the criteria are those of the logged signals."""
    from rths_msgs_py.models.marths_plant import NOMINAL

    spec = MarthsTrial(duration_s=12.0)
    result = run_marths_trial(
        spec, config_dir=CONFIG, data_dir=CONFIG.parent / 'data', keep_series=True
    )
    s = result.series
    assert s is not None
    steps = 12 * 1024
    assert s['target_mm'].shape == (steps, 2)
    np.testing.assert_array_equal(s['command_mm'], s['target_mm'])
    plant = NOMINAL.discretise(rate_hz=1024.0)
    state, clean = np.zeros(8), np.empty((steps, 2))
    for k in range(steps):
        clean[k] = plant.c @ state
        state = plant.a @ state + plant.b @ s['command_mm'][k]
    noise = s['measured_mm'] - clean
    np.testing.assert_allclose(noise[:, 0], noise[:, 1], rtol=0, atol=1e-12)
    assert np.std(noise[:, 0]) == pytest.approx(0.012394, rel=0.03)
    est_x, est_theta = MARTHS_COUPLER.benchmark_to_frame(s['measured_mm'] / 1000.0)
    np.testing.assert_allclose(
        s['estimate'], np.column_stack([1000 * est_x, est_theta]), rtol=1e-12
    )
    reference = marths_reference(CONFIG)
    numerical = marths_numerical(reference)
    accel = ground_motion_of(CONFIG.parent / 'data', steps)
    stepper = NewmarkAverageAcceleration(numerical, rate_hz=1024.0)
    x, th, th2 = (numerical.index(d) for d in ('5.Ux', '7.Ry', '6.Ry'))
    for k in range(steps):
        force = np.zeros(numerical.size)
        force[x], force[th], force[th2] = s['forces'][k]
        u = stepper.step(float(accel[k]), force)
    assert u[x] * 1000 == pytest.approx(s['numerical'][-1, 0], rel=1e-12)
    ref = NewmarkAverageAcceleration(reference, rate_hz=1024.0).response(accel)
    np.testing.assert_allclose(s['reference'][:, 0], 1000 * ref[:, x], rtol=0, atol=1e-12)
    assert result.criteria == marths_criteria(s, rate_hz=1024.0)
    assert result.criteria.j1_ms[0] > 10.0  # the uncompensated plant lags by tens of ms
    assert result.realisable


def test_the_test_bed_keeps_the_step_order_and_draws_one_noise_sequence():
    """Measure, then command, once per step; the noise drawn in blocks is the single draw's."""
    from rths_actuator_sim.multi_axial import NOISE_BLOCK, MarthsTestBed, TestBedError
    from rths_msgs_py.models.marths_plant import sensor_noise_std_mm

    bed = MarthsTestBed(coupler=MARTHS_COUPLER, rate_hz=1024.0, noise_seed=123)
    steps = NOISE_BLOCK + 10
    noise = np.empty(steps)
    for k in range(steps):
        m = bed.measure()
        noise[k] = m.strokes_mm[0] - m.clean_mm[0]
        assert m.strokes_mm[1] - m.clean_mm[1] == noise[k]
        bed.apply([0.0, 0.0])
    expected = np.random.default_rng(123).standard_normal(steps) * sensor_noise_std_mm(1024.0)
    np.testing.assert_allclose(noise, expected, rtol=0, atol=1e-15)
    assert bed.step_index == steps
    bed.measure()
    with pytest.raises(TestBedError, match='measured already'):
        bed.measure()
    with pytest.raises(TestBedError, match='a command per actuator expected \\(2\\)'):
        bed.apply([1.0])
    bed.apply([1.0, 2.0])
    with pytest.raises(TestBedError, match='a command before its measurement'):
        bed.apply([1.0, 2.0])
    with pytest.raises(TestBedError, match='trial'):
        MarthsTestBed(coupler=MARTHS_COUPLER, trial=0, rate_hz=1024.0, noise_seed=None)


def ground_motion_of(data_dir, steps):
    from rths_substructure.dynamics.partitioned import ground_motion

    record = data_dir / 'ground_motions' / 'vrths' / 'elcentro_accel_unscaled.csv'
    return ground_motion(record, scale=0.4, rate_hz=1024.0)[:steps]


@pytest.mark.slow
def test_rths_marths_writes_the_criteria_of_each_trial_and_the_nominal_figures(
    tmp_path, saved_figures
):
    """Two trials of 8 s: the CSV has each trial's J1-J10, the table the nominal trial's and
    the uncertain one's (its mean and worst); the figures plot the nominal trial's signals."""
    import csv

    out = tmp_path / 'out'
    data = CONFIG.parent / 'data'
    args = ['--trials', '2', '--duration', '8', '--workers', '1', '--config-dir', CONFIG]
    args += ['--data-dir', data]
    proc = run_rths('marths', *args, '--out', out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'trial 2/2: J1' in proc.stdout
    rows = list(csv.DictReader((out / 'marths.csv').open()))
    assert [row['trial'] for row in rows] == ['1', '2']
    nominal = run_marths_trial(
        MarthsTrial(duration_s=8.0),
        config_dir=CONFIG,
        data_dir=CONFIG.parent / 'data',
        keep_series=True,
    )
    assert float(rows[0]['J7_1']) == pytest.approx(nominal.criteria.j7_pct[0], rel=1e-12)
    assert rows[0]['J7_1'] != rows[1]['J7_1']  # the drawn plant and its own noise
    table = (out / 'marths.md').read_text()
    j2 = float(rows[1]['J2_2'])
    assert f'| J2 | act. 2 | {nominal.criteria.j2_pct[1]:.2f} | {j2:.2f} | {j2:.2f} |' in table
    tracking = saved_figures['actuator_tracking.png'][1]
    np.testing.assert_array_equal(
        tracking.lines['measured xa2'][1], nominal.series['measured_mm'][:, 1]
    )
    response = saved_figures['global_response.png'][0]
    np.testing.assert_array_equal(response.lines['reference'][1], nominal.series['reference'][:, 0])
    refused = run_rths('marths', '--trials', '0', '--out', out)
    assert refused.returncode == 2
    assert refused.stderr.strip() == 'error: --trials: must be at least 1'


# -- MIMO identification and the MIMO FIR --------------------------------------------------------


def _clean_records(count: int, seconds: float) -> list:
    """The nominal plant under uncorrelated white noise on both inputs, without sensor noise."""
    from rths_compensator.identification.mimo_arx import MimoRecord

    plant = NOMINAL.discretise(rate_hz=1024.0)
    records = []
    for i in range(count):
        u = np.random.default_rng(i).standard_normal((int(seconds * 1024), 2))
        x, y = np.zeros(8), np.empty_like(u)
        for k in range(u.shape[0]):
            y[k] = plant.c @ x
            x = plant.a @ x + plant.b @ u[k]
        records.append(MimoRecord(u=u, y=y, rate_hz=1024.0))
    return records


def test_the_mimo_arx_model_of_noiseless_data_is_the_plant():
    """Each output's denominator is the least common multiple of its row's (order 6: four real
    poles and the shared frame pair): from noiseless data the order-6 model is the plant's
    response to 1e-6, and BIC picks no order below 6."""
    from rths_compensator.identification.mimo_arx import identify_mimo

    records = _clean_records(3, 3.0)
    model, orders = identify_mimo(records[:2], records[2:], max_order=6)
    assert orders == {0: (6, 6), 1: (6, 6)}
    f = np.linspace(0.0, 100.0, 101)
    truth = NOMINAL.discretise(rate_hz=1024.0).frequency_response(f)
    assert _relative_gap(model.frequency_response(f), truth) < 1e-6
    assert model.is_stable()
    # the sampled plant's zero beyond -1 (relative degree three in column 2) is a transmission zero
    assert any(z.real < -1.0 and abs(z.imag) < 1e-6 for z in model.transmission_zeros())


def test_mimo_fits_in_worker_processes_are_the_fits_in_this_one(monkeypatch):
    from rths_compensator.identification.mimo_arx import identify_mimo

    records = _clean_records(3, 1.0)
    monkeypatch.setenv('RTHS_WORKERS', '1')
    alone = identify_mimo(records[:2], records[2:], max_order=3)
    monkeypatch.setenv('RTHS_WORKERS', '2')
    shared = identify_mimo(records[:2], records[2:], max_order=3)
    assert alone[1] == shared[1]
    for ours, theirs in zip((*alone[0].a, *alone[0].b), (*shared[0].a, *shared[0].b), strict=True):
        np.testing.assert_array_equal(ours, theirs)


def test_a_loaded_channel_is_its_entry_plus_the_others_coupling_moved_with_it():
    """``loaded_channel(i, moves)``: ``P_ii + sum_j moves_j P_ij`` over output i's denominator,
    to 1e-12 on the unit circle; moves of another length, or not 1 at the channel, refused."""
    from rths_compensator.identification.mimo_arx import (
        MimoArxModel,
        MimoIdentificationError,
    )
    from rths_msgs_py.models.arx import ArxModel

    rng = np.random.default_rng(8)
    model = MimoArxModel(
        a=(np.array([1.0, -1.2, 0.5]), np.array([1.0, -0.9])),
        b=(
            (np.r_[0.0, rng.standard_normal(3)], np.r_[0.0, rng.standard_normal(3)]),
            (np.r_[0.0, rng.standard_normal(2)], np.r_[0.0, rng.standard_normal(2)]),
        ),
        rate_hz=1024.0,
    )
    f = np.linspace(0.0, 512.0, 257)
    p = model.frequency_response(f)
    for i, moves in ((0, (1.0, 1.92)), (1, (0.52, 1.0))):
        a, b = model.loaded_channel(i, moves)
        loaded = ArxModel(a=a, b=b[1:], rate_hz=1024.0, delay_steps=1).frequency_response(f)
        want = p[:, i, i] + moves[1 - i] * p[:, i, 1 - i]
        np.testing.assert_allclose(loaded, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
    # one state space, each output's row in observer form: the same responses
    space = model.as_state_space()
    np.testing.assert_allclose(space.frequency_response(f), p, rtol=0, atol=1e-12 * np.abs(p).max())
    u = rng.standard_normal((500, 2))
    x, y = np.zeros(space.a.shape[0]), np.empty((500, 2))
    for k in range(500):
        y[k] = space.c @ x
        x = space.a @ x + space.b @ u[k]
    np.testing.assert_allclose(y, model.simulate(u), rtol=0, atol=1e-12 * np.abs(y).max())
    from rths_actuator_sim.multi_axial import MarthsTestBed, TestBedError

    with pytest.raises(TestBedError, match='plant: 2 commands to 2 strokes at 1024 Hz; the setup'):
        MarthsTestBed(coupler=MARTHS_COUPLER, rate_hz=2048.0, noise_seed=None, plant=space)
    feedthrough = MimoArxModel(a=model.a, b=((np.r_[1.0, 0.5], *model.b[0][1:]), model.b[1]),
                               rate_hz=1024.0)  # fmt: skip
    with pytest.raises(MimoIdentificationError, match='each B_ij with 0'):
        feedthrough.as_state_space()
    with pytest.raises(MimoIdentificationError, match='1 at the channel'):
        model.loaded_channel(0, (0.5, 1.0))
    with pytest.raises(MimoIdentificationError, match='2 finite numbers'):
        model.loaded_channel(0, (1.0, 2.0, 3.0))


def test_the_records_motion_ratios_are_the_reference_frames_strokes_fitted():
    """``record_motion_ratios``: the least-squares factor of one actuator's target stroke on the
    other's, from the reference frame's response (the whole frame, linear) through the exact
    kinematics; the same as the strokes of the reference stepped beside a trial's numerical
    substructure, to 1e-12."""
    spec = MarthsTrial(duration_s=10.0)
    data = CONFIG.parent / 'data'
    ratios = record_motion_ratios(spec, config_dir=CONFIG, data_dir=data)
    trial = run_marths_trial(spec, config_dir=CONFIG, data_dir=data, keep_series=True)
    assert trial.series is not None
    reference = trial.series['reference']  # x (mm) and theta as the benchmark names them
    coupler = marths_setup(CONFIG)
    strokes = coupler.to_actuators(reference[:, 0] / 1000.0, reference[:, 1])
    np.testing.assert_array_equal(np.diag(ratios), [1.0, 1.0])
    for i, j in ((0, 1), (1, 0)):
        fitted = strokes[:, j] @ strokes[:, i] / (strokes[:, i] @ strokes[:, i])
        assert ratios[i, j] == pytest.approx(fitted, rel=1e-12)
    assert 1.5 < ratios[0, 1] < 2.5  # the rotation moves actuator 2 further (1.92)
    assert ratios[0, 1] * ratios[1, 0] < 1.0  # the strokes are not proportional


def test_the_mimo_fir_on_the_true_plant_is_the_identity_below_fc():
    """200 taps, fc 20 Hz, the stopband weight 1e-6: P G = I exactly at DC, within 2e-3 on
    0-20 Hz; the loop's gain above fc stays below 5; each entry's noise gain is the variance of
    its command under unit white noise on its target alone."""
    from rths_compensator.design.mimo_fir import MimoFirFilter, design_mimo_fir

    plant = NOMINAL.discretise(rate_hz=1024.0)
    design = design_mimo_fir(
        plant.frequency_response, n_taps=200, fc_hz=20.0, rate_hz=1024.0, stopband_weight=1e-6
    )
    f = np.linspace(0.0, 20.0, 81)
    loop = np.einsum('fij,fjk->fik', plant.frequency_response(f), design.frequency_response(f))
    np.testing.assert_allclose(loop[0], np.eye(2), atol=1e-10)
    assert np.max(np.abs(loop - np.eye(2))) < 2e-3
    high = np.linspace(20.0, 512.0, 200)
    above = np.einsum(
        'fij,fjk->fik', plant.frequency_response(high), design.frequency_response(high)
    )
    assert np.max(np.abs(above)) < 5.0
    # the filter is the design's convolution
    targets = np.random.default_rng(2).standard_normal((300, 2))
    fir = MimoFirFilter(design)
    commands = np.array([fir.step(t) for t in targets])
    expected = sum(
        np.vstack([np.zeros((k, 2)), targets[: 300 - k]]) @ design.taps[k].T for k in range(200)
    )
    np.testing.assert_allclose(commands, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
    whole = MimoFirFilter.commands(design, targets)  # the record at once: the same commands
    np.testing.assert_allclose(whole, commands, rtol=0, atol=1e-12 * np.max(np.abs(commands)))
    # the noise gains: each command's variance under unit white noise on one target alone
    gains = design.noise_gains
    assert gains.shape == (2, 2)
    assert abs(gains[0, 1] - gains[1, 0]) > 0.1 * gains.max()  # the entries are told apart
    noise = np.random.default_rng(3).standard_normal(40000)
    for j in range(2):
        alone = np.zeros((noise.size, 2))
        alone[:, j] = noise
        spread = np.var(MimoFirFilter.commands(design, alone)[200:], axis=0)
        np.testing.assert_allclose(spread, gains[:, j], rtol=0.03)


@pytest.mark.slow
def test_the_mimo_fir_from_the_identified_model_tracks_at_the_noise_floor():
    """The nominal trial, El Centro x 0.4, the MIMO FIR designed on the model identified with
    the benchmark's sensor noise (200 taps, fc 20 Hz, weight 1e-4): J1 = 0 ms on both
    actuators and J2 within 1.15 times the noise floor (1.05 and 1.04 measured)."""
    from rths_compensator.design.mimo_fir import MimoFirFilter

    nominal = MarthsTrial()
    design, said = identified_mimo_fir(nominal, n_taps=200, fc_hz=20.0, stopband_weight=1e-4)
    assert said[0].startswith('identified 2x2 model: orders')
    assert said[1] == (
        'transmission zeros outside the unit circle, against the data (excited to 128 Hz): '
        '|z| 2.77 at 512.0 Hz (beyond the band), |z| 1.73 at 139.7 Hz (beyond the band), '
        '|z| 1.73 at 139.7 Hz (beyond the band)'
    )
    assert said[2].endswith(
        "transmission zeros outside the unit circle: none below fc, none in the data's band "
        '(to 128 Hz), 3 beyond it'
    )
    result = run_marths_trial(
        nominal,
        config_dir=CONFIG,
        data_dir=CONFIG.parent / 'data',
        compensator=lambda: MimoFirFilter(design),
        keep_series=True,
    )
    assert result.criteria.j1_ms == (0.0, 0.0)
    floor = noise_floor_j2(result)
    assert floor[0] == pytest.approx(2.58, abs=0.05)
    for j2, noise in zip(result.criteria.j2_pct, floor, strict=True):
        assert noise < j2 < 1.15 * noise
    assert result.realisable


def test_a_robust_mimo_fir_serves_the_drawn_plants_better_than_the_nominal_one():
    """Designed on the true nominal plant and 10 draws of the uncertainty, the FIR's mean
    |P G - I| below fc over 10 other draws is below the nominal design's; on the nominal plant
    it is worse (what the robustness costs)."""
    from rths_compensator.design.mimo_fir import design_mimo_fir

    rate = 1024.0
    nominal = NOMINAL.discretise(rate_hz=rate)
    drawn = [trial_plant(t, seed=31).discretise(rate_hz=rate) for t in range(2, 12)]
    others = [trial_plant(t, seed=32).discretise(rate_hz=rate) for t in range(2, 12)]
    common = {'n_taps': 120, 'fc_hz': 20.0, 'rate_hz': rate, 'stopband_weight': 1e-4}
    plain = design_mimo_fir(nominal.frequency_response, **common)
    robust = design_mimo_fir(
        nominal.frequency_response, members=[d.frequency_response for d in drawn], **common
    )
    f = np.linspace(0.0, 20.0, 41)

    def error(design, plant):
        loop = np.einsum('fij,fjk->fik', plant.frequency_response(f), design.frequency_response(f))
        return float(np.sqrt(np.mean(np.abs(loop - np.eye(2)) ** 2)))

    assert np.mean([error(robust, p) for p in others]) < np.mean([error(plain, p) for p in others])
    assert error(robust, nominal) > error(plain, nominal)


def test_the_setup_is_data_the_benchmarks_coupler_and_a_bad_file_names_its_field(tmp_path):
    """``config/marths/setup.yaml`` is the facts sheet's coupler; the trial runs on the file's
    geometry (another file, other strokes for the same pose); bad fields are named."""
    import shutil

    from rths_msgs_py.models.coupler import read_setup

    assert read_setup(CONFIG / 'marths' / 'setup.yaml') == MARTHS_COUPLER
    other = tmp_path / 'config'
    shutil.copytree(CONFIG / 'marths', other / 'marths')
    (other / 'marths' / 'setup.yaml').write_text(
        'setup:\n  type: rigid_coupler\n  attachments_m: [[0.2667, -0.2], [0.2667, 0.2]]\n'
    )
    spec = MarthsTrial(duration_s=8.0, noise=False)
    data = CONFIG.parent / 'data'
    base = run_marths_trial(spec, config_dir=CONFIG, data_dir=data, keep_series=True)
    wide = run_marths_trial(spec, config_dir=other, data_dir=data, keep_series=True)
    assert base.series is not None
    assert wide.series is not None
    k = int(np.argmax(np.abs(base.series['numerical'][:, 1])))  # the largest rotation
    split = np.diff(base.series['target_mm'][k])[0], np.diff(wide.series['target_mm'][k])[0]
    assert abs(split[1]) > 1.4 * abs(split[0]) > 0  # the strokes differ by 2 yv theta
    bad = tmp_path / 'bad.yaml'
    for text, field in (
        ('setup:\n  type: hinge\n', 'setup.type'),
        ('setup:\n  type: rigid_coupler\n  attachments_m: [[0.2, x], [0.2, 0.1]]\n',
         r'setup.attachments_m\[0\]'),
        ('setup:\n  type: rigid_coupler\n  attachments_m: [[0.2, 0.1], [0.3, 0.1]]\n',
         'setup.attachments_m: the attachments are at one height'),
    ):  # fmt: skip
        bad.write_text(text)
        with pytest.raises(CouplerError, match=field):
            read_setup(bad)


def test_a_labs_own_structure_file_gives_the_same_structure_with_its_own_damping(tmp_path):
    """``structure.yaml`` names the matrices: the benchmark's with Rayleigh damping is the
    reference; the same K and M with that damping written as C.csv is the same structure;
    bad fields are named."""
    import shutil

    from rths_substructure.dynamics.fe_structure import FeModelError, load_fe_structure

    reference = marths_reference(CONFIG)
    lab = tmp_path / 'lab'
    shutil.copytree(CONFIG / 'marths', lab)
    np.savetxt(lab / 'C.csv', reference.damping, delimiter=',', fmt='%.17g')
    (lab / 'mine.yaml').write_text(
        'structure:\n  stiffness: reference_K.csv\n  mass: reference_M.csv\n'
        '  damping: {file: C.csv}\n  joints: joint_dofs.csv\n  ground: Ux\n'
    )
    mine = load_fe_structure(lab / 'mine.yaml')
    assert mine.labels == reference.labels
    np.testing.assert_array_equal(mine.influence, reference.influence)
    np.testing.assert_allclose(mine.damping, reference.damping, rtol=1e-15)
    np.testing.assert_allclose(
        mine.natural_frequencies_rad_s()[:3], [14.3964, 80.0981, 165.1242], rtol=1e-5
    )
    for text, field in (
        ('structure:\n  stiffness: reference_K.csv\n  mass: reference_M.csv\n'
         '  damping: {}\n  joints: joint_dofs.csv\n  ground: Ux\n', 'structure.damping'),
        ('structure:\n  stiffness: reference_K.csv\n  mass: reference_M.csv\n'
         '  damping: {rayleigh: {omega_i_rad_s: 13.5, omega_j_rad_s: 165, zeta: -1}}\n'
         '  joints: joint_dofs.csv\n  ground: Ux\n', 'structure.damping.rayleigh.zeta'),
        ('structure:\n  stiffness: nothere.csv\n', 'nothere.csv: no such matrix file'),
        ('structure:\n  stiffness: reference_K.csv\n  mass: reference_M.csv\n'
         '  damping: {file: C.csv}\n  joints: joint_dofs.csv\n  ground: X\n',
         'structure.ground: must be one of'),
    ):  # fmt: skip
        (lab / 'bad.yaml').write_text(text)
        with pytest.raises(FeModelError, match=field):
            load_fe_structure(lab / 'bad.yaml')


def test_a_mimo_fir_design_file_round_trips_and_a_bad_one_names_its_field(tmp_path):
    from rths_compensator.design.mimo_fir import (
        MimoFirError,
        design_mimo_fir,
        read_mimo_design,
        write_mimo_design,
    )

    plant = NOMINAL.discretise(rate_hz=1024.0)
    design = design_mimo_fir(plant.frequency_response, n_taps=16, fc_hz=15.0, rate_hz=1024.0)
    path = tmp_path / 'mimo_fir.yaml'
    write_mimo_design(path, design)
    back = read_mimo_design(path, rate_hz=1024.0, channels=2)
    np.testing.assert_array_equal(back.taps, design.taps)
    assert (back.fc_hz, back.passband_error) == (design.fc_hz, design.passband_error)
    with pytest.raises(MimoFirError, match='rate_hz: designed for 1024 Hz, the loop runs at 2048'):
        read_mimo_design(path, rate_hz=2048.0)
    with pytest.raises(MimoFirError, match='taps: 2 channels, the test has 3 actuators'):
        read_mimo_design(path, rate_hz=1024.0, channels=3)
    doc = yaml.safe_load(path.read_text())
    for change, expected in (
        ({'type': 'fir'}, "type: expected 'mimo_fir'"),
        ({'taps': [[[1.0, 2.0]]]}, 'taps: expected a list of square matrices, got shape'),
        ({'taps': [[[1.0, 'x'], [0.0, 1.0]]]}, 'taps: expected a list of square matrices'),
        ({'fc_hz': 'high'}, "fc_hz: expected a number, got 'high'"),
    ):
        (tmp_path / 'bad.yaml').write_text(yaml.safe_dump(doc | change))
        with pytest.raises(MimoFirError, match=expected):
            read_mimo_design(tmp_path / 'bad.yaml', rate_hz=1024.0)
    with pytest.raises(MimoFirError, match='no such file'):
        read_mimo_design(tmp_path / 'none.yaml', rate_hz=1024.0)


def test_a_marths_experiment_is_checked_across_its_nodes_before_it_runs(tmp_path):
    """The test bed only with the maRTHS substructure, one setup, one channel count, no SISO
    type on two actuators: each refused before a process starts, the field named."""
    from rths_substructure.experiment.config import ExperimentError, load_experiment
    from rths_substructure.studies.marths_graph import marths_experiment

    doc = marths_experiment(
        MarthsTrial(duration_s=6.0), config_dir=CONFIG, data_dir=CONFIG.parent / 'data',
        design_file=None,
    )  # fmt: skip
    path = tmp_path / 'marths.yaml'
    path.write_text(yaml.safe_dump(doc))
    experiment = load_experiment(path)
    assert experiment.plan.steps == 6 * 1024
    with pytest.raises(ExperimentError, match='plant: marths is a multi-axial test bed'):
        _ = experiment.actuator
    with pytest.raises(ExperimentError, match='rths marths --graph'):
        experiment.run_in_process()

    def refused(change, expected):
        changed = yaml.safe_load(yaml.safe_dump(doc))
        change(changed)
        path.write_text(yaml.safe_dump(changed))
        with pytest.raises(ExperimentError, match=expected):
            load_experiment(path)

    def signal_mode(d):
        d['substructure']['ros__parameters'] = {'mode': 'signal'}

    def one_channel(d):
        d['compensator']['ros__parameters']['channels'] = 1

    def siso_type(d):
        d['compensator']['ros__parameters']['type'] = 'fir'

    def other_setup(d):
        other = tmp_path / 'setup.yaml'
        other.write_text(
            yaml.safe_dump({'setup': {'type': 'rigid_coupler',
                                      'attachments_m': [[0.5, 0.1], [0.5, -0.1]]}})
        )  # fmt: skip
        d['actuator_sim']['ros__parameters']['marths']['setup_file'] = str(other)

    def no_structure(d):
        d['substructure']['ros__parameters']['marths']['structure_file'] = ''

    refused(signal_mode, 'actuator_sim.plant: a maRTHS test')
    refused(one_channel, 'compensator.channels: the test has 2 actuator')
    refused(siso_type, 'compensator.type: fir compensates one actuator')
    refused(other_setup, 'actuator_sim.marths.setup_file: another setup')
    refused(no_structure, 'substructure.marths.structure_file: required in marths mode')


@pytest.mark.slow
def test_rths_benchmark_marths_is_rths_marths(tmp_path):
    """The benchmark by its name (``rths benchmark marths``): the same arguments, the same table."""
    args = ('--trials', '1', '--duration', '6')
    named = run_rths('benchmark', 'marths', *args, '--out', tmp_path / 'named')
    assert named.returncode == 0, named.stdout + named.stderr
    plain = run_rths('marths', *args, '--out', tmp_path / 'plain')
    assert plain.returncode == 0, plain.stdout + plain.stderr
    table = (tmp_path / 'named' / 'marths.csv').read_text()
    assert table == (tmp_path / 'plain' / 'marths.csv').read_text()
    assert table.count('\n') == 2  # the header and trial 1
    usage = run_rths('benchmark', 'vrths', '--help', subprocess_=True)
    assert usage.returncode == 0
    assert 'usage: rths benchmark vrths' in usage.stdout


@pytest.mark.slow
def test_the_command_noise_a_mimo_fir_costs_is_what_its_trial_carries_above_fc():
    """The sensor noise's share of the commands (the trial run again without it): nearly all
    of the MIMO FIR's command content above fc, hundreds of times the share without
    compensation there, and the same on a drawn plant (the noise's path is the loop's)."""
    from rths_compensator.design.mimo_fir import MimoFirFilter, design_mimo_fir
    from rths_substructure.analysis.results import rms_above
    from rths_substructure.studies.marths import (
        expected_command_noise,
        identify_nominal,
        run_marths_trial,
    )

    nominal = trial_plant(1, seed=1).discretise(rate_hz=1024.0)
    design = design_mimo_fir(
        nominal.frequency_response, n_taps=48, fc_hz=20.0, rate_hz=1024.0, stopband_weight=1e-4
    )

    def fir():
        return MimoFirFilter(design)

    def share(trial, compensator):
        return expected_command_noise(
            MarthsTrial(trial=trial, seed=1, duration_s=6.0),
            compensator=compensator,
            above_hz=20.0,
            config_dir=CONFIG,
            data_dir=CONFIG.parent / 'data',
        )

    nominal_share, none_share, drawn_share = share(1, fir), share(1, None), share(2, fir)

    def commands(noise):
        result = run_marths_trial(
            MarthsTrial(trial=1, seed=1, duration_s=6.0, noise=noise),
            config_dir=CONFIG,
            data_dir=CONFIG.parent / 'data',
            compensator=fir,
            keep_series=True,
        )
        assert result.series is not None
        return result.series['command_mm']

    noisy, clean = commands(True), commands(False)
    for j in range(2):
        above = [rms_above(c[:, j], rate_hz=1024.0, above_hz=20.0) for c in (noisy, clean)]
        # the noise and the test's own content above fc are uncorrelated: their powers add
        assert nominal_share.rms_above_mm[j] ** 2 + above[1] ** 2 == pytest.approx(
            above[0] ** 2, rel=0.01
        )
        assert nominal_share.rms_above_mm[j] > above[1]  # above fc the command is mostly noise
        assert nominal_share.rms_above_mm[j] <= nominal_share.rms_mm[j]
        assert nominal_share.rms_above_mm[j] > 30.0 * none_share.rms_above_mm[j]
        assert drawn_share.rms_above_mm[j] == pytest.approx(nominal_share.rms_above_mm[j], rel=0.1)
    assert 'um above 20 Hz' in nominal_share.line()
    # predicted before the test: a design on the identified 2x2 model, the trial run on the
    # model as the plant, against what the trial's own plant gives
    model, _said = identify_nominal(MarthsTrial())
    on_model = design_mimo_fir(
        model.frequency_response, n_taps=48, fc_hz=20.0, rate_hz=1024.0, stopband_weight=1e-4
    )

    def predicted_fir():
        return MimoFirFilter(on_model)

    trial = MarthsTrial(trial=1, seed=1, duration_s=6.0)
    common = {'above_hz': 20.0, 'config_dir': CONFIG, 'data_dir': CONFIG.parent / 'data'}
    predicted = expected_command_noise(trial, compensator=predicted_fir, model=model, **common)
    measured = expected_command_noise(trial, compensator=predicted_fir, **common)
    assert predicted.line().startswith('command noise on the identified 2x2 model')
    for j in range(2):  # 21.5 / 11.3 against 21.5 / 10.9 um on 10 s with 200 taps
        assert predicted.rms_above_mm[j] == pytest.approx(measured.rms_above_mm[j], rel=0.1)
        assert predicted.rms_above_mm[j] != measured.rms_above_mm[j]  # another plant


def test_a_trial_whose_loop_diverges_is_refused_with_its_step():
    """Commands that pull the two actuators apart (a compensator of gain +-1e4): the coupler
    cannot turn that far, and the trial stops with the step, not a traceback."""
    from rths_substructure.studies.marths import MarthsError

    class PullingApart:
        def step(self, target, measured):
            del measured
            return np.asarray(target) * np.array([1e4, -1e4])

    with pytest.raises(MarthsError, match=r'trial 1 \(elcentro\): step \d+: strokes: the two'):
        run_marths_trial(
            MarthsTrial(duration_s=6.0),
            config_dir=CONFIG,
            data_dir=CONFIG.parent / 'data',
            compensator=PullingApart,
        )
