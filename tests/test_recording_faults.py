"""Crash-safe recording: a recorder killed at any moment, or a bag cut short, loses at most
``FLUSH_INTERVAL_S`` plus a little, and what is on disk is read up to the cut (no ROS: the
recorder's own writer in a child process, killed with SIGKILL)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rths_substructure.analysis.run import analyze_run
from rths_substructure.recording.bag import FLUSH_INTERVAL_S, BagRecorder
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import CHILDREN, run_rths

RATE = 1024.0
LOSS_BOUND_S = 0.5
"""The loss the docs state for a killed recorder (data/faults in docs/lab.md)."""

# A paced writer as the recorder is one: the loop's three topics at 1024 Hz through the
# recorder's writer thread; it prints each step it has queued, then is killed.
CHILD = CHILDREN / 'killed_recorder.py'


def _killed_recording(tmp_path: Path, storage: str, after_s: float) -> tuple[Path, int]:
    """The bag of a writer SIGKILLed ``after_s`` into its run, and the last step it queued."""
    bag = tmp_path / 'bag'
    child = subprocess.Popen(
        [sys.executable, str(CHILD), str(bag), storage], stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None
        first = child.stdout.readline()  # the first step queued: the run has begun
        assert first.strip() == '0'
        time.sleep(after_s)
        os.kill(child.pid, signal.SIGKILL)
        rest = child.stdout.read().split()
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    return bag, int(rest[-1]) if rest else 0


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('after_s', [0.15, 1.3, 2.6])
@pytest.mark.slow
def test_a_killed_recorder_loses_at_most_the_stated_interval(tmp_path, storage, after_s):
    bag, queued = _killed_recording(tmp_path, storage, after_s)
    assert not (bag / 'metadata.yaml').exists()  # killed: never closed
    run = read_run(bag)
    assert 'cut' in run.storage_note or 'last commit' in run.storage_note
    on_disk = run.steps_run  # the steps every loop topic holds
    assert queued - on_disk <= LOSS_BOUND_S * RATE, (queued, on_disk)
    if after_s > 2 * FLUSH_INTERVAL_S:
        assert on_disk > 0
        arrays = loop_arrays(run)
        assert np.all(np.isfinite(arrays['displacement']))
        expected = 0.001 * (np.arange(on_disk) % 97)
        np.testing.assert_array_equal(arrays['displacement'], expected)  # in order, intact
        analysis = analyze_run(run)
        assert analysis.outcome == 'interrupted'
        assert analysis.steps_missing == 0


@pytest.mark.slow
def test_rths_analyze_reads_a_killed_sqlite3_bag_and_says_where_it_was_cut(tmp_path):
    bag, _ = _killed_recording(tmp_path, 'sqlite3', 1.0)
    proc = run_rths('analyze', bag)
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr
    assert 'has no metadata (its recorder was killed)' in proc.stdout
    assert 'up to the last commit' in proc.stdout


def _complete_bag(path: Path, steps: int) -> Path:
    from rths_msgs_py.contract import (
        TOPIC_COMMAND,
        TOPIC_DESIRED,
        TOPIC_MEASURED,
        TOPIC_RUN_INFO,
        LoopSample,
        encode_status,
    )
    from rths_msgs_py.runtime.wire import encode_loop_sample
    from rths_substructure.recording.bag import TYPESTORE

    string = TYPESTORE.types['std_msgs/msg/String']
    info = {
        'mode': 'tracking',
        'rate_hz': RATE,
        'steps': steps,
        'band_hz': [0.0, 20.0],
        'pacing': 'lockstep',
        'signal': {'source': 'blwn', 'bandwidth_hz': 20.0, 'peak_m': 0.005},
    }
    bag = BagRecorder(path)
    t0 = 1_700_000_000_000_000_000
    status = TYPESTORE.serialize_cdr(string(data=encode_status(info)), string.__msgtype__)
    bag.write(TOPIC_RUN_INFO, t0, bytes(status))
    for k in range(steps):
        for topic in (TOPIC_DESIRED, TOPIC_COMMAND, TOPIC_MEASURED):
            sample = encode_loop_sample(LoopSample(step=k, position=1e-4 * k), RATE)
            bag.write(topic, t0 + 1000 * (k + 1), sample)
    bag.close()
    return path


@pytest.mark.parametrize('fraction', [0.5, 0.9])
def test_a_truncated_mcap_is_read_record_by_record_up_to_the_cut(tmp_path, fraction):
    """One chunk of about 1 MiB (written faster than the flush interval), cut inside it: the
    chunk's complete messages are kept (a chunk-by-chunk reader loses all of them)."""
    whole = _complete_bag(tmp_path / 'whole', 2000)
    cut = tmp_path / 'cut'
    shutil.copytree(whole, cut)
    (cut / 'metadata.yaml').unlink()
    (mcap,) = cut.glob('*.mcap')
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(fraction * len(data))])
    run = read_run(cut)
    assert 'cut short' in run.storage_note
    # the file is the messages' records (about 99 %) and a summary at its end
    assert run.steps_run >= (fraction - 0.05) * 2000
    arrays = loop_arrays(run)
    np.testing.assert_array_equal(arrays['desired'], 1e-4 * np.arange(run.steps_run))


