"""Mock hardware cycle time: read a command, physics of both planes, sensors, encode the frames.

The robot is kept standing by a joint PD computed outside the timed section (so the physics
never takes the cheap FALLEN path) on a moving ground with a lateral push, noise on. The
first `WARMUP_CYCLES` cycles run untimed (first calls, caches).
"""

from __future__ import annotations

import time

import can
import numpy as np

from biped_common.joints import JOINT_NAMES
from hardware_bridge.mock import MockConfig, MockHardware, PiecewiseLinear, Scenario

#: Cycles run before timing starts.
WARMUP_CYCLES = 500


def _commands(mock: MockHardware, counter: int) -> list[can.Message]:
    """A PD on the true ankle angles, as the bridge would send it (not timed)."""
    t = mock.truth()
    codes = {}
    for joint in JOINT_NAMES:
        q = t.joint_angle_rad[joint]
        w = t.joint_velocity_radps[joint]
        gains = (6.0, 0.3) if 'pitch' in joint else ((8.0, 0.3) if 'roll' in joint else (0, 0))
        tau = -(gains[0] * q + gains[1] * w)
        k = mock.drive.nm_per_code[JOINT_NAMES.index(joint)]
        codes[joint] = int(max(-32768, min(32767, round(tau / k))))
    out = []
    for group in mock.frames.command_groups:
        signals = {group.counter_signal: counter & 0xFF, group.status_signal: 1}
        for signal, j in group.channels:
            signals[signal] = codes[JOINT_NAMES[j]]
        out.append(mock.codec.encode(group.message, signals))
    return out


def _measure(cycles: int) -> np.ndarray:
    scenario = Scenario(ground_pitch=PiecewiseLinear([0.0, 1.0, 1.5], [0.0, -0.05, 0.0]),
                        push_y=PiecewiseLinear([0.0, 0.5, 1.0], [0.0, 2.0, 0.0]))
    mock = MockHardware(MockConfig(seed=1, scenario=scenario))
    dt = 0.001
    times = np.empty(cycles)
    clock = time.perf_counter_ns
    for k in range(1, WARMUP_CYCLES + cycles + 1):
        cmd = _commands(mock, k)
        t0 = clock()
        mock.step(k * dt, cmd)
        if k > WARMUP_CYCLES:
            times[k - 1 - WARMUP_CYCLES] = clock() - t0
    truth = mock.truth()
    if any(c.name == 'FALLEN' for c in truth.contact.values()):
        msg = 'the benchmark robot fell: the figures would not be representative'
        raise RuntimeError(msg)
    return times / 1000.0


def _measure_bus(cycles: int) -> np.ndarray:
    """The same cycle through python-can virtual buses (recv + send included)."""
    times = np.empty(cycles)
    with can.Bus(interface='virtual', channel='bench_mock', fd=True) as mock_bus, \
            can.Bus(interface='virtual', channel='bench_mock', fd=True) as bridge_bus:
        mock = MockHardware(MockConfig(seed=1), buses=[mock_bus])
        clock = time.perf_counter_ns
        for k in range(1, WARMUP_CYCLES + cycles + 1):
            for msg in _commands(mock, k):
                bridge_bus.send(msg)
            t0 = clock()
            mock.cycle(k * 0.001)
            if k > WARMUP_CYCLES:
                times[k - 1 - WARMUP_CYCLES] = clock() - t0
            while bridge_bus.recv(timeout=0.0) is not None:
                pass
    return times / 1000.0


def run(quick: bool = False) -> list[dict]:
    """Return the mock cycle figures (µs)."""
    cycles = 3000 if quick else 30000
    step_us = _measure(cycles)
    bus_us = _measure_bus(cycles // 3)
    return [
        {'name': 'mock.cycle_p50_us', 'value': float(np.percentile(step_us, 50)), 'unit': 'us'},
        {'name': 'mock.cycle_p99_us', 'value': float(np.percentile(step_us, 99)), 'unit': 'us'},
        {'name': 'mock.cycle_max_us', 'value': float(step_us.max()), 'unit': 'us'},
        {'name': 'mock.bus_cycle_p50_us', 'value': float(np.percentile(bus_us, 50)),
         'unit': 'us'},
        {'name': 'mock.bus_cycle_p99_us', 'value': float(np.percentile(bus_us, 99)),
         'unit': 'us'},
    ]


if __name__ == '__main__':
    for row in run(quick=False):
        print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}")
