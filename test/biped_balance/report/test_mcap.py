"""The tolerant MCAP scanner: intact files, files cut at arbitrary bytes, non-MCAP files."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from biped_balance.recording.mcap import McapError, McapScan
from biped_balance.report.bagio import open_bag
from biped_balance.report.series import series_of_bag


def _mcap(bag: Path) -> Path:
    return next(bag.glob('*.mcap'))


def _scan(path: Path) -> tuple[McapScan, list[tuple[str, int, bytes]]]:
    scan = McapScan(path)
    out = [(scan.channels[m.channel_id].topic, m.log_time_ns, m.data) for m in scan.messages()]
    return scan, out


def _cut(src: Path, dst: Path, size: int) -> Path:
    dst.write_bytes(src.read_bytes()[:size])
    return dst


@pytest.mark.parametrize('fixture', ['mcap_bag', 'zstd_bag'])
def test_intact_scan_yields_what_rosbags_reads(fixture, request):
    bag = request.getfixturevalue(fixture)
    scan, got = _scan(_mcap(bag))
    assert not scan.truncated and scan.stop_reason == ''
    with Reader(bag) as reader:
        want = sorted((c.topic, t, bytes(d)) for c, t, d in reader.messages())
    assert sorted(got) == want
    assert 'rosbag2' in scan.metadata  # the metadata record (its metadata.yaml text)


def _ends_in_file(data: bytes, messages: list[tuple[str, int, bytes]]) -> list[int]:
    """Byte offset where each message's record ends (uncompressed chunks hold them verbatim)."""
    ends, pos = [], 0
    for _, _, payload in messages:
        at = data.find(payload, pos)
        assert at >= 0
        pos = at + len(payload)
        ends.append(pos)
    return ends


def test_cut_anywhere_keeps_every_message_before_the_cut(mcap_bag, tmp_path):
    src = _mcap(mcap_bag)
    data = src.read_bytes()
    _, full = _scan(src)
    ends = _ends_in_file(data, full)
    # Cut points: in the header, in the first chunk's header, inside each chunk (several
    # places), just after a chunk, in the summary, one byte short of the end.
    cuts = [8, 12, 20, 60, 1000, 123_457, 700_001, len(data) // 2, 2_000_003, ends[-1] - 1,
            ends[-1], ends[-1] + 5, len(data) - 1]
    for cut in cuts:
        scan, got = _scan(_cut(src, tmp_path / f'cut_{cut}.mcap', cut))
        expected = sum(1 for e in ends if e <= cut)
        assert got == full[:expected], cut
        if cut < ends[-1]:
            assert scan.truncated and scan.stop_reason, cut
    # A cut inside a chunk still yields that chunk's complete messages; a file of the magic
    # alone is an MCAP file cut before any data, not a foreign file.
    assert 0 < sum(1 for e in ends if e <= 700_001) < len(full)


def test_cut_inside_a_compressed_chunk_keeps_a_prefix(zstd_bag, tmp_path):
    src = _mcap(zstd_bag)
    data = src.read_bytes()
    _, full = _scan(src)
    counts = []
    for frac in (0.1, 0.3, 0.5, 0.7, 0.9):
        scan, got = _scan(_cut(src, tmp_path / f'z_{frac}.mcap', int(len(data) * frac)))
        assert scan.truncated
        assert got == full[:len(got)]
        counts.append(len(got))
    assert counts == sorted(counts) and counts[-1] > 0


@pytest.mark.parametrize('content', [b'', b'\x89MCAP0\r', b'not an mcap file at all',
                                     b'\x89MCAP0\r\n\x05' + b'\x00' * 20])
def test_not_an_mcap_file_is_refused(tmp_path, content):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    with pytest.raises(McapError, match='not an MCAP file'):
        McapScan(path)


def test_a_bag_cut_by_a_crash_is_read_to_the_cut_with_a_warning(mcap_bag, tmp_path,
                                                                short_run):
    """No metadata.yaml, no summary, no footer: rosbags refuses; the report reads on."""
    bag = tmp_path / 'crashed'
    bag.mkdir()
    src = _mcap(mcap_bag)
    _cut(src, bag / src.name, 1_500_000)
    with pytest.raises(Exception):  # noqa: B017 - rosbags' own refusal, whatever its type
        Reader(bag).open()
    opened = open_bag(bag)
    assert opened.truncated and opened.reader == 'mcap-scan'
    assert any('cut short' in w for w in opened.warnings)
    run = series_of_bag(opened)
    assert run.truncated and 0 < run.duration_s() < short_run.duration_s
    assert run.run_info is not None and run.run_info['scenario'] == 'synthetic'
    assert run.joint_t_s[0] == 0.0


def test_an_intact_mcap_without_metadata_yaml_is_read_with_its_custom_data(mcap_bag,
                                                                           tmp_path):
    bag = tmp_path / 'nometa'
    bag.mkdir()
    shutil.copy(_mcap(mcap_bag), bag)
    opened = open_bag(bag)
    assert not opened.truncated and opened.reader == 'mcap-scan'
    assert 'run_info' in opened.custom_data
    assert opened.message_count == sum(1 for _ in McapScan(_mcap(mcap_bag)).messages())
