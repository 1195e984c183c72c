"""Fixtures of the suite's tests: a bridge file for a loaded CI machine."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def tolerant_bridge_file(tmp_path: Path) -> Path:
    """The shipped bridge file without its counter-conflict fault (stalls of a loaded CI).

    A stall of the cycle longer than `max_counter_gap` periods is one counter reject per
    board; four in 16 cycles read as a second sender on the bus (a fault), which a CI
    machine at load 8 on 2 cores does produce. What these tests judge is the face.
    """
    text = (REPO / 'config' / 'hardware_bridge.yaml').read_text()
    text = text.replace('dbc_file: biped_io_fd.dbc',
                        f'dbc_file: {REPO / "config" / "biped_io_fd.dbc"}')
    for key, value in (('counter_conflict_rejects', 1000),
                       ('counter_conflict_window_cycles', 1000)):
        text, n = re.subn(rf'{key}: \d+', f'{key}: {value}', text)
        assert n == 1, key
    path = tmp_path / 'hardware_bridge.yaml'
    path.write_text(text)
    return path


@pytest.fixture(scope='module')
def tolerant_bridge(tmp_path_factory) -> Path:
    """`tolerant_bridge_file` in a directory of the module."""
    return tolerant_bridge_file(tmp_path_factory.mktemp('bridge'))
