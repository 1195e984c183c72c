"""Bridge core cycle time (decode + calibrate + compute + encode), frames per cycle, bus load."""

from __future__ import annotations

import collections
import gc
import time

import can
import numpy as np

from hardware_bridge.bridge import BridgeCore, LiveLoop, load_bridge_config
from hardware_bridge.mock import MockHardware, load_mock_config


class MemoryBus(can.BusABC):
    """An in-memory bus stub: frames put in `rx` are received, sent frames go to `tx`."""

    def __init__(self, channel: str = 'memory', **kwargs) -> None:
        super().__init__(channel=channel)
        self.channel_info = channel
        self.rx: collections.deque[can.Message] = collections.deque()
        self.tx: list[can.Message] = []

    def _recv_internal(self, timeout):
        return (self.rx.popleft() if self.rx else None), False

    def send(self, msg: can.Message, timeout=None) -> None:
        """Keep the frame in `tx`."""
        self.tx.append(msg)


def _percentiles(samples_ns: list[int]) -> tuple[float, float, float]:
    a = np.asarray(samples_ns, dtype=float) * 1e-3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


def _run_memory(n_cycles: int) -> tuple[list[int], int, int]:
    """Lockstep bridge + mock, frames carried through in-memory stubs; time the bridge only.

    Returns:
        (cycle times ns, frames moved, measured cycles with the torque enabled: the full
        path, saturate + encode, not the cheaper zero-torque one).
    """
    config = load_bridge_config('hardware_bridge.yaml')
    buses: dict[str, MemoryBus] = {}

    def factory(bus_config) -> MemoryBus:
        buses[bus_config.name] = MemoryBus(bus_config.channel)
        return buses[bus_config.name]

    mock = MockHardware(load_mock_config())
    core = BridgeCore(config, factory)
    core.open(0.0)
    bus = buses['can0']
    names = core.joint_names
    samples: list[int] = []
    frames = 0
    enabled = 0
    sent: list[can.Message] = []
    gc.collect()
    try:
        for k in range(n_cycles):
            t = k * 1e-3
            for _, msg in mock.step(t, sent):
                bus.rx.append(msg)
            n_rx = len(bus.rx)
            t0 = time.perf_counter_ns()
            out = core.cycle(t)
            t1 = time.perf_counter_ns()
            q, v = out.joint_state.position, out.joint_state.velocity
            core.set_command(t, names, [-4.0 * q[j] - 0.1 * v[j] for j in range(6)])
            sent = list(bus.tx)
            bus.tx.clear()
            if k >= 10:
                samples.append(t1 - t0)
                frames += n_rx + len(sent)
                enabled += out.torque_enabled
    finally:
        core.close()
    return samples, frames, enabled


def _virtual_pair(prefix: str) -> tuple[BridgeCore, MockHardware, list[can.BusABC]]:
    """An opened bridge and the mock on python-can virtual buses named `prefix` + channel."""
    config = load_bridge_config('hardware_bridge.yaml')

    def open_bus(bus_config) -> can.BusABC:
        return can.Bus(interface='virtual', channel=prefix + bus_config.channel,
                       fd=bus_config.fd)

    mock_buses = [open_bus(b) for b in config.layout.buses]
    mock = MockHardware(load_mock_config(), buses=mock_buses)
    core = BridgeCore(config, open_bus)
    core.open(0.0)
    return core, mock, mock_buses


def _close(core: BridgeCore, mock_buses: list[can.BusABC]) -> None:
    core.close()
    for b in mock_buses:
        b.shutdown()


def _run_virtual(n_cycles: int) -> list[int]:
    """The same over python-can's virtual bus (its per-frame copies included)."""
    core, mock, mock_buses = _virtual_pair('bench-')
    names = core.joint_names
    samples = []
    try:
        for k in range(n_cycles):
            t = k * 1e-3
            mock.cycle(t)
            t0 = time.perf_counter_ns()
            out = core.cycle(t)
            t1 = time.perf_counter_ns()
            q, v = out.joint_state.position, out.joint_state.velocity
            core.set_command(t, names, [-4.0 * q[j] - 0.1 * v[j] for j in range(6)])
            if k >= 10:
                samples.append(t1 - t0)
    finally:
        _close(core, mock_buses)
    return samples


def _run_live(n_cycles: int):
    """Bridge + mock on a virtual bus under the live loop at 1 kHz (real clock and sleep)."""
    core, mock, mock_buses = _virtual_pair('bench-live-')
    names = core.joint_names
    start: list[float] = []

    def step(now_s: float) -> None:
        if not start:
            start.append(now_s)
        t = now_s - start[0]
        mock.cycle(t)
        out = core.cycle(t)
        q, v = out.joint_state.position, out.joint_state.velocity
        core.set_command(t, names, [-4.0 * q[j] - 0.1 * v[j] for j in range(6)])

    try:
        return LiveLoop(step, 0.001).run(n_cycles=n_cycles)
    finally:
        _close(core, mock_buses)


def run(quick: bool) -> list[dict]:
    """Return the bridge figures (printed by bench/run.py, never asserted)."""
    n = 3_000 if quick else 30_000
    samples, frames, enabled = _run_memory(n)
    p50, p99, mx = _percentiles(samples)
    v50, v99, vmax = _percentiles(_run_virtual(n // 3 if quick else n))
    loads = load_bridge_config('hardware_bridge.yaml').layout.bus_loads()
    classic = load_bridge_config('hardware_bridge_classic.yaml').layout.bus_loads()
    rows = [
        {'name': 'bridge.cycle_p50_us', 'value': p50, 'unit': 'us'},
        {'name': 'bridge.cycle_p99_us', 'value': p99, 'unit': 'us'},
        {'name': 'bridge.cycle_max_us', 'value': mx, 'unit': 'us'},
        {'name': 'bridge.cycle_virtual_bus_p50_us', 'value': v50, 'unit': 'us'},
        {'name': 'bridge.cycle_virtual_bus_p99_us', 'value': v99, 'unit': 'us'},
        {'name': 'bridge.cycle_virtual_bus_max_us', 'value': vmax, 'unit': 'us'},
        {'name': 'bridge.frames_per_cycle', 'value': frames / len(samples), 'unit': 'frames'},
        {'name': 'bridge.cycle_torque_enabled_percent', 'value': 100.0 * enabled / len(samples),
         'unit': '%'},
        {'name': 'bridge.bus_load_percent', 'value': loads[0].load_percent, 'unit': '%'},
    ]
    live = _run_live(500 if quick else 5_000)
    rows += [
        {'name': 'bridge.live_period_p50_us', 'value': live.period_p50_us, 'unit': 'us'},
        {'name': 'bridge.live_period_p99_us', 'value': live.period_p99_us, 'unit': 'us'},
        {'name': 'bridge.live_jitter_p99_us', 'value': live.jitter_p99_us, 'unit': 'us'},
        {'name': 'bridge.live_step_p99_us', 'value': live.cycle_p99_us, 'unit': 'us'},
        {'name': 'bridge.live_overruns', 'value': live.overruns, 'unit': 'cycles'},
        {'name': 'bridge.live_cycles', 'value': live.cycles, 'unit': 'cycles'},
    ]
    for b in classic:
        rows.append(
            {'name': f'bridge.classic_{b.bus}_bus_load_percent', 'value': b.load_percent,
             'unit': '%'}
        )
    return rows


if __name__ == '__main__':
    import sys

    for row in run(quick='--quick' in sys.argv):
        print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}")
