"""The adaptive FIR (issue 15): re-identification, the judged redesign, the switch, the node.

The plant is the vRTHS benchmark's transfer system, whose dynamics change with the specimen
(config/vrths/tracking_adaptive_fir.yaml: the stiffness steps from 1 to 0.6 times at 10 s).
"""

from __future__ import annotations

import json
from concurrent.futures import Future
from dataclasses import replace

import numpy as np
import pytest

from rths_actuator_sim.models.transfer_system import TransferSystem
from rths_compensator.identification.model_files import read_model
from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.retuning import (
    RedesignOutcome,
    RedesignRequest,
    RetuningCompensator,
    fit_like,
    redesign,
    simulation_error,
)
from rths_compensator.runtime.switching import SwitchingCompensator
from rths_substructure.analysis.run import tracking_metrics
from rths_substructure.experiment.config import load_experiment

from helpers import CHILDREN, CONFIG, isolated_env, param_client, run_rths, standalone_compensator

RATE = 1024.0
CASE = CONFIG / 'vrths' / 'tracking_adaptive_fir.yaml'
NOMINAL = CONFIG / 'vrths' / 'transfer_system_1024_tick.yaml'
LAST_5_S = slice(-5 * 1024, None)


def plant_at(factor: float):
    """The exact ZOH model of the transfer system at ``factor`` times the stiffness (tick)."""
    return TransferSystem(ke=1190e3 * factor).discretise(rate_hz=RATE).as_sampled('tick').as_arx()


def adaptive_design(**values):
    spec = CompensatorSpec.of(
        'fir', model_file=str(NOMINAL), n_taps=200, fc_hz=32.0, epsilon=0.01,
        adapt_interval_s=1.0, adapt_window_s=2.0, adapt_apply_s=0.5, **values,
    )  # fmt: skip
    return build_design(spec, rate_hz=RATE)


