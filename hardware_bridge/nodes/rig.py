"""Bridge core + (optional) mock on shared python-can buses, as the nodes host them (no rclpy)."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from typing import Any

import can

from balance_controller.model.joints import JOINT_NAMES
from hardware_bridge.bridge import BridgeConfig, BridgeCore, default_bus_factory
from hardware_bridge.codec.layout import BusConfig, BusLayout
from hardware_bridge.mock import MockConfig, MockHardware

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


def calibrated_to_mock(config: BridgeConfig, mock: MockHardware) -> BridgeConfig:
    """The bridge configuration with encoder zero offsets = the mock's initial joint angles.

    As a lab calibrates at a known pose: joint position then reads the paper's ankle
    angle (the mock's counters start at an arbitrary count for the start-up posture).
    """
    angles = dict(zip(JOINT_NAMES, mock.physics.joint_angles_rad(), strict=True))
    encoders = tuple(dataclasses.replace(e, zero_offset_rad=float(angles[name]))
                     for e, name in zip(config.encoders, config.joint_names, strict=True))
    return dataclasses.replace(config, encoders=encoders)


class Rig:
    """A bridge core, and with a mock its simulated robot on the same buses.

    With a mock the buses are python-can `virtual` ones private to this rig (a unique
    channel prefix), so several rigs in one process never hear each other.

    Args:
        config: the bridge configuration.
        mock_config: the mock's configuration, or None (real boards / another process).
        bus_factory: opens a bus of the layout (default python-can from the config).

    Attributes:
        config: the bridge configuration used (calibrated to the mock when there is one).
        bridge: the bridge core (not opened yet).
        mock: the mock or None.
    """

    def __init__(self, config: BridgeConfig, mock_config: MockConfig | None = None,
                 bus_factory: Callable[[BusConfig], can.BusABC] | None = None) -> None:
        self.mock: MockHardware | None = None
        self._mock_buses: list[can.BusABC] = []
        self.prefix = ''

        factory = bus_factory or default_bus_factory
        if mock_config is not None:
            prefix = self.prefix = f'biped-rig{next(_ids)}-'

            def factory(bus: BusConfig) -> can.BusABC:
                return can.Bus(interface='virtual', channel=prefix + bus.channel, fd=bus.fd,
                               receive_own_messages=False)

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

    def mock_cycle(self, now_s: float) -> None:
        """Run the mock's cycle at `now_s`; mock (scenario) time is 0 at the first call."""
        if self.mock is None:
            return
        if self.mock_origin_s is None:
            self.mock_origin_s = now_s
        self.mock.cycle(now_s - self.mock_origin_s)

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
