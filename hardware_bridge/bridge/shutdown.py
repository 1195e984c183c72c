"""The bridge's zero-torque shutdown cycles, for any driver of a BridgeCore (no ROS)."""

from __future__ import annotations

import time

from hardware_bridge.bridge.core import BridgeCore


def shutdown_cycles(bridge: BridgeCore, period_s: float, max_s: float = 5.0) -> None:
    """begin_shutdown() and run cycles at the period until the zero frames are delivered."""
    bridge.begin_shutdown()
    deadline = time.monotonic() + max_s
    next_t = time.monotonic()
    while not bridge.shutdown_complete and time.monotonic() < deadline:
        bridge.cycle(time.monotonic())
        next_t += period_s
        pause = next_t - time.monotonic()
        if pause > 0:
            time.sleep(pause)
