"""Switching compensators at a step boundary without a bump (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.switching import SwitchingCompensator
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

RATE = 1024.0


@pytest.fixture(scope='module')
def designs():
    none = build_design(CompensatorSpec.of('none'), rate_hz=RATE)
    lead = build_design(CompensatorSpec.of('model_ff', alpha=5.0), rate_hz=RATE)
    return none, lead


def test_a_switch_is_continuous_and_ends_on_the_new_filters_output(designs):
    none, lead = designs
    x = BandLimitedWhiteNoise(bandwidth_hz=10.0, peak_m=0.005, duration_s=6.0, seed=3).generate(
        RATE
    )
    sw = SwitchingCompensator(none, history_steps=4096, blend_steps=102)
    at = 3000
    out = []
    events = []
    for k, xk in enumerate(x):
        if k == at:
            sw.request(lead)
        y, event = sw.step(float(xk))
        out.append(y)
        if event:
            events.append(event)
    out = np.array(out)
    (event,) = events
    assert event.step == at
    assert event.old['type'] == 'none'
    assert event.new['type'] == 'model_ff'
    np.testing.assert_array_equal(out[:at], x[:at])  # the old compensator up to the switch
    # after the blend: exactly the new filter as if it had run all along (the 4096-step
    # history holds every input so far)
    full = lfilter(lead.num, lead.den, x)
    np.testing.assert_allclose(out[at + 102 :], full[at + 102 :], rtol=0, atol=1e-12)
    # continuous: the step across the switch is no larger than the signal's own steps
    steps = np.abs(np.diff(out))
    typical = np.percentile(np.abs(np.diff(x)), 99)
    assert steps[at - 1] < typical
    assert np.max(steps[at - 1 : at + 102]) < 2 * typical
    # a switch from rest (no warm start, no blend) jumps by the new filter's whole output
    cold = SwitchingCompensator(none, history_steps=1, blend_steps=0)
    cold_out = [cold.step(float(v))[0] for v in x[:at]]
    cold.request(lead)
    cold_out += [cold.step(float(v))[0] for v in x[at : at + 5]]
    assert abs(cold_out[at] - cold_out[at - 1]) > 5 * steps[at - 1]


def test_a_later_request_replaces_an_earlier_one(designs):
    none, lead = designs
    lead3 = build_design(CompensatorSpec.of('model_ff', alpha=3.0), rate_hz=RATE)
    sw = SwitchingCompensator(none)
    assert sw.request(lead)
    assert sw.request(lead3)
    _, event = sw.step(0.001)
    assert event.new['type'] == 'model_ff'
    assert event.new['alpha'] == 3.0


def test_requesting_the_running_filter_switches_nothing(designs):
    none, lead = designs
    sw = SwitchingCompensator(lead)
    same = build_design(CompensatorSpec.of('model_ff', alpha=5.0, n_taps=3), rate_hz=RATE)
    assert not sw.request(same)  # n_taps is not a model_ff parameter: the same filter
    _, event = sw.step(0.001)
    assert event is None
    assert sw.request(none)  # pending ...
    assert not sw.request(lead)  # ... and dropped: back to what runs
    _, event = sw.step(0.001)
    assert event is None
    assert sw.design is lead


def test_a_warm_start_made_off_the_loop_catches_up_with_the_steps_taken_meanwhile(
    designs, monkeypatch
):
    """request() warms the new filter up on the requester's thread while the loop steps on:
    the step that takes it runs it over the inputs that came since, and it is exactly the
    new filter as if it had run all along."""
    from rths_compensator.runtime.compensator import Compensator

    none, lead = designs
    x = BandLimitedWhiteNoise(bandwidth_hz=10.0, peak_m=0.005, duration_s=6.0, seed=4).generate(
        RATE
    )
    sw = SwitchingCompensator(none, history_steps=4096, blend_steps=102)
    out = [sw.step(float(v))[0] for v in x[:3000]]
    warm_start = Compensator.prime

    def loop_steps_meanwhile(self, history):  # seven steps of the loop during the warm start
        warm_start(self, history)
        out.extend(sw.step(float(v))[0] for v in x[len(out) : len(out) + 7])

    monkeypatch.setattr(Compensator, 'prime', loop_steps_meanwhile)
    assert sw.request(lead)
    monkeypatch.undo()
    events = []
    for v in x[len(out) :]:
        y, event = sw.step(float(v))
        out.append(y)
        events += [event] if event else []
    (event,) = events
    assert event.step == 3007  # taken at the first step after the request returned
    np.testing.assert_array_equal(out[:3007], x[:3007])
    full = lfilter(lead.num, lead.den, x)
    # at the switch the new filter's output is that of the filter run all along (its state
    # caught up with the seven inputs); the offset blended out is the old output's difference
    assert event.offset == pytest.approx(x[3007] - full[3007], abs=1e-15)
    np.testing.assert_allclose(out[3007 + 102 :], full[3007 + 102 :], rtol=0, atol=1e-12)
    assert abs(out[3007] - out[3006]) < np.percentile(np.abs(np.diff(x)), 99)  # no bump


def test_a_scheduled_switch_takes_effect_at_its_step_whenever_it_was_prepared(designs):
    """schedule() (an adaptive FIR's redesign): warmed up on the history of the snapshot,
    taken at its step exactly, the same whether it was prepared at once or 300 steps later;
    refused when a user's request came since the snapshot or another switch is pending."""
    none, lead = designs
    x = BandLimitedWhiteNoise(bandwidth_hz=10.0, peak_m=0.005, duration_s=6.0, seed=5).generate(
        RATE
    )
    runs = []
    for prepared_after in (0, 300):
        sw = SwitchingCompensator(none, history_steps=4096, blend_steps=102)
        out = [sw.step(float(v))[0] for v in x[:2000]]
        snapshot = sw.snapshot()
        out += [sw.step(float(v))[0] for v in x[2000 : 2000 + prepared_after]]
        ticket = sw.schedule(lead, snapshot=snapshot, at_step=2512, replacing=none)
        assert ticket
        assert sw.pending_ticket == ticket
        events = []
        for v in x[len(out) :]:
            y, event = sw.step(float(v))
            out.append(y)
            events += [event] if event else []
        (event,) = events
        assert event.step == 2512
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    full = lfilter(lead.num, lead.den, x)
    np.testing.assert_allclose(runs[0][2512 + 102 :], full[2512 + 102 :], rtol=0, atol=1e-12)

    sw = SwitchingCompensator(none, history_steps=4096, blend_steps=102)
    for v in x[:100]:
        sw.step(float(v))
    snapshot = sw.snapshot()
    assert sw.request(lead)  # a user's switch after the snapshot
    assert sw.schedule(lead, snapshot=snapshot, at_step=200, replacing=none) == 0
    assert sw.schedule(none, snapshot=sw.snapshot(), at_step=200, replacing=none) == 0  # pending
