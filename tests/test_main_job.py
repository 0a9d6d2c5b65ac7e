"""The main job: its progress bar's count, its RTHS runs analysed while the next one runs."""

from __future__ import annotations

import pytest
import yaml

from rths_substructure.studies.main_job import IDENTIFY_CONFIG, progress_total

from helpers import CONFIG, assert_no_process_left, isolated_env


def test_the_main_jobs_progress_counts_the_campaigns_tests(tmp_path):
    # config/identify_model2.yaml: 2 bandwidths x 5 peaks to estimate from, 72 to validate on
    assert progress_total(CONFIG) == 2 * 5 + 72
    doc = yaml.safe_load((CONFIG / IDENTIFY_CONFIG).read_text())
    doc['rths']['ros__parameters']['identification']['validation_sets'] = 8
    doc['rths']['ros__parameters']['identification']['peaks_m'] = [0.001, 0.002, 0.003]
    (tmp_path / IDENTIFY_CONFIG).write_text(yaml.safe_dump(doc))
    assert progress_total(tmp_path) == 2 * 3 + 8


@pytest.mark.ros
def test_the_rths_runs_are_each_analysed_while_the_next_one_runs(tmp_path, monkeypatch):
    """Step 3 reads and analyses a run's bag on a thread while the next run goes on: each run
    gets its own analysis and signals, in the order of the runs. That thread runs at a nice
    value ``ANALYSIS_NICENESS`` above the launcher's (the running test's processes first); the
    launcher's own thread keeps its priority."""
    import os
    import threading

    from rths_substructure.recording import recorded_run
    from rths_substructure.studies import main_job

    own = os.getpriority(os.PRIO_PROCESS, 0)
    niceness: list[int] = []
    read_run = recorded_run.read_run

    def read_and_note_the_priority(bag):
        niceness.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
        return read_run(bag)

    monkeypatch.setattr(recorded_run, 'read_run', read_and_note_the_priority)

    configs = {}
    for name, seconds in (('none', 1.0), ('fir_noise', 1.5)):
        doc = yaml.safe_load((CONFIG / main_job.RTHS_CONFIG).read_text())
        values = doc['substructure']['ros__parameters']
        values['structure']['frame_file'] = str(CONFIG / values['structure']['frame_file'])
        ground = values['ground']
        ground['file'] = str((CONFIG / ground['file']).resolve())
        ground['max_duration_s'] = seconds
        configs[name] = tmp_path / f'{name}.yaml'
        configs[name].write_text(yaml.safe_dump(doc))
    env = isolated_env()
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RTHS_TEST_TAG'):
        monkeypatch.setenv(key, env[key])
    said: list[str] = []
    analyses, arrays = main_job.rths_runs(configs, tmp_path, domain_id=None, say=said.append)
    assert list(analyses) == list(arrays) == ['none', 'fir_noise']
    for name, steps in (('none', 1024), ('fir_noise', 1536)):
        assert analyses[name].complete, analyses[name].outcome
        assert analyses[name].steps_run == steps
        assert analyses[name].bag == tmp_path / f'elcentro_{name}' / 'bag'
        assert analyses[name].fault == ''
        assert arrays[name]['desired'].size == steps
        assert_no_process_left(tmp_path / f'elcentro_{name}', env)
    assert sum('El Centro RTHS' in line for line in said) == 2
    assert niceness == [min(19, own + main_job.ANALYSIS_NICENESS)] * 2
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == own


def test_the_analysis_thread_gives_way_by_its_niceness_above_its_own():
    """A thread that runs at nice ``own + 3`` runs at ``own + 3 + ANALYSIS_NICENESS`` (at most
    19) once it has yielded to the loop; the thread that started it keeps its priority."""
    import os
    import threading

    from rths_substructure.studies.main_job import ANALYSIS_NICENESS, yield_to_the_loop

    own = os.getpriority(os.PRIO_PROCESS, 0)
    seen: list[int] = []

    def niced_then_yielding() -> None:
        me = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, me, own + 3)
        yield_to_the_loop()
        seen.append(os.getpriority(os.PRIO_PROCESS, me))

    thread = threading.Thread(target=niced_then_yielding)
    thread.start()
    thread.join()
    assert seen == [min(19, own + 3 + ANALYSIS_NICENESS)]
    assert os.getpriority(os.PRIO_PROCESS, 0) == own
