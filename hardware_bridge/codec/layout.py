"""The bus layout: which DBC messages go on which CAN bus, and its bus-load check at start-up."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

from hardware_bridge.codec.busload import BusLoad, check_bus_loads, compute_bus_load
from hardware_bridge.codec.frames import CodecError, FrameCodec
from hardware_bridge.codec.params import ConfigError, Params, find_config_file

#: Node name of the bridge's parameter section.
NODE_NAME: Final[str] = 'hardware_bridge'

#: Default share of a bus the frame set may occupy, %.
DEFAULT_BUDGET_PERCENT: Final[float] = 70.0


@dataclass(frozen=True)
class BusConfig:
    """One CAN bus of the layout.

    Attributes:
        name: bus name (the YAML key under `buses`).
        interface: python-can interface ('socketcan', 'virtual', ...).
        channel: python-can channel ('can0', 'vcan0', a virtual channel name).
        fd: CAN FD bus.
        bitrate: nominal bit rate, bit/s.
        data_bitrate: FD data-phase bit rate, bit/s (== bitrate for classic CAN).
        budget_percent: bus-load budget, %.
        messages: the DBC messages carried by this bus.
    """

    name: str
    interface: str
    channel: str
    fd: bool
    bitrate: int
    data_bitrate: int
    budget_percent: float
    messages: tuple[str, ...]

    def bus_kwargs(self) -> dict[str, object]:
        """Keyword arguments for `can.Bus(**kwargs)` that open this bus."""
        kwargs: dict[str, object] = {
            'interface': self.interface,
            'channel': self.channel,
            'fd': self.fd,
        }
        if self.interface != 'virtual':
            kwargs['bitrate'] = self.bitrate
            if self.fd:
                kwargs['data_bitrate'] = self.data_bitrate
        return kwargs


@dataclass(frozen=True)
class BusLayout:
    """The buses, the DBC, the codec of all their messages and the loop rate.

    Attributes:
        dbc_path: the DBC file.
        loop_rate_hz: cycle rate; every message is sent once per cycle.
        buses: the buses in configuration order.
        codec: a codec restricted to the messages of the layout.
    """

    dbc_path: Path
    loop_rate_hz: float
    buses: tuple[BusConfig, ...]
    codec: FrameCodec

    def bus_of(self, message_name: str) -> BusConfig:
        """Return the bus that carries a message.

        Raises:
            KeyError: the message is on no bus.
        """
        for bus in self.buses:
            if message_name in bus.messages:
                return bus
        msg = f'message {message_name!r} is on no bus of the layout'
        raise KeyError(msg)

    def bus_loads(self) -> tuple[BusLoad, ...]:
        """Return the worst-case load of every bus at the loop rate."""
        out = []
        for bus in self.buses:
            specs = [self.codec.spec(m) for m in bus.messages]
            out.append(
                compute_bus_load(
                    bus.name,
                    [(s.name, s.length, s.is_fd, s.is_extended_id) for s in specs],
                    rate_hz=self.loop_rate_hz,
                    bitrate=bus.bitrate,
                    data_bitrate=bus.data_bitrate,
                    budget_percent=bus.budget_percent,
                )
            )
        return tuple(out)

    def check_budget(self) -> tuple[BusLoad, ...]:
        """Return the bus loads, or raise if a bus is over budget.

        Raises:
            BusLoadError: names the bus, its load, budget and frames.
        """
        loads = self.bus_loads()
        check_bus_loads(loads)
        return loads


def layout_from_params(params: Params, base_dir: Path | None = None) -> BusLayout:
    """Build (without the budget check) a bus layout from the bridge's parameters.

    Keys: `dbc_file` (with `base_dir`, the YAML's directory: an absolute path or a path
    relative to that directory only, a missing file is an error naming the path tried;
    without `base_dir`, parameters built in memory: a name looked up with
    `find_config_file`), `loop_rate_hz`, `bus_names`, and per bus
    `buses.<name>.{interface, channel, fd, bitrate, data_bitrate, load_budget_percent,
    messages}`.

    Raises:
        ConfigError: naming the offending key.
    """
    dbc_name = params.get_str('dbc_file')
    dbc_path = Path(dbc_name)
    if base_dir is not None:
        # From a YAML: the DBC it names, never a shipped one of the same name.
        if not dbc_path.is_absolute():
            dbc_path = base_dir / dbc_path
        if not dbc_path.is_file():
            msg = (
                f'DBC file not found: {dbc_path} (a relative dbc_file is resolved against '
                f"the YAML's directory {base_dir})"
            )
            raise params.fail('dbc_file', msg)
    else:
        try:
            dbc_path = find_config_file(dbc_name)
        except ConfigError as exc:
            raise params.fail('dbc_file', str(exc)) from None
    loop_rate_hz = params.get_float('loop_rate_hz', 1000.0, lo=1.0, hi=100_000.0)
    names = params.get_strs('bus_names')
    if not names or len(set(names)) != len(names):
        raise params.fail('bus_names', f'expected distinct bus names, got {list(names)}')
    buses_raw = params.raw('buses')
    if not isinstance(buses_raw, dict):
        raise params.fail('buses', 'expected a mapping of bus name -> settings')
    extra = sorted(set(buses_raw) - set(names))
    if extra:
        raise params.fail('buses', f'buses {extra} are not listed in bus_names')
    buses = []
    seen: dict[str, str] = {}
    for name in names:
        k = f'buses.{name}'
        fd = params.get_bool(f'{k}.fd', False)
        bitrate = params.get_int(f'{k}.bitrate', lo=10_000, hi=1_000_000)
        data_bitrate = params.get_int(f'{k}.data_bitrate', bitrate, lo=bitrate, hi=12_000_000)
        if not fd and data_bitrate != bitrate:
            raise params.fail(f'{k}.data_bitrate', 'a classic CAN bus has no data bit rate')
        messages = params.get_strs(f'{k}.messages')
        for m in messages:
            if m in seen:
                raise params.fail(f'{k}.messages', f'{m} is already on bus {seen[m]!r}')
            seen[m] = name
        buses.append(
            BusConfig(
                name=name,
                interface=params.get_str(f'{k}.interface', 'socketcan'),
                channel=params.get_str(f'{k}.channel'),
                fd=fd,
                bitrate=bitrate,
                data_bitrate=data_bitrate,
                budget_percent=params.get_float(
                    f'{k}.load_budget_percent', DEFAULT_BUDGET_PERCENT, lo=1.0, hi=100.0
                ),
                messages=messages,
            )
        )
    try:
        codec = FrameCodec.from_dbc(dbc_path, list(seen))
    except CodecError as exc:
        raise params.fail('buses', str(exc)) from None
    for bus in buses:
        for m in bus.messages:
            if codec.spec(m).is_fd and not bus.fd:
                raise params.fail(
                    f'buses.{bus.name}.messages', f'{m} is a CAN FD frame on a classic bus'
                )
    return BusLayout(dbc_path, loop_rate_hz, tuple(buses), codec)


def load_bus_layout(path: str | Path, *, check_budget: bool = True) -> BusLayout:
    """Load the bus layout from the bridge YAML and (by default) refuse one over budget.

    Args:
        path: the bridge parameter YAML, or a bare file name looked up with
            `find_config_file` (e.g. 'hardware_bridge.yaml').
        check_budget: raise `BusLoadError` when a bus exceeds its load budget.

    Raises:
        ConfigError: missing file or invalid key (named).
        BusLoadError: a bus is over its budget.
    """
    path = find_config_file(str(path))
    params = Params.load(path, NODE_NAME)
    layout = layout_from_params(params, path.parent)
    if check_budget:
        layout.check_budget()
    return layout
