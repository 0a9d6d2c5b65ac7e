"""A multi-actuator compensator switched while a test runs: no bump, the new FIR warm."""

from __future__ import annotations

import numpy as np
import pytest

from rths_compensator.design.mimo_fir import (
    MimoFirDesign,
    MimoFirError,
    MimoFirFilter,
    design_mimo_fir,
    write_mimo_design,
)
from rths_compensator.parameters import channel_design_from_parameters
from rths_compensator.runtime.channel_switching import (
    ChannelDesign,
    ChannelSwitchingCompensator,
    Decentralised,
)
from rths_compensator.runtime.switching import blend_weight
from rths_msgs_py.models.marths_plant import trial_plant

NONE = ChannelDesign(mimo=None, summary={'type': 'none'})


@pytest.fixture(scope='module')
def design() -> MimoFirDesign:
    nominal = trial_plant(1, seed=1).discretise(rate_hz=1024.0)
    return design_mimo_fir(nominal.frequency_response, n_taps=24, fc_hz=20.0, rate_hz=1024.0)


def _targets(steps: int) -> np.ndarray:
    t = np.arange(steps) / 1024.0
    return np.column_stack([np.sin(2 * np.pi * 1.3 * t), 0.4 * np.sin(2 * np.pi * 2.9 * t + 1)])


def _run(compensator, targets, *, requests):
    out, events = [], []
    for k, x in enumerate(targets):
        if k in requests:
            compensator.request(requests[k])
        y, event = compensator.step(x)
        out.append(y)
        if event is not None:
            events.append(event)
    return np.array(out), events


def test_prime_gives_the_state_of_having_run_over_the_targets(design):
    targets = _targets(300)
    stepped = MimoFirFilter(design)
    for x in targets[:200]:
        stepped.step(x)
    primed = MimoFirFilter(design)
    primed.prime(targets[:200])
    for x in targets[200:]:
        np.testing.assert_allclose(primed.step(x), stepped.step(x), rtol=0, atol=1e-12)


