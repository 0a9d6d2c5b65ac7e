"""What a node tells its launcher: a status file replaced whole (rths_msgs_py.status)."""

from __future__ import annotations

import json

import pytest

from rths_msgs_py.status import read_status, write_status


def test_a_status_is_replaced_whole_and_read_back(tmp_path):
    path = tmp_path / 'substructure.json'
    assert read_status(path) == {}  # before the first one
    write_status(path, {'step': 10, 'steps': 100})
    write_status(path, {'step': 20, 'steps': 100})
    assert read_status(path) == {'step': 20, 'steps': 100}
    assert sorted(p.name for p in tmp_path.iterdir()) == ['substructure.json']  # no partial


@pytest.mark.parametrize('text', ['', '{"step": 1', '[1, 2]', 'null'])
def test_a_partial_or_foreign_file_reads_as_no_status(tmp_path, text):
    path = tmp_path / 'status.json'
    path.write_text(text)
    assert read_status(path) == {}


def test_a_status_is_always_valid_json(tmp_path):
    path = tmp_path / 'status.json'
    with pytest.raises(ValueError, match='Out of range float values are not JSON compliant'):
        write_status(path, {'step': float('nan')})
    assert not path.exists()
    write_status(path, {'live_url': 'ws://localhost:8765'})
    assert json.loads(path.read_text()) == {'live_url': 'ws://localhost:8765'}
