"""``rths marths --all`` (issue 33): every compensator on the same trials, through an executor."""

from __future__ import annotations

import csv

import pytest

from rths_substructure.studies.executor import LocalExecutor
from rths_substructure.studies.marths import MarthsError, MarthsTrial
from rths_substructure.studies.marths_campaign import (
    CompensatorSettings,
    prepare,
    run_campaign,
    write_campaign,
)

from helpers import CONFIG, run_rths

DATA = CONFIG.parent / 'data'


@pytest.mark.slow
def test_a_campaign_gives_the_same_numbers_in_worker_processes_and_writes_its_comparison(
    tmp_path,
):
    prepared = prepare(
        [('none', 'none', 0), ('rodeac', 'rodeac', 0)],
        settings=CompensatorSettings(),
        config_dir=CONFIG,
        data_dir=DATA,
        rate_hz=1024.0,
        noise=True,
        folder=tmp_path,
    )
    specs = [MarthsTrial(trial=t, duration_s=8.0) for t in (1, 2)]
    here = run_campaign(prepared, specs, config_dir=CONFIG, data_dir=DATA)
    there = run_campaign(
        prepared, specs, config_dir=CONFIG, data_dir=DATA, executor=LocalExecutor(workers=2)
    )
    for label in ('none', 'rodeac'):
        assert [r.trial.trial for r in there[label]] == [1, 2]
        for a, b in zip(here[label], there[label], strict=True):
            assert a.criteria.as_dict() == b.criteria.as_dict()  # the very same numbers
    write_campaign(here, tmp_path, figures=False)
    rows = {r['compensator']: r for r in csv.DictReader((tmp_path / 'comparison.csv').open())}
    assert rows['none']['j1_zero_on_both'] == '0'
    assert rows['rodeac']['j1_zero_on_both'] == '2'
    drawn = here['rodeac'][1].criteria.j2_pct[0]  # the one uncertain trial is the mean
    assert float(rows['rodeac']['J2_act_1_mean']) == pytest.approx(drawn)
    assert float(rows['none']['J2_act_1_mean']) > 10 * drawn
    table = (tmp_path / 'comparison.md').read_text()
    assert '| rodeac | 2 of 2 | 2 of 2 |' in table
    assert (tmp_path / 'rodeac' / 'marths.md').is_file()
    assert not list(tmp_path.glob('*/*.png'))


def test_a_campaign_refuses_an_unknown_compensator_and_all_with_one(tmp_path):
    with pytest.raises(MarthsError, match="unknown 'lqg'"):
        prepare(
            [('lqg', 'lqg', 0)],
            settings=CompensatorSettings(),
            config_dir=CONFIG,
            data_dir=DATA,
            rate_hz=1024.0,
            noise=True,
            folder=tmp_path,
        )
    done = run_rths('marths', '--all', '--compensator', 'rodeac', '--out', tmp_path)
    assert done.returncode != 0
    assert '--all runs its own compensators' in done.stderr


def test_the_tools_choices_are_the_campaigns_kinds():
    from rths_substructure.studies.marths import CHANNEL_PLANTS
    from rths_substructure.studies.marths_campaign import KINDS

    shown = run_rths('marths', '--help').stdout.replace('\n', '').replace(' ', '')
    assert '--compensator{' + ','.join(KINDS) + '}' in shown
    assert '--channel-plant{' + ','.join(CHANNEL_PLANTS) + '}' in shown


def test_any_registered_type_runs_decentralised(tmp_path):
    """``--compensator decentralised --channel-compensator ats``: one adaptive time-series
    compensator per actuator (no model needed, so none is identified): in the first 8 s it
    takes part of each actuator's lag away (37 -> 21 ms and 21 -> 6 ms measured); an unknown
    parameter is refused with its name."""
    common = ('--duration', '8', '--no-figures', '--config-dir', CONFIG, '--data-dir', DATA)
    done = run_rths(
        'marths', '--compensator', 'decentralised', '--channel-compensator', 'ats',
        '--out', tmp_path / 'ats', *common,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'decentralised ats: one per actuator' in done.stdout, done.stdout
    assert 'identified 2x2 model' not in done.stdout
    none = run_rths('marths', '--out', tmp_path / 'none', *common)
    assert none.returncode == 0, none.stdout + none.stderr
    (ats,) = csv.DictReader((tmp_path / 'ats' / 'marths.csv').open())
    (bare,) = csv.DictReader((tmp_path / 'none' / 'marths.csv').open())
    for i in (1, 2):
        assert 0 < float(ats[f'J1_{i}']) < 0.6 * float(bare[f'J1_{i}'])
        assert float(ats[f'J2_{i}']) < 0.7 * float(bare[f'J2_{i}'])
    refused = run_rths(
        'marths', '--compensator', 'decentralised', '--channel-compensator', 'ats:gain=2',
        '--out', tmp_path / 'bad', *common,
    )  # fmt: skip
    assert refused.returncode != 0
    assert "'gain=2' is not name=value of a compensator parameter" in refused.stderr


@pytest.mark.slow
def test_a_decentralised_fir_on_the_loaded_channels_takes_the_coupling_in(tmp_path):
    """``--channel-plant loaded``: each actuator's FIR designed on its channel as the other
    loads it, moving as the record moves it (actuator 2 1.92 times as far as actuator 1 in El
    Centro). The first 10 s of the nominal trial: actuator 1, which the coupling of actuator 2
    loads, tracks with J2 8.3 % instead of 25.9 % on its diagonal entry (measured); actuator 2
    stays within 5 %."""
    common = (
        '--compensator', 'decentralised_fir', '--duration', '10', '--trials', '1', '--no-figures',
    )  # fmt: skip
    rows = {}
    for plant in ('diagonal', 'loaded'):
        done = run_rths(
            'marths', *common, '--channel-plant', plant, '--out', tmp_path / plant,
            '--config-dir', CONFIG, '--data-dir', DATA,
        )  # fmt: skip
        assert done.returncode == 0, done.stdout + done.stderr
        (rows[plant],) = csv.DictReader((tmp_path / plant / 'marths.csv').open())
    assert 'on each channel as the others load it (moving 1, 1.92; 0.521, 1 times' in done.stdout
    source = (tmp_path / 'loaded' / 'models' / 'channel_1.yaml').read_text()
    assert 'channel 1 loaded by the others moving 1, 1.917' in source
    assert float(rows['loaded']['J2_1']) < 0.4 * float(rows['diagonal']['J2_1'])
    assert float(rows['loaded']['J2_2']) < 5.0
    refused = run_rths('marths', *common, '--channel-plant', 'coupled', '--out', tmp_path / 'x')
    assert refused.returncode == 2
    assert "invalid choice: 'coupled'" in refused.stderr


@pytest.mark.slow
def test_rths_marths_noise_cost_predicts_on_the_model_then_measures_on_the_trial(tmp_path):
    """``--noise-cost``: the command noise predicted on the identified 2x2 model as the plant,
    then on the trial's own. RoDeAC's loops, adapting on the model, diverge after 7.6 s: the
    prediction says so with its step and the trial's figure still comes."""
    done = run_rths(
        'marths', '--compensator', 'rodeac', '--noise-cost', '--duration', '10', '--trials',
        '1', '--out', tmp_path, '--config-dir', CONFIG, '--data-dir', DATA,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith('rodeac: ')]
    assert lines[-2].startswith(
        'rodeac: no command noise predicted on the model: trial 1 (elcentro): step 7800: strokes'
    ), lines
    assert lines[-1].startswith("rodeac: command noise on the trial's plant"), lines
    assert 'um above 20 Hz' in lines[-1]
