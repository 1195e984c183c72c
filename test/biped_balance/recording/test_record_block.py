"""RecordBlock: a tick's records in one struct call write the bag that one-by-one writes write."""

from __future__ import annotations

import math
import random

import pytest

from biped_balance.lockstep.messages import TICK_TOPICS, TickMessages
from biped_balance.recording import BagWriter, bag_summary, read_messages
from biped_balance.recording.record_block import RecordBlock
from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import json_string, rosbags_types
from biped_common.messages.cdr import Float64MultiArrayEncoder

TYPES = rosbags_types()
TICKS = 400
MARGIN = Float64MultiArrayEncoder(('a', 'b'))


def _tick_values(rng: random.Random, k: int) -> tuple:
    """One tick's message fields in the encoders' order (NaN and signed values in)."""
    n = len(JOINT_NAMES)

    def floats(m: int) -> tuple[float, ...]:
        return tuple(math.nan if rng.random() < 0.05 else rng.uniform(-1e3, 1e3)
                     for _ in range(m))

    return (floats(n), floats(n), floats(n), floats(3), floats(3), floats(3), floats(3),
            floats(len(CELL_NAMES)), floats(6), floats(n), floats(n), floats(n), floats(2),
            floats(2), floats(3), k * 1_000_000 - 400_000)


def _one_by_one(enc: TickMessages, ns: int, v: tuple) -> list[tuple[str, bytes]]:
    (pos, vel, eff, lf, lt, rf, rt, cells, cops, cmd, q, qd, cop, ground, push, cmd_ns) = v
    msgs = (enc.joint_states.encode(ns, pos, vel, eff), enc.left_wrench.encode(ns, lf, lt),
            enc.right_wrench.encode(ns, rf, rt), enc.load_cells.encode(cells),
            enc.base_cop.encode(ns, cops[0], cops[1], 0.0),
            enc.left_cop.encode(ns, cops[2], cops[3], 0.0),
            enc.right_cop.encode(ns, cops[4], cops[5], 0.0),
            enc.joint_commands.encode(cmd_ns, (), (), cmd),
            enc.truth_joint_states.encode(ns, q, qd),
            enc.base_cop.encode(ns, cop[0], cop[1], 0.0),
            enc.base_cop.encode(ns, ground[0], ground[1], 0.0), enc.base_cop.encode(ns, *push))
    return list(zip(TICK_TOPICS, msgs, strict=True))


def _packed(block: RecordBlock, ns: int, seq: int, v: tuple) -> bytes:
    (pos, vel, eff, lf, lt, rf, rt, cells, cops, cmd, q, qd, cop, ground, push, cmd_ns) = v
    sec, nsec = divmod(ns, 10**9)
    csec, cnsec = divmod(cmd_ns, 10**9)
    return block.pack(seq, ns, sec, nsec, *pos, *vel, *eff, sec, nsec, *lf, *lt,
                      sec, nsec, *rf, *rt, *cells, sec, nsec, cops[0], cops[1], 0.0,
                      sec, nsec, cops[2], cops[3], 0.0, sec, nsec, cops[4], cops[5], 0.0,
                      csec, cnsec, *cmd, sec, nsec, *q, *qd, sec, nsec, cop[0], cop[1], 0.0,
                      sec, nsec, ground[0], ground[1], 0.0, sec, nsec, *push)


def _write(bag, blocks: bool) -> dict[str, int]:
    """TICKS ticks, a margin every 3rd, a state now and then, one extra joint_states."""
    rng = random.Random(7)
    enc = TickMessages(True, TYPES, JOINT_NAMES, CELL_NAMES)
    with BagWriter(bag, chunk_bytes=4096) as w:  # many chunks: closes between blocks
        w.write('run_info', json_string(TYPES, {'run': 1}), 0)
        block = w.record_block(enc.block_layouts()) if blocks else None
        for k in range(TICKS):
            ns = 5_000_000_000 + k * 1_000_000
            v = _tick_values(rng, k)
            if block is None:
                w.write_many(ns, _one_by_one(enc, ns, v), k)
            else:
                w.write_block(ns, block, _packed(block, ns, k, v))
            if k % 3 == 0:
                w.write('balance/margin', MARGIN.encode((k, -k)), ns, k)
            if k in (5, 250):
                w.write('balance/state', json_string(TYPES, {'k': k}), ns)
            if k == 123:  # a block's channel written on its own: its index stays in order
                w.write('joint_states', enc.joint_states.encode(ns, *v[:3]), ns, 99)
        return w.message_counts


def test_a_block_writes_the_bytes_of_the_records_one_by_one(tmp_path) -> None:
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    counts_a = _write(tmp_path / 'a' / 'bag', blocks=False)
    counts_b = _write(tmp_path / 'b' / 'bag', blocks=True)
    assert counts_a == counts_b
    assert counts_b['/joint_states'] == TICKS + 1 and counts_b['/cop'] == TICKS
    for name in ('bag.mcap', 'metadata.yaml'):
        assert (tmp_path / 'a' / 'bag' / name).read_bytes() == \
            (tmp_path / 'b' / 'bag' / name).read_bytes(), name


def test_a_block_bag_reads_back_in_order(tmp_path) -> None:
    bag = tmp_path / 'bag'
    _write(bag, blocks=True)
    topics = bag_summary(bag)['topics']
    assert topics['/load_cells'][1] == TICKS and topics['/balance/margin'][1] == TICKS // 3 + 1
    stamps = [ns for _, ns, _ in read_messages(bag, ['/joint_states'])]
    assert stamps == sorted(stamps) and len(stamps) == TICKS + 1


def test_a_block_of_the_runner_is_the_runner_bag_one_by_one(tmp_path) -> None:
    """The lockstep runner's bag with its block and without it: the same file."""
    from dataclasses import replace

    from biped_balance.lockstep.runner import LockstepRunner
    from biped_balance.lockstep.scenarios import builtin_scenario

    spec = replace(builtin_scenario('pilot-slope').runs[0], duration_s=0.5)
    files = []
    for name, keep in (('a', True), ('b', False)):
        (tmp_path / name).mkdir()
        r = LockstepRunner(spec, tmp_path / name / 'bag', stage_timing=False)
        with r:
            assert r._block is not None
            if not keep:
                r._block = None  # the per-message path
            for _ in range(r.n_ticks):
                r.step()
        files.append((tmp_path / name / 'bag' / 'bag.mcap').read_bytes())
    assert files[0] == files[1]


def test_bad_blocks_and_block_data_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match='at least one channel'):
        RecordBlock([])
    with pytest.raises(ValueError, match='uint16'):
        RecordBlock([(70000, (b'\x00', 'd'))])
    for bad in ('4s', 'x', '0d', 'dd', 3):
        with pytest.raises(ValueError, match='struct code|bytes or struct'):
            RecordBlock([(1, (b'\x00\x01\x00\x00', bad))])
    block = RecordBlock([(1, (b'\x00\x01\x00\x00', '2d'))])
    assert block.size == 31 + 4 + 16 and block.n_values == 2
    with BagWriter(tmp_path / 'bag') as w:
        block = w.record_block([('balance/margin', MARGIN.parts)])
        data = block.pack(0, 1, 1.0, 2.0)
        with pytest.raises(ValueError, match='block of'):
            w.write_block(1, block, data[:-1])
        with pytest.raises(ValueError, match='stamp_ns'):
            w.write_block(-1, block, data)
        w.write_block(1, block, data)
        assert w.message_counts['/balance/margin'] == 1
    with pytest.raises(RuntimeError, match='not open'):
        w.write_block(2, block, data)