def _recompressed(mcap_file: Path, compression: str) -> None:
    """Rewrite ``mcap_file`` with its chunks compressed (as other tools write bags)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with mcap_file.open('rb') as source:
        reader = make_reader(source)
        summary = reader.get_summary()
        assert summary is not None
        messages = list(reader.iter_messages())
    with mcap_file.open('wb') as target:
        writer = Writer(target, compression=CompressionType[compression.upper()])
        writer.start(profile='ros2', library='test')
        for schema in summary.schemas.values():
            writer.register_schema(schema.name, schema.encoding, schema.data)
        for channel in summary.channels.values():
            writer.register_channel(
                channel.topic, channel.message_encoding, channel.schema_id, channel.metadata
            )
        for _, channel, message in messages:
            writer.add_message(channel.id, message.log_time, message.data, message.publish_time)
        writer.finish()


@pytest.mark.parametrize('compression', ['lz4', 'zstd'])
def test_a_cut_mcap_of_compressed_chunks_is_read_up_to_the_cut(tmp_path, compression):
    """Chunks compressed by another tool's writer, the file cut inside one: every whole
    chunk's messages are kept (the salvage once failed on them with a TypeError)."""
    whole = _complete_bag(tmp_path / 'whole', 8000)  # chunks of 1 MiB: about three
    (mcap,) = whole.glob('*.mcap')
    _recompressed(mcap, compression)
    assert read_run(whole).steps_run == 8000  # the rewrite keeps every message
    cut = tmp_path / 'cut'
    shutil.copytree(whole, cut)
    (cut / 'metadata.yaml').unlink()
    (cut_mcap,) = cut.glob('*.mcap')
    data = cut_mcap.read_bytes()
    cut_mcap.write_bytes(data[: len(data) // 2])
    run = read_run(cut)
    assert 'cut short' in run.storage_note
    assert 1000 < run.steps_run < 8000  # whole chunks before the cut, none after it
    np.testing.assert_array_equal(loop_arrays(run)['desired'], 1e-4 * np.arange(run.steps_run))


def test_a_complete_mcap_without_its_metadata_is_not_called_cut_short(tmp_path):
    whole = _complete_bag(tmp_path / 'whole', 500)
    (whole / 'metadata.yaml').unlink()
    run = read_run(whole)
    assert run.storage_note.startswith('no metadata.yaml; ')
    assert 'is complete' in run.storage_note
    assert 'cut' not in run.storage_note
    assert run.steps_run == 500
    assert all(a.clean for a in run.audits.values())


def test_a_cut_mcap_with_an_undecodable_message_is_read_up_to_it(tmp_path):
    """A record whole in length but not a loop message (its CDR header broken) in a bag being
    salvaged: what came before is kept, and the note says where the reading stopped."""
    whole = _complete_bag(tmp_path / 'whole', 2000)
    cut = tmp_path / 'cut'
    shutil.copytree(whole, cut)
    (cut / 'metadata.yaml').unlink()
    (mcap,) = cut.glob('*.mcap')
    data = _with_step_1000_undecodable(mcap.read_bytes()[: int(0.9 * mcap.stat().st_size)])
    mcap.write_bytes(bytes(data))
    run = read_run(cut)
    assert 'cut short' in run.storage_note
    assert 'read up to a message it could not decode (/rths/desired at ' in run.storage_note
    assert run.steps_run == 1000  # every topic up to the broken message
    np.testing.assert_array_equal(loop_arrays(run)['desired'], 1e-4 * np.arange(1000))


def _with_step_1000_undecodable(mcap: bytes) -> bytearray:
    """The bag's bytes with step 1000's ``/rths/desired`` made big-endian CDR (not a loop
    message rths reads), its record whole."""
    import struct

    data = bytearray(mcap)
    at = data.index(struct.pack('<d', 1e-4 * 1000))  # step 1000's desired position
    header = data.rindex(b'\x00\x01\x00\x00', 0, at)  # its CDR encapsulation
    data[header : header + 2] = b'\x00\x00'
    return data


@pytest.mark.parametrize('batch', [None, 300])
def test_a_complete_bag_with_an_undecodable_message_is_read_up_to_it_and_says_so(
    tmp_path, monkeypatch, batch
):
    """The metadata is there: the note says the bag is damaged (not that metadata is missing)
    and where the reading stopped; the steps before it are kept. The loop messages are decoded
    in batches; the broken one is met at the end of the bag, or in the middle (``batch``)."""
    from rths_substructure.recording import recorded_run

    if batch is not None:
        monkeypatch.setattr(recorded_run, 'DECODE_BATCH', batch)
    bag = _complete_bag(tmp_path / 'bag', 2000)
    (mcap,) = bag.glob('*.mcap')
    data = _with_step_1000_undecodable(mcap.read_bytes())
    mcap.write_bytes(bytes(data))
    run = read_run(bag)
    assert (bag / 'metadata.yaml').is_file()
    assert run.storage_note.startswith('the bag is damaged: read up to a message it could not')
    assert 'metadata' not in run.storage_note
    assert run.steps_run == 1000
    proc = run_rths('analyze', bag)
    assert proc.returncode == 0, proc.stderr
    assert 'note: the bag is damaged' in proc.stdout


def test_an_undecodable_message_before_a_damaged_chunk_is_where_the_reading_stops(tmp_path):
    """A broken loop message (step 1000), then a later chunk whose checksum is wrong: the bag is
    read up to the message, as when the messages were decoded one by one (the message was
    still waiting in its batch when the reader failed)."""
    import io

    from mcap.reader import make_reader

    bag = _complete_bag(tmp_path / 'bag', 12000)
    (mcap,) = bag.glob('*.mcap')
    data = _with_step_1000_undecodable(mcap.read_bytes())
    chunks = make_reader(io.BytesIO(bytes(data))).get_summary().chunk_indexes
    assert len(chunks) > 2
    crc = chunks[2].chunk_start_offset + 9 + 24  # the third chunk's CRC, after its times and size
    data[crc : crc + 4] = bytes(4 - i for i in range(4))
    mcap.write_bytes(bytes(data))
    run = read_run(bag)
    assert run.storage_note.startswith('the bag is damaged: read up to a message it could not')
    assert 'messages read in order' not in run.storage_note
    assert run.steps_run == 1000
    np.testing.assert_array_equal(loop_arrays(run)['desired'], 1e-4 * np.arange(1000))


def test_loop_messages_decoded_in_batches_keep_every_step_value_and_stamp(tmp_path, monkeypatch):
    """Decoded 300 at a time (a batch ends mid-bag, the last is partial), every topic keeps
    each step, its value and when it was sent."""
    from rths_msgs_py.contract import TOPIC_DESIRED, TOPIC_MEASURED
    from rths_substructure.recording import recorded_run

    monkeypatch.setattr(recorded_run, 'DECODE_BATCH', 300)
    run = read_run(_complete_bag(tmp_path / 'bag', 2000))
    assert run.storage_note == ''
    for topic in (TOPIC_DESIRED, TOPIC_MEASURED):
        np.testing.assert_array_equal(run.series[topic].step, np.arange(2000))
        np.testing.assert_array_equal(run.series[topic].position, 1e-4 * np.arange(2000))
        np.testing.assert_array_equal(
            run.sent_ns[topic], 1_700_000_000_000_000_000 + 1000 * np.arange(1, 2001)
        )
    assert np.isnan(run.series[TOPIC_DESIRED].effort).all()


@pytest.mark.parametrize('where', ['after the header', 'a chunk'])
def test_an_mcap_damaged_past_its_header_is_named_damaged_with_the_byte(tmp_path, where):
    """Garbage after a valid header, or a chunk's record overwritten: the analysis names the
    file damaged at a byte, keeps what came before, and never says the run did not start."""
    import os

    bag = _complete_bag(tmp_path / 'bag', 2000)
    (mcap,) = bag.glob('*.mcap')
    data = bytearray(mcap.read_bytes())
    if where == 'after the header':
        (bag / 'metadata.yaml').unlink()
        assert data[8] == 0x01  # the header record, right after the magic
        cut = 17 + int.from_bytes(data[9:17], 'little')  # its end
        data[cut:] = b'\xee' + os.urandom(50_000)
    else:
        chunks = [i for i in range(len(data) - 1) if data[i] == 0x06 and data[i + 9] in (0, 1)]
        at = chunks[len(chunks) // 2]  # a chunk in the middle: its opcode made garbage
        data[at] = 0xEE
    mcap.write_bytes(bytes(data))
    proc = run_rths('analyze', bag)
    assert 'Traceback' not in proc.stderr
    assert 'never started' not in proc.stdout + proc.stderr
    assert 'is damaged' in proc.stdout + proc.stderr, proc.stdout + proc.stderr
    if where == 'after the header':
        assert proc.returncode == 2
        assert 'no /rths/run_info could be read: bag.mcap is damaged from byte' in proc.stderr
    else:
        assert proc.returncode == 0, proc.stderr
        run = read_run(bag)
        assert 0 < run.steps_run < 2000
