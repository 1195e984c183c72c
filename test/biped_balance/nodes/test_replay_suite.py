"""replay of a real balance_suite bag: its recorded commands again, bit for bit.

The suite (in-process face, its cycle in a process of its own, the mock on a virtual bus)
records at the full 1 kHz; the bag's stamps are the cycle's `time.monotonic()` as integer
ns, which `replay` turns back into the same floats.
"""

from __future__ import annotations

import time

import numpy as np


def test_a_suite_bag_replays_bit_identical(ros_context, ros_spinning, tmp_path,
                                          tolerant_bridge):
    from rclpy.parameter import Parameter

    from biped_balance.lab.replay import replay_bag
    from biped_balance.nodes.suite import BalanceSuite

    s = BalanceSuite(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True), Parameter('record_dir', value=str(tmp_path))],
        node_overrides={
            'hardware_bridge': [Parameter('composed_command_timeout_s', value=0.5),
                                Parameter('config_file', value=str(tolerant_bridge))],
            'balance': [Parameter('max_clock_step_s', value=0.5),
                        Parameter('hold_duration_s', value=1.0)]})
    with ros_spinning(ros_context, s.nodes):
        s.start()
        try:
            time.sleep(3.0)  # HOLD 1 s, then the law
        finally:
            s.stop()
    cycles = int(s.last_record['seq'])  # the cycle's own count (the face's newest record)
    [bag] = list(tmp_path.iterdir())
    r = replay_bag(bag)
    summary = r.summary()
    assert summary['exact_inputs'] and summary['compared'] > 200, summary
    # a record the face lost would be a sample missing from the bag: the replay's dt then
    # differs from the cycle's (the reason is then in `samples` vs `cycles`)
    assert r.identical, {k: summary[k] for k in ('differing_commands', 'first_difference_s',
                                                  'max_abs_difference_nm', 'gaps',
                                                  'samples')} | {'cycles': cycles}
    assert summary['cop_identical']
    assert [st for _, st in r.states_replayed][:3] == ['init', 'hold', 'balance']
    assert np.max(np.abs(r.recorded)) > 0.01  # the law's torques, not zeros