def window_on(model, seconds: float = 2.0, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    u = np.random.default_rng(seed).standard_normal(round(seconds * RATE)) * 1e-3
    return u, model.simulate(u)


def test_the_nominal_file_is_the_exact_plant():
    model = read_model(NOMINAL)
    f = np.linspace(0.5, 30.0, 60)
    # to 1e-7: the response near z = 1 of five poles there magnifies the last bits of the
    # discretisation (matrix exponential), which differ from one CPU's vector code to another's
    np.testing.assert_allclose(
        model.frequency_response(f), plant_at(1.0).frequency_response(f), rtol=1e-7
    )
    assert (model.na, model.nb, model.delay_steps) == (5, 6, 1)


def test_a_changed_plant_is_fitted_exactly_and_designed_for():
    design = adaptive_design()
    softer = plant_at(0.6)
    u, y = window_on(softer)
    fitted = fit_like(design.retuning.model, u, y)  # orders and delay of the running model
    np.testing.assert_allclose(fitted.a, softer.a, atol=1e-7)
    assert fitted.delay_steps == 1
    request = RedesignRequest(
        step=2048, retuning=design.retuning, rate_hz=RATE, gain_limit=0.0, u=u, y=y
    )
    outcome = redesign(request)
    assert outcome.accepted, outcome.reason
    assert outcome.new_error < 1e-6
    assert outcome.running_error > 0.05  # the nominal model on the softer plant
    new = outcome.design
    assert new.retuning.updates == 1
    assert new.report['retune_update'] == 1
    assert new.parameters['n_taps'] == 200
    assert new.parameters['adapt_interval_s'] == 1.0
    band = np.linspace(0.05, 20.0, 400)
    for d, expect in ((design, 'worse'), (new, 'better')):
        t = softer.frequency_response(band) * d.frequency_response(band)
        delay = float(np.mean(-np.angle(t) / (2 * np.pi * band))) * 1e3
        if expect == 'better':
            assert abs(delay) < 0.3
        else:
            assert delay < -0.6  # the nominal FIR over-compensates the softer plant
    status = outcome.as_status(taken_up_at=2560)
    assert status['accepted']
    assert status['update'] == 1
    assert status['taken_up_at'] == 2560
    assert len(status['model']['a']) == 6


def test_a_redesign_is_refused_with_its_reason():
    design = adaptive_design()
    u, y = window_on(design.retuning.model)  # the running model explains the data exactly
    same = redesign(
        RedesignRequest(step=9, retuning=design.retuning, rate_hz=RATE, gain_limit=0.0, u=u, y=y)
    )
    assert not same.accepted
    assert same.design is None
    assert same.reason.startswith('the new model does not explain the held-out data better')
    u, y = window_on(plant_at(0.6))
    guarded = redesign(
        RedesignRequest(step=9, retuning=design.retuning, rate_hz=RATE, gain_limit=10.0, u=u, y=y)
    )
    assert not guarded.accepted
    assert 'above gain_limit 10' in guarded.reason
    flat = redesign(
        RedesignRequest(
            step=9, retuning=design.retuning, rate_hz=RATE, gain_limit=0.0, u=u * 0, y=y * 0
        )
    )
    assert not flat.accepted  # no signal: nothing to judge on
    assert simulation_error(design.retuning.model, u, 0 * y, start=10) == float('inf')


BASE = adaptive_design()


class ScriptedDesigner:
    """Answers each request with a scripted outcome, and can hold its answer back."""

    def __init__(self, *, accept: bool = True, hold: bool = False, fail: bool = False) -> None:
        self.requests: list[RedesignRequest] = []
        self.futures: list[Future] = []
        self.accept, self.hold, self.fail = accept, hold, fail

    def __call__(self, request: RedesignRequest) -> Future:
        self.requests.append(request)
        future: Future = Future()
        self.futures.append(future)
        if not self.hold:
            self.answer(future, request)
        return future

    def answer(self, future: Future, request: RedesignRequest) -> None:
        if self.fail:
            future.set_exception(RuntimeError('worker died'))
            return
        retuning = request.retuning  # the new design: the filter scaled, one update on
        updates = retuning.updates + 1
        new = replace(
            BASE,
            num=BASE.num * (1 + 0.01 * updates),
            retuning=replace(retuning, updates=updates),
            report={**BASE.report, 'retune_update': updates},
        )
        future.set_result(
            RedesignOutcome(step=request.step, accepted=self.accept, design=new, reason='')
        )


def run_steps(compensator: RetuningCompensator, steps: int) -> list[float]:
    x = np.sin(2 * np.pi * 2.0 * np.arange(steps) / RATE) * 1e-3
    out, measured = [], 0.0
    for value in x:
        command = compensator.step(float(value), measured)
        measured = 0.9 * command
        out.append(command)
    return out


def retuning_compensator(designer, **kw) -> RetuningCompensator:
    switching = SwitchingCompensator(BASE, history_steps=4096, blend_steps=102)
    return RetuningCompensator(switching, designer=designer, **kw)


def test_the_switch_comes_at_the_step_fixed_in_advance():
    designer = ScriptedDesigner()
    comp = retuning_compensator(designer)
    run_steps(comp, 5 * 1024)
    # the window fills at 2 s; then once a second, each answered 0.5 s later
    assert [r.step for r in designer.requests] == [2048, 3072, 4096]
    assert [r.u.size for r in designer.requests] == [2048] * 3
    assert [e.step for e in comp.switches] == [2560, 3584, 4608]
    assert [o.step for o in comp.outcomes] == [2048, 3072, 4096]
    request = designer.requests[0]  # the window ends with the pair of step 2047
    assert request.y[-1] == pytest.approx(0.9 * request.u[-1])


def test_frozen_rate_limited_and_superseded_redesigns():
    frozen = ScriptedDesigner()
    comp = retuning_compensator(frozen, frozen=True)
    run_steps(comp, 4 * 1024)
    assert frozen.requests == []
    assert comp.switches == type(comp.switches)()
    comp.frozen = False  # unfrozen while it runs: asks at the next interval
    run_steps(comp, 1024)
    assert [r.step for r in frozen.requests] == [4096]

    limited = ScriptedDesigner()
    comp = retuning_compensator(limited, min_gap_s=2.5)
    run_steps(comp, 7 * 1024)
    assert [e.step for e in comp.switches] == [2560, 5632]  # not 3584, 4608: within 2.5 s

    held = ScriptedDesigner(hold=True)
    comp = retuning_compensator(held)
    run_steps(comp, 2050)
    comp.request(build_design(CompensatorSpec.of('none'), rate_hz=RATE))  # a user's switch
    held.answer(held.futures[0], held.requests[0])
    run_steps(comp, 600)
    (outcome,) = comp.outcomes
    assert not outcome.accepted
    assert outcome.reason == 'the design was changed meanwhile'
    assert comp.design.type == 'none'

    failing = ScriptedDesigner(fail=True)
    comp = retuning_compensator(failing)
    run_steps(comp, 2600)
    (outcome,) = comp.outcomes
    assert outcome.reason == 'designer: RuntimeError: worker died'
    assert comp.design.retuning.updates == 0


def test_a_freeze_a_failing_designer_and_a_silent_window_switch_nothing():
    held = ScriptedDesigner(hold=True)
    comp = retuning_compensator(held)
    run_steps(comp, 2100)
    held.answer(held.futures[0], held.requests[0])  # scheduled for step 2560 ...
    comp.frozen = True  # ... and frozen before it
    run_steps(comp, 600)
    (outcome,) = comp.outcomes
    assert outcome.reason == 'frozen before its switching step'
    assert list(comp.switches) == []

    def broken(request):
        raise RuntimeError('the design worker is closed')

    comp = retuning_compensator(broken)
    run_steps(comp, 2600)  # the loop runs on
    (outcome,) = comp.outcomes
    assert outcome.reason == 'designer: RuntimeError: the design worker is closed'

    design = adaptive_design()
    silent = redesign(
        RedesignRequest(
            step=9,
            retuning=design.retuning,
            rate_hz=RATE,
            gain_limit=0.0,
            u=np.zeros(2048),
            y=np.zeros(2048),
        )
    )
    assert silent.reason == 'the held-out part of the window has no signal to judge on'
    assert silent.as_status()['running_error'] is None  # JSON has no Infinity


def test_changing_an_adaptive_setting_is_a_switch():
    sw = SwitchingCompensator(BASE, history_steps=4096, blend_steps=102)
    assert not sw.request(adaptive_design())  # the same filter, the same settings
    assert sw.request(adaptive_design(adapt_min_improvement=0.5))


def test_a_late_redesign_waits_or_is_taken_up_when_it_comes():
    late = ScriptedDesigner(hold=True)
    comp = retuning_compensator(late, wait_for_design=False)
    run_steps(comp, 2560 + 100)  # 100 steps past the switching step: not back yet
    assert list(comp.switches) == []
    late.answer(late.futures[0], late.requests[0])
    run_steps(comp, 1)
    assert [e.step for e in comp.switches] == [2660]


@pytest.fixture(scope='module')
def in_process():
    """The adaptive and the fixed FIR on the softening specimen, in process."""
    experiment = load_experiment(CASE)
    adaptive = experiment.run_in_process()
    fixed = replace(
        experiment,
        design=build_design(
            CompensatorSpec.of(
                'fir', model_file=str(NOMINAL), n_taps=200, fc_hz=32.0, epsilon=0.01
            ),
            rate_hz=RATE,
        ),
    ).run_in_process()
    return adaptive, fixed


def last_5_s(record) -> dict[str, float]:
    metrics = tracking_metrics(
        record.desired[LAST_5_S],
        record.displacement[LAST_5_S],
        rate_hz=RATE,
        band_hz=(0.0, 20.0),
    )
    return dict(metrics.values)


@pytest.mark.slow
def test_after_the_stiffness_step_the_adaptive_fir_tracks(in_process):
    """Issue 15's target: RMS error under 2 % and delay within +-0.3 ms over the last 5 s."""
    adaptive, fixed = in_process
    a, f = last_5_s(adaptive), last_5_s(fixed)
    assert a['rmse_percent'] < 2.0
    assert abs(a['delay_ms']) <= 0.3
    assert f['rmse_percent'] > 6.0  # the fixed FIR: 8 %
    assert f['delay_ms'] < -0.6  # and -0.8 ms


@pytest.mark.slow
def test_a_lock_step_run_through_the_graph_equals_the_in_process_run(in_process, tmp_path):
    adaptive, _ = in_process
    out = tmp_path / 'run'
    proc = run_rths('run', CASE, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'] == 'finished'
    assert analysis['complete']
    (segment,) = analysis['segments']  # a redesign is not a change of compensator
    assert segment['lost_steps'] == 0
    outcomes = analysis['adaptation']
    accepted = [o for o in outcomes if o['accepted']]
    assert accepted
    assert all(o['step'] >= 10 * 1024 for o in accepted)
    assert all(o['taken_up_at'] == o['step'] + 512 for o in outcomes)
    from rths_substructure.recording.recorded_run import read_run

    run = read_run(out / 'bag')
    command = run.series['/rths/command'].position
    np.testing.assert_allclose(command, adaptive.command, rtol=0, atol=1e-9)
    states = [s for s in run.compensator_states if 'retune_update' in s]
    assert [s['step'] for s in states] == [o['taken_up_at'] for o in accepted]


FREEZE_CLIENT = CHILDREN / 'freeze_client.py'


@pytest.mark.ros
def test_the_node_is_frozen_at_run_time_without_a_redesign(tmp_path):
    env = isolated_env()
    args = [
        '-p', 'type:=fir', '-p', f'model_file:={NOMINAL}', '-p', 'n_taps:=200',
        '-p', 'fc_hz:=32.0', '-p', 'adapt_interval_s:=1.0', '-p', 'gain_limit:=0.0',
    ]  # fmt: skip
    with standalone_compensator(env, *args) as output:
        out = param_client(FREEZE_CLIENT, env)
    log, _ = output
    assert out['freeze'] == [[True, '']]
    ((ok, reason),) = out['bad_gap']
    assert not ok
    assert 'adaptive.min_gap_s' in reason
    assert out['after'] == [True, 0.0]  # the refused value left the old one
    assert 'compensator fir active from step 0' in log
    assert 'design accepted' not in log
    assert 'design unchanged' not in log


def test_an_adaptive_fir_refuses_robust_members():
    with pytest.raises(Exception, match='adapt_interval_s: an adaptive FIR follows one'):
        adaptive_design(robust_models=str(NOMINAL))
