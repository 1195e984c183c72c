"""replay: the recorded commands again, bit for bit, from the lockstep runner's bags.

Bag kinds here: the runner's MCAP bag, the same run rewritten as `ros2 bag record` writes
it (sqlite3, absolute topics, no custom_data, each message logged when a recorder would
receive it, topics interleaved by that time), and a runner bag cut short (its writer
killed). The suite's bag is in test/biped_balance/nodes/test_replay_suite.py.
"""

from __future__ import annotations

import dataclasses
import json
import random
import shutil
from pathlib import Path

import numpy as np
import pytest

from biped_balance.cli import main
from biped_balance.lab.replay import ReplayError, read_recording, replay_bag
from biped_balance.lab.tune import parameters_of, parameters_yaml, shipped_model


@pytest.fixture(scope='module')
def runner_bag(tmp_path_factory) -> Path:
    """The pilot slope for 4 s (hold 2 s, then the law), recorded by the lockstep runner."""
    from biped_balance.lockstep.runner import LockstepRunner
    from biped_balance.lockstep.scenarios import builtin_scenario

    run = dataclasses.replace(builtin_scenario('pilot-slope').runs[0], duration_s=4.0)
    bag = tmp_path_factory.mktemp('runner') / 'pilot'
    LockstepRunner(run, bag, stage_timing=False).run()
    return bag


def ros2_record_layout(src: Path, out: Path, seed: int = 1) -> Path:
    """`src` rewritten as `ros2 bag record -a` writes a live graph (sqlite3, rosbags writer).

    Absolute topic names, no custom_data (the run is only in the latched /run_info, which
    the recorder gets), every message logged 50-900 µs after its stamp (receive time), so
    the topics interleave out of publishing order; each topic keeps its own order.
    """
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin

    from biped_balance.report.bagio import open_bag, typestore

    bag = open_bag(src)
    rng = random.Random(seed)
    items = []
    last: dict[str, int] = {}
    for topic, msgtype, log_ns, raw in bag.messages(set(bag.topics)):
        t = max(log_ns + rng.randint(50_000, 900_000), last.get(topic, 0) + 1)
        last[topic] = t
        items.append((t, topic, msgtype, raw))
    items.sort(key=lambda x: x[0])
    with Writer(out, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=typestore())
                 for topic, msgtype in bag.topics.items()}
        for t, topic, _msgtype, raw in items:
            writer.write(conns[topic], t, raw)
    return out


def test_a_runner_bag_replays_bit_identical(runner_bag):
    r = replay_bag(runner_bag)
    s = r.summary()
    assert s['samples'] == 4000 and s['compared'] == 4000 and s['uncommanded'] == 0
    assert r.identical and s['differing_commands'] == 0 and s['exact_inputs']
    assert s['cop_identical']
    # the replay ran the law (not a stream of zeros compared with zeros)
    assert [st for _, st in r.states_replayed] == ['init', 'hold', 'balance']
    assert r.states_replayed == r.states_recorded
    assert np.max(np.abs(r.recorded)) > 0.1
    assert np.array_equal(r.recorded.view(np.uint64), r.replayed.view(np.uint64))


def test_the_float_clock_matters_a_runner_bag_with_ns_stamps_is_not_identical(runner_bag):
    """Why the runner's clock is rebuilt: ns / 1e9 is not the float k * 0.001 the cycle saw."""
    r = replay_bag(runner_bag, exact_clock=False)
    s = r.summary()
    assert not r.identical and not s['exact_inputs']
    assert 0.0 < s['max_abs_difference_nm'] < 1e-12   # last-bit differences, in the law
    assert r.first_difference_s >= 2.0                # HOLD's PD does not use dt


def test_a_ros2_bag_record_layout_replays_bit_identical(runner_bag, tmp_path):
    bag = ros2_record_layout(runner_bag, tmp_path / 'recorded')
    assert (bag / 'metadata.yaml').exists() and list(bag.glob('*.db3'))
    rec = read_recording(bag)
    assert rec.run_info['run'] == 'pilot-slope'  # from the /run_info topic only
    r = replay_bag(bag)
    assert r.samples == 4000 and r.identical and r.summary()['cop_identical']


def test_a_cut_bag_replays_to_the_cut_bit_identical(runner_bag, tmp_path):
    cut = tmp_path / 'cut'
    shutil.copytree(runner_bag, cut)
    (cut / 'metadata.yaml').unlink()  # the writer died: no metadata, no MCAP summary
    [mcap] = cut.glob('*.mcap')
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    r = replay_bag(cut)
    s = r.summary()
    assert s['truncated'] and 500 < r.samples < 4000
    assert r.identical and s['compared'] >= r.samples - 1
    full = replay_bag(runner_bag)
    n = len(r.t_s)
    assert np.array_equal(r.recorded, full.recorded[:n])


def test_new_parameters_change_the_commands_and_the_plot_is_written(runner_bag, tmp_path,
                                                                    capsys):
    from balance_controller.control_law import BalanceLaw

    model = shipped_model()
    laws = {'sagittal': BalanceLaw(kind='gc-cop', kd=0.2, kp=28.2, kf=60.0),
            'frontal': BalanceLaw(kind='gc-cop', kd=0.2, kp=28.2, kf=40.0)}
    params = tmp_path / 'new.yaml'
    params.write_text(parameters_yaml(parameters_of(laws, model), 'test'))
    plot = tmp_path / 'diff.png'
    code = main(['replay', str(runner_bag), '--params', str(params), '--plot', str(plot),
                 '--json'])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    # from the law's first cycles (the HOLD -> BALANCE switch is bumpless: same first torque)
    assert not s['identical'] and 2.0 <= s['first_difference_s'] <= 2.01
    assert s['per_joint']['left_ankle_pitch']['max_abs_nm'] > 0.01
    assert s['per_joint']['leg_swing']['max_abs_nm'] == 0.0  # the hips' PD is not a gain
    assert plot.stat().st_size > 10_000


def test_the_recorded_parameters_reproduce_and_exit_0(runner_bag, capsys):
    assert main(['replay', str(runner_bag)]) == 0
    assert 'bit-identical' in capsys.readouterr().out


def test_a_bag_without_run_info_needs_params(runner_bag, tmp_path):
    bare = tmp_path / 'bare'
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin

    from biped_balance.report.bagio import open_bag, typestore

    bag = open_bag(runner_bag)
    with Writer(bare, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {t: w.add_connection(t, m, typestore=typestore())
                 for t, m in bag.topics.items() if t != '/run_info'}
        for topic, _m, log_ns, raw in bag.messages(set(conns)):
            w.write(conns[topic], log_ns, raw)
    with pytest.raises(ReplayError, match='run_info'):
        replay_bag(bare)
    assert main(['replay', str(bare)]) == 2


def test_a_params_file_the_node_refuses_is_refused(runner_bag, tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/balance:\n  ros__parameters:\n    sagittal.kf: 500.0\n')
    assert main(['replay', str(runner_bag), '--params', str(bad)]) == 2
    assert 'unstable' in capsys.readouterr().err
