"""The comparison with the paper's tables is printed for the paper's plants only (issue 32)."""

from __future__ import annotations

import numpy as np
import pytest

from rths_msgs_py.contract import (
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
    TOPIC_MEASURED,
    TOPIC_NODE_STATE,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    LoopSample,
    encode_status,
)
from rths_msgs_py.runtime.wire import encode_loop_sample
from rths_substructure.analysis.report import paper_comparison
from rths_substructure.analysis.run import analyze_run
from rths_substructure.recording.bag import TYPESTORE, BagRecorder
from rths_substructure.recording.recorded_run import read_run

RATE = 1024.0
STEPS = 8192


def blwn_bag(path, plant: str | None):
    """A 0-20 Hz BLWN tracking run without compensation: the measurement lags 20 steps."""
    string = TYPESTORE.types['std_msgs/msg/String']

    def status(payload: dict) -> bytes:
        return bytes(
            TYPESTORE.serialize_cdr(string(data=encode_status(payload)), string.__msgtype__)
        )

    rng = np.random.default_rng(3)
    white = rng.standard_normal(STEPS)
    spectrum = np.fft.rfft(white)
    spectrum[np.fft.rfftfreq(STEPS, 1 / RATE) > 20.0] = 0.0
    desired = np.fft.irfft(spectrum, STEPS)
    desired *= 0.005 / np.max(np.abs(desired))
    measured = np.r_[np.zeros(20), desired[:-20]]
    info = {
        'run_id': 'abcdefabcdef', 'mode': 'signal', 'rate_hz': RATE, 'steps': STEPS,
        'band_hz': [0.0, 20.0], 'pacing': 'lockstep', 'sampling': 'tick',
        'signal': {'source': 'blwn', 'bandwidth_hz': 20.0, 'peak_m': 0.005, 'seed': 1},
    }  # fmt: skip
    bag = BagRecorder(path)
    t0 = 1_700_000_000_000_000_000
    bag.write(TOPIC_RUN_INFO, t0, status(info))
    bag.write(TOPIC_COMPENSATOR_STATE, t0, status({'step': 0, 'type': 'none'}))
    if plant is not None:
        bag.write(
            TOPIC_NODE_STATE, t0, status({'node': 'actuator_sim', 'ready': True, 'plant': plant})
        )
    for k in range(STEPS):
        for topic, x in (
            (TOPIC_DESIRED, desired[k]),
            (TOPIC_COMMAND, desired[k]),
            (TOPIC_MEASURED, measured[k]),
        ):
            bag.write(
                topic, t0 + 1000 * (k + 1), encode_loop_sample(LoopSample(step=k, position=x), RATE)
            )
    bag.write(
        TOPIC_RUN_STATE,
        t0 + 1000 * (STEPS + 1),
        status({'state': 'finished', 'step': STEPS, 'reason': ''}),
    )
    bag.close()
    return path


@pytest.mark.parametrize(
    ('plant', 'compared'), [('model1', True), ('model2', True), (None, True), ('my_rig', False)]
)
def test_table4_is_compared_for_the_papers_plants_only(tmp_path, plant, compared):
    analysis = analyze_run(read_run(blwn_bag(tmp_path / 'bag', plant)))
    assert analysis.plant == (plant or '')
    assert analysis.as_json()['plant'] == plant
    lines = paper_comparison(analysis)
    assert bool(lines) == compared
    if compared:
        assert lines[0].startswith('BLWN 0-20 Hz, no compensation: delay 19.')  # 20 steps
        assert '(paper, Table 4: ' in lines[0]


def test_the_main_jobs_comparison_names_each_run(tmp_path):
    """Two runs of one compensator type: each line says which run it is."""
    from rths_substructure.studies.main_job import comparison_lines

    analysis = analyze_run(read_run(blwn_bag(tmp_path / 'bag', 'model2')))
    lines = comparison_lines({'fir': analysis, 'fir_bounded_noise': analysis})
    assert [line.split(': ', 1)[0] for line in lines] == ['fir', 'fir_bounded_noise']
    assert lines[0].split(': ', 1)[1] == paper_comparison(analysis)[0]
