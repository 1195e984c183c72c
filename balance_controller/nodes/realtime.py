"""The real-time settings of a cycle thread: moved to `balance_controller.realtime` (no rclpy).

Kept so that existing imports work.
"""

from balance_controller.realtime import (  # noqa: F401 (re-exported)
    CPU_LATENCY_DEVICE,
    hold_cpu_latency,
    try_realtime,
)
