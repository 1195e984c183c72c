"""Shared by the hardware_bridge tests: the bridge and the mock back to back on one bus."""

from __future__ import annotations

import dataclasses
import itertools
import math
import os

import can
import pytest

from hardware_bridge.bridge import BridgeCore, load_bridge_config
from hardware_bridge.mock import MockHardware, default_layout, load_mock_config

#: Opt-in real SocketCAN: BIPED_BALANCE_VCAN=vcan0 (FD layout), =vcan0,vcan1 (classic too).
VCANS = [c for c in os.environ.get('BIPED_BALANCE_VCAN', '').split(',') if c]
DT = 0.001
_ids = itertools.count()


class BackToBack:
    """A bridge core and the mock on the same buses, stepped in lockstep.

    `wrap(bus, bus_config)` may replace each bus the bridge opens (a tap or a failing
    bus); `start_s` is the time of cycle 0; `intruder(bus_index)` opens one more virtual
    bus on a channel of the layout (another node on the same wire: it sees every frame
    the bridge and the mock send, and they see its frames).
    """

    def __init__(self, layout: str = 'fd', faults=(), transport: str = 'virtual', wrap=None,
                 start_s: float = 0.0) -> None:
        name = 'hardware_bridge.yaml' if layout == 'fd' else 'hardware_bridge_classic.yaml'
        self.config = load_bridge_config(name)
        mock_config = load_mock_config()
        if layout == 'classic':
            mock_config = dataclasses.replace(mock_config, layout=default_layout('classic'))
        mock_config = mock_config.with_faults(*faults)
        prefix = f'b2b{next(_ids)}-'

        bus_names = [b.name for b in self.config.layout.buses]

        def open_bus(bus_config):
            if transport == 'vcan':
                channel = VCANS[bus_names.index(bus_config.name)]
                return can.Bus(interface='socketcan', channel=channel, fd=bus_config.fd)
            return can.Bus(interface='virtual', channel=prefix + bus_config.channel,
                           fd=bus_config.fd)

        self.prefix = prefix
        self.mock_buses = [open_bus(b) for b in self.config.layout.buses]
        self.mock = MockHardware(mock_config, buses=self.mock_buses, start_s=start_s)
        self.extra: list[can.BusABC] = []

        def bridge_bus(bus_config):
            bus = open_bus(bus_config)
            return bus if wrap is None else wrap(bus, bus_config)

        self.start_s = start_s
        self.core = BridgeCore(self.config, bridge_bus)
        self.core.open(start_s)
        self.k = 0
        self.out = None
        self.commanding = True
        self.closed = False

    def command(self, t: float) -> list[float]:
        if self.out is None:
            return [0.0] * 6
        q = self.out.joint_state.position
        v = self.out.joint_state.velocity
        target = [0.0, 0.0, 0.03 * math.sin(2 * math.pi * 2 * t)] * 2
        target = [0.0, 0.0, target[2], target[2], 0.0, 0.0]
        return [4.0 * (target[j] - q[j]) - 0.1 * v[j] for j in range(6)]

    def intruder(self, bus_index: int = 0) -> can.BusABC:
        """Another node on bus `bus_index` of the layout (closed with the rig)."""
        b = self.config.layout.buses[bus_index]
        bus = can.Bus(interface='virtual', channel=self.prefix + b.channel, fd=b.fd)
        self.extra.append(bus)
        return bus

    def step(self, between=None):
        """One cycle: the mock, then `between()` (frames injected by the test), the bridge."""
        t = self.start_s + self.k * DT
        self.mock.cycle(t)
        if between is not None:
            between()
        self.out = self.core.cycle(t)
        if self.commanding:
            self.core.set_command(t, self.core.joint_names, self.command(t))
        self.k += 1
        return self.out

    def run_until(self, predicate, max_cycles: int):
        """Step until predicate(out) holds; return the cycle index or None."""
        for _ in range(max_cycles):
            out = self.step()
            if predicate(out):
                return self.k - 1
        return None

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.core.close()
        for b in self.mock_buses + self.extra:
            b.shutdown()


@pytest.fixture
def b2b():
    """Factory of BackToBack rigs, all closed at teardown."""
    made = []

    def make(*args, **kwargs):
        rig = BackToBack(*args, **kwargs)
        made.append(rig)
        return rig

    yield make
    for rig in made:
        rig.close()


