"""DBC-driven CAN codec, bus layout and bus-load budget of the hardware bridge."""

from hardware_bridge.codec.busload import (
    BusLoad,
    BusLoadError,
    FrameLoad,
    check_bus_loads,
    classic_frame_bits,
    compute_bus_load,
    fd_frame_bits,
    frame_time_s,
)
from hardware_bridge.codec.frames import (
    BAD_FRAME_KINDS,
    CodecError,
    DecodeCounters,
    DecodedFrame,
    FrameCodec,
    FrameSpec,
    SignalSpec,
)
from hardware_bridge.codec.layout import BusConfig, BusLayout, layout_from_params, load_bus_layout
from hardware_bridge.codec.params import (
    CONFIG_DIR_ENV,
    ConfigError,
    Params,
    config_search_dirs,
    find_config_file,
)

__all__ = [
    'BAD_FRAME_KINDS',
    'CONFIG_DIR_ENV',
    'BusConfig',
    'BusLayout',
    'BusLoad',
    'BusLoadError',
    'CodecError',
    'ConfigError',
    'DecodeCounters',
    'DecodedFrame',
    'FrameCodec',
    'FrameLoad',
    'FrameSpec',
    'Params',
    'SignalSpec',
    'check_bus_loads',
    'classic_frame_bits',
    'compute_bus_load',
    'config_search_dirs',
    'fd_frame_bits',
    'find_config_file',
    'frame_time_s',
    'layout_from_params',
    'load_bus_layout',
]