def test_a_switch_to_the_mimo_fir_keeps_the_command_then_fades_to_the_warm_filter(design):
    targets = _targets(3000)
    blend = 50
    compensator = ChannelSwitchingCompensator(
        NONE, channels=2, history_steps=100, blend_steps=blend
    )
    fir = ChannelDesign(mimo=design, summary={'type': 'mimo_fir'})
    out, events = _run(compensator, targets, requests={1000: fir})
    from_rest = MimoFirFilter.commands(design, targets)
    scale = np.max(np.abs(from_rest))
    np.testing.assert_allclose(out[:1001], targets[:1001], rtol=0, atol=1e-12)  # no bump
    offset = targets[1000] - from_rest[1000]
    for k in range(blend):  # the difference faded out by the raised cosine
        expected = from_rest[1000 + k] + offset * blend_weight(k, blend)
        np.testing.assert_allclose(out[1000 + k], expected, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(out[1000 + blend :], from_rest[1000 + blend :], atol=1e-12 * scale)
    assert [(e.step, e.old['type'], e.new['type']) for e in events] == [(1000, 'none', 'mimo_fir')]
    assert events[0].offset == pytest.approx(np.max(np.abs(offset)), rel=1e-12)
    assert compensator.design is fir


def test_a_switch_early_in_the_test_is_exact_from_rest_and_back_to_none_passes_the_targets(design):
    targets = _targets(600)
    compensator = ChannelSwitchingCompensator(NONE, channels=2, history_steps=4096, blend_steps=0)
    fir = ChannelDesign(mimo=design, summary={'type': 'mimo_fir'})
    out, events = _run(compensator, targets, requests={10: fir, 400: NONE})
    from_rest = MimoFirFilter.commands(design, targets)
    # switched at step 10, fewer targets than taps: the FIR is the one run from rest
    np.testing.assert_allclose(out[10:400], from_rest[10:400], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[400:], targets[400:], rtol=0, atol=0)
    assert [e.step for e in events] == [10, 400]


def test_a_request_for_the_running_filter_is_no_switch(design):
    fir = ChannelDesign(mimo=design, summary={'type': 'mimo_fir'})
    compensator = ChannelSwitchingCompensator(fir, channels=2)
    same_taps = ChannelDesign(mimo=design, summary={'type': 'mimo_fir', 'design_file': 'b'})
    assert compensator.request(same_taps) is False
    assert compensator.switching_pending is False
    assert compensator.request(NONE) is True
    assert compensator.request(fir) is False  # the later request drops the pending switch
    assert compensator.switching_pending is False


def test_a_design_file_above_the_gain_limit_is_refused_with_its_peak(design, tmp_path):
    path = tmp_path / 'mimo_fir.yaml'
    write_mimo_design(path, design)
    peak, at_hz = design.peak_gain()
    gains = np.linalg.norm(design.frequency_response(np.linspace(0, 512, 4097)), ord=2, axis=(1, 2))
    assert peak == pytest.approx(gains.max(), rel=1e-3)  # on the finer grid, at least as high
    assert peak >= gains.max()
    given = {'channels': 2, 'loop_rate_hz': 1024.0, 'mimo.design_file': str(path)}
    limit = 0.5 * peak
    with pytest.raises(
        MimoFirError, match=f'reaches {peak:.4g} at {at_hz:.4g} Hz, above gain_limit'
    ):
        channel_design_from_parameters({**given, 'gain_limit': limit})
    accepted = channel_design_from_parameters({**given, 'gain_limit': 0.0})  # 0: no limit
    assert accepted.summary == {
        'type': 'mimo_fir',
        'channels': 2,
        'design_file': str(path),
        'n_taps': 24,
        'fc_hz': 20.0,
    }
    assert channel_design_from_parameters({'channels': 2, 'loop_rate_hz': 1024.0}).mimo is None


def _extrapolation_designs(delays=(0.01, 0.02)):
    from rths_compensator.registry import CompensatorSpec, build_design

    return tuple(
        build_design(
            CompensatorSpec.of('extrapolation', **{'extrapolation.delay_s': d}), rate_hz=1024.0
        )
        for d in delays
    )


def test_a_switch_to_decentralised_designs_runs_each_warm_on_its_own_target():
    designs = _extrapolation_designs()
    targets = _targets(2000)
    compensator = ChannelSwitchingCompensator(NONE, channels=2, blend_steps=40)
    decentralised = ChannelDesign(siso=designs, summary={'type': 'decentralised'})
    out, events = _run(compensator, targets, requests={700: decentralised})
    alone = Decentralised(designs)
    from_rest = np.array([alone.step(x) for x in targets])
    np.testing.assert_allclose(out[:701], targets[:701], rtol=0, atol=1e-15)  # no bump
    np.testing.assert_allclose(out[740:], from_rest[740:], rtol=0, atol=1e-12)
    assert not np.allclose(from_rest[:, 0], from_rest[:, 1])  # each channel its own design
    assert [e.step for e in events] == [700]
    same = ChannelDesign(siso=_extrapolation_designs(), summary={'type': 'decentralised'})
    assert compensator.request(same) is False  # the same filters: no switch
    other = ChannelDesign(siso=_extrapolation_designs((0.01, 0.03)))
    assert compensator.request(other) is True


def test_a_decentralised_design_file_is_read_back_and_its_faults_named(tmp_path):
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_compensator.design.decentralised import (
        read_decentralised_design,
        write_decentralised_design,
    )

    designs = _extrapolation_designs()
    path = tmp_path / 'decentralised.yaml'
    write_decentralised_design(path, designs)
    back = read_decentralised_design(path, rate_hz=1024.0, channels=2)
    for got, want in zip(back, designs, strict=True):
        np.testing.assert_array_equal(got.num, want.num)
        np.testing.assert_array_equal(got.den, want.den)
    given = {'channels': 2, 'loop_rate_hz': 1024.0, 'mimo.design_file': str(path)}
    summary = channel_design_from_parameters(given).summary
    assert summary['type'] == 'decentralised'
    assert summary['channel_types'] == ['extrapolation', 'extrapolation']
    with pytest.raises(CompensatorError, match='designs: 2 channels, the test has 3 actuators'):
        read_decentralised_design(path, rate_hz=1024.0, channels=3)
    with pytest.raises(CompensatorError, match='designed for 1024 Hz, the loop runs at 2048 Hz'):
        read_decentralised_design(path, rate_hz=2048.0, channels=2)
    (tmp_path / 'decentralised_channel_2.yaml').unlink()
    with pytest.raises(CompensatorError, match='designs: channel 2: design_file: no such file'):
        read_decentralised_design(path, rate_hz=1024.0, channels=2)


def test_a_decentralised_file_carries_adaptive_types_by_their_parameters(tmp_path):
    """An adaptive design (which a design file cannot carry) is written as its type and
    parameters and built again when read: the node's running channels adapt on each stroke
    as fresh ones do; a feedforward neighbour keeps its design file."""
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_compensator.design.decentralised import (
        read_decentralised_design,
        write_decentralised_design,
    )
    from rths_compensator.registry import CompensatorSpec, build_design
    from rths_compensator.runtime.channel_switching import running_filter
    from rths_compensator.runtime.compensator import Compensator

    adaptive = build_design(CompensatorSpec.of('ats', **{'ats.window_s': 0.5}), rate_hz=1024.0)
    feedforward = _extrapolation_designs()[0]
    path = tmp_path / 'decentralised.yaml'
    write_decentralised_design(path, [feedforward, adaptive])
    text = path.read_text()
    assert 'decentralised_channel_1.yaml' in text
    assert 'decentralised_channel_2.yaml' not in text
    given = {'channels': 2, 'loop_rate_hz': 1024.0, 'mimo.design_file': str(path)}
    design = channel_design_from_parameters(given)
    assert design.needs_measurement
    assert design.summary['channel_types'] == ['extrapolation', 'ats']
    assert design.siso[1].parameters['ats.window_s'] == 0.5
    rng = np.random.default_rng(4)
    targets = np.cumsum(rng.standard_normal((2048, 2)), axis=0) * 1e-4
    strokes = np.vstack([np.zeros((3, 2)), targets[:-3]])  # a lag of 3 steps
    running = running_filter(design)
    fresh = [Compensator(feedforward), Compensator(adaptive)]
    for t, m in zip(targets, strokes, strict=True):
        got = running.step(t, m)
        want = [c.step(float(x), float(y)) for c, x, y in zip(fresh, t, m, strict=True)]
        np.testing.assert_array_equal(got, want)
    start = Compensator(adaptive).law
    assert fresh[1].law is not None
    assert start is not None
    assert fresh[1].law.coefficients != start.coefficients  # it adapted
    # read again, the adaptive channels are a new design: a switch to it starts them again
    again = channel_design_from_parameters(given)
    assert not again.same_filter(design)
    assert design.same_filter(design)
    with pytest.raises(CompensatorError, match='channel 2: type ats is built when read'):
        read_decentralised_design(path, rate_hz=1024.0, channels=2)
    path.write_text(text.replace('ats.window_s', 'ats.window'))
    with pytest.raises(CompensatorError, match='channel 2: .*ats.window'):
        channel_design_from_parameters(given)


def test_a_rodeac_design_file_runs_the_loops_in_mm_on_strokes_in_m(tmp_path):
    from rths_compensator.compensators.rodeac_channels import (
        Rodeac,
        RodeacDesign,
        read_rodeac_design,
        write_rodeac_design,
    )
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_substructure.studies.marths_rodeac import benchmark_rodeac

    from helpers import CONFIG

    calibration = benchmark_rodeac(CONFIG)
    path = tmp_path / 'rodeac.yaml'
    write_rodeac_design(path, RodeacDesign(calibration=calibration, rate_hz=1024.0))
    back = read_rodeac_design(path, rate_hz=1024.0, channels=2)
    assert back.calibration == calibration
    assert back.mimo is None
    # on strokes in m, the loops in mm: the commands of the loops run in mm, in m
    targets = 1e-3 * _targets(2048)
    strokes = np.r_[np.zeros((1, 2)), 0.8 * targets[:-1]]  # a lagging, smaller actuator
    in_m = back.running()
    in_mm = Rodeac(calibration, 1024.0)
    for x, m in zip(targets, strokes, strict=True):
        np.testing.assert_allclose(
            in_m.step(x, m), 1e-3 * in_mm.step(1e3 * x, 1e3 * m), rtol=1e-9, atol=1e-15
        )
    given = {'channels': 2, 'loop_rate_hz': 1024.0, 'mimo.design_file': str(path)}
    design = channel_design_from_parameters(given)
    assert design.needs_measurement
    assert design.summary['type'] == 'rodeac'
    peak = calibration.start_gain()
    assert 1.0 < peak < 1000.0
    with pytest.raises(CompensatorError, match=f'start gain reaches {peak:.4g}, above gain_limit'):
        channel_design_from_parameters({**given, 'gain_limit': 0.5 * peak})
    with pytest.raises(CompensatorError, match='designed for 1024 Hz, the loop runs at 2048 Hz'):
        read_rodeac_design(path, rate_hz=2048.0, channels=2)
    with pytest.raises(CompensatorError, match=r'actuators: expected a list of 3'):
        read_rodeac_design(path, rate_hz=1024.0, channels=3)
    broken = path.read_text().replace('units: mm', 'units: m')
    (tmp_path / 'broken.yaml').write_text(broken)
    with pytest.raises(CompensatorError, match="units: RoDeAC's loops are calibrated in mm"):
        read_rodeac_design(tmp_path / 'broken.yaml', rate_hz=1024.0, channels=2)


def test_a_decentralised_channel_refuses_the_adaptive_firs_re_identification(tmp_path):
    """The adaptive FIR re-identifies its plant in one actuator's node; a decentralised channel
    would run it as a fixed FIR, so it is refused by name wherever it is given: in writing the
    file and in running the channels."""
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_compensator.design.decentralised import write_decentralised_design
    from rths_compensator.registry import CompensatorSpec, build_design
    from rths_compensator.runtime.channel_switching import Decentralised

    from helpers import CONFIG

    model = CONFIG / 'vrths' / 'transfer_system_1024_tick.yaml'
    retuned = build_design(
        CompensatorSpec.of(
            'fir', model_file=str(model), n_taps=200, fc_hz=32.0, epsilon=0.01,
            adapt_interval_s=2.0,
        ),
        rate_hz=1024.0,
    )  # fmt: skip
    assert retuned.retuning is not None
    designs = [_extrapolation_designs()[0], retuned]
    with pytest.raises(CompensatorError, match='channel 2: fir re-identifies its plant'):
        write_decentralised_design(tmp_path / 'decentralised.yaml', designs)
    assert not (tmp_path / 'decentralised.yaml').exists()
    with pytest.raises(CompensatorError, match='channel 2: fir re-identifies its plant'):
        Decentralised(designs)
