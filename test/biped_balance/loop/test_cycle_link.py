"""The face's side of a cycle process: snapshots in pipe-sized events, the rclpy check."""

from __future__ import annotations

import sys

from biped_balance.loop.cycle_link import SnapshotAssembler, rclpy_modules, send_snapshot


def test_a_snapshot_comes_back_whole_from_its_events() -> None:
    data = {'pid': 7, 'big': list(range(5000)), 'text': 'x' * 9000}
    events: list[str] = []
    assert send_snapshot(lambda kind, text: events.append(text) or True, 3, data) is None
    assert len(events) > 1  # more than one pipe frame
    assembler = SnapshotAssembler()
    for text in reversed(events):  # in any order
        assembler.add(text)
    assert assembler.done[3] == data


def test_a_full_event_pipe_is_reported_not_raised() -> None:
    assert 'full' in send_snapshot(lambda kind, text: False, 1, {'a': 1})
    assert 'no event pipe' in send_snapshot(None, 1, {'a': 1})


def test_rclpy_modules_lists_them_only_when_the_package_is_imported(monkeypatch) -> None:
    import rclpy  # noqa: F401  (this test process has rclpy)

    found = rclpy_modules()
    assert 'rclpy' in found and found == sorted(found)
    assert all(m == 'rclpy' or m.startswith('rclpy.') for m in found)
    monkeypatch.delitem(sys.modules, 'rclpy')  # a process that never imported it
    assert rclpy_modules() == []
