"""balance_suite record_dir: an MCAP bag written in-process from the publisher thread."""

from __future__ import annotations

import json
import time

import pytest


def test_record_dir_writes_a_bag_with_the_topics_and_the_run_info(ros_context, ros_spinning,
                                                                 tmp_path):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite
    from biped_balance.recording import bag_summary, read_messages
    from biped_common.messages import read_json_string

    s = BalanceSuite(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True), Parameter('publish_rate_hz', value=100.0),
        Parameter('record_dir', value=str(tmp_path))], node_overrides={
            'hardware_bridge': [Parameter('composed_command_timeout_s', value=0.5)],
            'balance': [Parameter('max_clock_step_s', value=0.5)]})
    with ros_spinning(ros_context, s.nodes):
        s.start()
        try:
            time.sleep(3.5)  # HOLD, then BALANCE, a /diagnostics or three
        finally:
            s.stop()
    [bag] = list(tmp_path.iterdir())
    summary = bag_summary(bag)
    run_info = json.loads(summary['custom_data']['biped_balance.run_info'])
    assert run_info['scenario_run'] == 'pilot-slope'
    # the buses as the run opened them: the mock's private virtual bus, not the file's can0
    assert run_info['bridge']['buses'] and all(
        b.startswith('virtual/biped-rig') for b in run_info['bridge']['buses']), run_info
    msgs = list(read_messages(bag))
    topics = {m[0] for m in msgs}
    for name in ('/joint_states', '/left_foot/wrench', '/load_cells', '/cop',
                 '/joint_commands', '/balance/state', '/run_info', '/diagnostics',
                 '/mock/truth/cop', '/balance/margin'):
        assert name in topics, (name, sorted(topics))
    info = next(m for m in msgs if m[0] == '/run_info')
    assert read_json_string(info[2])['mode'] == 'composed'
    n_js = sum(1 for m in msgs if m[0] == '/joint_states')
    assert n_js == pytest.approx(3.5 * 100, rel=0.5)
    # the MCAP sequence: the number (seq) of the cycle record each message was made from
    import numpy as np
    from mcap.reader import make_reader

    [mcap] = list(bag.glob('*.mcap'))
    by_topic: dict[str, list[tuple[int, int]]] = {}
    with mcap.open('rb') as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.sequence))
    js = by_topic['/joint_states']
    seqs = np.array([q for _, q in js])
    assert seqs.min() >= 1 and np.all(np.diff(seqs) > 0), seqs[:20]
    # 100 Hz of a 1 kHz cycle: some of the records (the step varies when the cycle misses
    # periods: the rate gate goes by time), never past the last one the cycle made
    assert seqs[-1] <= int(s.last_record['seq'])
    for topic in ('/cop', '/joint_commands', '/left_foot/wrench', '/mock/truth/cop'):
        assert by_topic[topic] == js, topic        # one record: one log time, one sequence
    assert {q for _, q in by_topic['/run_info']} == {0}     # not made from a record
    assert {q for _, q in by_topic['/diagnostics']} == {0}
    margin = np.array([q for _, q in by_topic['/balance/margin']])
    assert margin.min() >= 1 and np.all(np.diff(margin) > 0)
