"""Bridge core + (optional) mock on shared python-can buses, as the nodes host them (no rclpy)."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from typing import Any

import can

from hardware_bridge.bridge import BridgeConfig, BridgeCore, default_bus_factory
from hardware_bridge.codec.layout import BusConfig, BusLayout
from hardware_bridge.mock import MockConfig, MockHardware
from hardware_bridge.mock.calibrate import calibrated_to_mock

_ids = itertools.count()


def with_bus_override(layout: BusLayout, interface: str = '', channel: str = ''
                      ) -> BusLayout:
    """A bus layout with the python-can interface / channel replaced.

    Args:
        layout: the loaded layout (BridgeConfig.layout, MockConfig.layout).
        interface: '' keeps the file's; else every bus uses it ('socketcan', 'virtual').
        channel: '' keeps the file's; else the channel of the (single) bus, or a
            comma-separated list, one per bus in configuration order.

    Raises:
        ValueError: a channel list that does not match the number of buses.
    """
    buses = layout.buses
    channels = [c.strip() for c in channel.split(',')] if channel else []
    if channels and len(channels) != len(buses):
        msg = (f'channel {channel!r} names {len(channels)} channel(s) but the layout has '
               f'{len(buses)} bus(es) ({", ".join(b.name for b in buses)})')
        raise ValueError(msg)
    new = []
    for i, b in enumerate(buses):
        changes: dict[str, Any] = {}
        if interface:
            changes['interface'] = interface
        if channels:
            changes['channel'] = channels[i]
        new.append(dataclasses.replace(b, **changes))
    return dataclasses.replace(layout, buses=tuple(new))


def _open_virtual(channel: str, fd: bool) -> can.BusABC:
    return can.Bus(interface='virtual', channel=channel, fd=fd, receive_own_messages=False)


class Rig:
    """A bridge core, and with a mock its simulated robot on the same buses.

    With a mock the buses are python-can `virtual` ones private to this rig (a unique
    channel prefix), so several rigs in one process never hear each other.

    Args:
        config: the bridge configuration.
        mock_config: the mock's configuration, or None (real boards / another process).
        bus_factory: opens a bus of the layout (default python-can from the config).
        open_virtual: with a mock, opens a virtual bus (channel, fd) (default python-can's
            stock `virtual` interface).

    Attributes:
        config: the bridge configuration used (calibrated to the mock when there is one).
        bridge: the bridge core (not opened yet).
        mock: the mock or None.
    """

    def __init__(self, config: BridgeConfig, mock_config: MockConfig | None = None,
                 bus_factory: Callable[[BusConfig], can.BusABC] | None = None,
                 open_virtual: Callable[[str, bool], can.BusABC] | None = None) -> None:
        self.mock: MockHardware | None = None
        self._mock_buses: list[can.BusABC] = []
        self.prefix = ''

        factory = bus_factory or default_bus_factory
        if mock_config is not None:
            prefix = self.prefix = f'biped-rig{next(_ids)}-'

            opener = open_virtual or _open_virtual

            def factory(bus: BusConfig) -> can.BusABC:
                return opener(prefix + bus.channel, bus.fd)

            layout = mock_config.layout or config.layout
            self._mock_buses = [factory(b) for b in config.layout.buses]
            try:
                self.mock = MockHardware(dataclasses.replace(mock_config, layout=layout),
                                         buses=self._mock_buses)
            except Exception:
                self.close()
                raise
            config = calibrated_to_mock(config, self.mock)
        self.config = config
        self.bridge = BridgeCore(config, factory)
        self.mock_origin_s: float | None = None
        self._periods_run = 0  # by the last mock_cycle

    def mock_cycle(self, now_s: float, max_catch_up: int = 10) -> None:
        """Run the mock up to `now_s`; mock (scenario) time is 0 at the first call.

        The boards send every period whatever the PC does: when the caller comes late
        (a stalled thread), the mock runs the periods it missed (at most `max_catch_up`,
        a backlog the bridge reads within its per-cycle frame bound) so the bridge sees
        one frame per period, not one frame with several periods of motion; the periods
        before those are run by `MockHardware.skip` (their frames lost on the bus, the
        counters showing the gap).
        """
        if self.mock is None:
            return
        if self.mock_origin_s is None:
            self.mock_origin_s = now_s
        t = now_s - self.mock_origin_s
        period = 1.0 / self.config.loop_rate_hz
        last = self.mock.time_s
        missed = int((t - last) / period + 1e-9) - 1
        if missed > max_catch_up:  # a longer stall: the older frames are lost on the bus
            last = t - (max_catch_up + 1) * period
            self.mock.skip(last, missed - max_catch_up)
            missed = max_catch_up
        for i in range(1, missed + 1):
            self.mock.cycle(last + i * period)
        self.mock.cycle(t)
        self._periods_run = max(0, missed) + 1

    def mock_catch_up(self, read_s: float, max_catch_up: int = 10) -> None:
        """Before the bus read at `read_s`: the periods the boards sent since `mock_cycle`.

        A caller runs the mock, then takes the read's time; a thread stalled in between
        (preempted on a loaded machine) reads a bus on which real boards would have kept
        sending every period. Without them the late read finds the frames of one period
        and the next cycle, on time, the frames of the stall with their counters jumped:
        counter rejects that are no forger's (4 such stalls within 16 cycles read as
        `counter_conflict`). Nothing is run while `read_s` is within the period the mock
        last ran. The periods run by the last `mock_cycle` count against `max_catch_up`:
        one read never finds more than `max_catch_up` + 2 periods of frames (within the
        bridge's per-cycle frame bound, `rx_backlog`), the older ones lost on the bus.
        """
        if self.mock is None or self.mock_origin_s is None:
            return
        period = 1.0 / self.config.loop_rate_hz
        if read_s - self.mock_origin_s - self.mock.time_s >= period * (1.0 - 1e-6):
            self.mock_cycle(read_s, max(0, max_catch_up - self._periods_run))

    def bus_labels(self) -> dict[str, str]:
        """Every bus of the layout: its name -> `bus_label`."""
        return {b.name: self.bus_label(b) for b in self.config.layout.buses}

    def bus_label(self, bus: BusConfig) -> str:
        """The bus as the logs name it: 'socketcan/can0', or 'virtual/<private channel>'."""
        if self.mock is not None:
            return f'virtual/{self.channel_of(bus)}'
        return f'{bus.interface}/{bus.channel}'

    def channel_of(self, bus: BusConfig) -> str:
        """The python-can channel a bus of the layout is opened on (private with a mock)."""
        return self.prefix + bus.channel if self.mock is not None else bus.channel

    def close(self) -> None:
        """Close the bridge (its last zero frames) and the mock's buses."""
        if getattr(self, 'bridge', None) is not None:
            self.bridge.close()
        for b in self._mock_buses:
            b.shutdown()
        self._mock_buses = []
