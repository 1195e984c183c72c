"""Fixtures for the bridge tests: scripted fake boards on python-can virtual buses."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import can
import pytest

from hardware_bridge.bridge import BridgeConfig, BridgeCore, load_bridge_config
from hardware_bridge.codec import FrameCodec

_channel_ids = itertools.count()


class FakeBoards:
    """The A/D, counter and D/A boards as scripted senders on virtual buses.

    `cells` (counts per cell, config order) and `encoders` (raw counters per joint) are
    sent by `send()`; `commands()` returns the D/A frames the bridge sent, decoded. Like
    the real D/A board, the DAC_ACK names the counter of the last first-command frame
    received and sets its outputs-enabled bit (0x02) when every command frame's last
    status enabled the outputs (unless `status['DAC_ACK']` is set by the test).
    """

    def __init__(self, config: BridgeConfig, prefix: str) -> None:
        self.config = config
        self.codec = FrameCodec(config.layout.codec.database)
        self.prefix = prefix
        self.buses = {
            b.name: can.Bus(interface='virtual', channel=prefix + b.channel, fd=b.fd)
            for b in config.layout.buses
        }
        self.cells = [5000] * len(config.cell_names)
        self.encoders = [1000] * len(config.joint_names)
        self.status: dict[str, int] = {}
        self.counters: dict[str, int] = {}
        self.last_command = 0
        self.skip: set[str] = set()
        self.tx_names = [m for b in config.layout.buses for m in b.messages
                         if 'BRIDGE' in self.codec.spec(m).senders]
        self.enabled = dict.fromkeys(self.tx_names, False)
        self._pending: list[tuple[str, dict]] = []

    def factory(self, bus) -> can.BusABC:
        return can.Bus(interface='virtual', channel=self.prefix + bus.channel, fd=bus.fd)

    def frame(self, name: str, counter: int | None = None) -> can.Message:
        spec = self.codec.spec(name)
        cell_of = dict(zip(self.config.cell_signals, self.cells, strict=True))
        enc_of = dict(zip(self.config.encoder_signals, self.encoders, strict=True))
        values = {}
        for s in spec.signal_names:
            if s in cell_of:
                values[s] = cell_of[s]
            elif s in enc_of:
                values[s] = enc_of[s] % 65536
            elif s.endswith('_COUNTER'):
                c = self.counters.get(name, 0) if counter is None else counter
                values[s] = c % 256
            elif s.endswith('_STATUS'):
                ack = 2 if all(self.enabled.values()) else 0
                values[s] = self.status.get(name, ack if name == 'DAC_ACK' else 0)
            elif s.endswith('_LAST_COMMAND'):
                values[s] = self.last_command % 256
            else:
                values[s] = 0
        return self.codec.encode(name, values)

    def send(self, names=None) -> None:
        """Send one frame of every board message (or of `names`), counters +1."""
        self._pump()
        for bus_cfg in self.config.layout.buses:
            for name in bus_cfg.messages:
                if 'BRIDGE' in self.codec.spec(name).senders:
                    continue
                if (names is not None and name not in names) or name in self.skip:
                    continue
                self.buses[bus_cfg.name].send(self.frame(name))
                self.counters[name] = self.counters.get(name, 0) + 1

    def send_raw(self, bus_name: str, msg: can.Message) -> None:
        self.buses[bus_name].send(msg)

    def _pump(self) -> None:
        """Read the frames the bridge sent and latch them as the D/A board would."""
        for bus in self.buses.values():
            while (m := bus.recv(timeout=0.0)) is not None:
                d = self.codec.decode(m)
                assert d is not None, self.codec.counters.last_error
                self._pending.append((d.name, d.signals))
                if d.name in self.enabled:
                    sig = d.signals
                    status = next(v for k, v in sig.items() if k.endswith('_STATUS'))
                    self.enabled[d.name] = bool(status & 1)
                    if d.name == self.tx_names[0]:
                        self.last_command = next(
                            v for k, v in sig.items() if k.endswith('_COUNTER'))

    def commands(self) -> list[tuple[str, dict]]:
        """Drain the D/A frames the bridge sent: [(message name, signals)]."""
        self._pump()
        out, self._pending = self._pending, []
        return out

    def close(self) -> None:
        for bus in self.buses.values():
            bus.shutdown()


@pytest.fixture
def fd_config() -> BridgeConfig:
    return load_bridge_config('hardware_bridge.yaml')


@pytest.fixture
def classic_config() -> BridgeConfig:
    return load_bridge_config('hardware_bridge_classic.yaml')


@pytest.fixture
def rig(fd_config) -> Iterator[tuple[BridgeCore, FakeBoards]]:
    """A bridge core and fake boards on a fresh set of virtual channels (FD layout)."""
    boards = FakeBoards(fd_config, f'rig{next(_channel_ids)}-')
    core = BridgeCore(fd_config, boards.factory)
    core.open(0.0)  # before the boards send: a virtual bus only gets frames sent after it opened
    yield core, boards
    core.close()
    boards.close()


@pytest.fixture
def make_rig():
    """Build (core, boards) for any config; `wrap(bus, bus_config)` may replace each bus."""
    made = []

    def make(config: BridgeConfig, wrap=None):
        boards = FakeBoards(config, f'rig{next(_channel_ids)}-')

        def factory(bus_config):
            bus = boards.factory(bus_config)
            return bus if wrap is None else wrap(bus, bus_config)

        core = BridgeCore(config, factory)
        made.append((core, boards))
        core.open(0.0)
        return core, boards

    yield make
    for core, boards in made:
        core.close()
        boards.close()
