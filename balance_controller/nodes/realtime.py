"""Real-time settings of a cycle thread: SCHED_FIFO and the CPU wake-up latency (no rclpy)."""

from __future__ import annotations

import os
import sys
from typing import Final


def try_realtime(priority: int) -> str:
    """Ask SCHED_FIFO `priority` for the calling thread; return what was granted (text).

    Args:
        priority: 0 = do not ask (keep SCHED_OTHER).
    """
    if priority <= 0:
        return 'SCHED_OTHER (not requested)'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f'SCHED_OTHER (SCHED_FIFO {priority} refused: {exc})'
    return f'SCHED_FIFO {priority}'


#: The kernel's PM QoS interface: a process holding it open with a value asks every CPU to
#: wake from idle within that many µs (Documentation/power/pm_qos_interface.rst).
CPU_LATENCY_DEVICE: Final = '/dev/cpu_dma_latency'


def hold_cpu_latency(max_latency_us: int,
                     device: str | None = None) -> tuple[int | None, str]:
    """Ask the kernel for at most `max_latency_us` CPU wake-up latency (PM QoS).

    While the returned file descriptor stays open, idle CPUs use only the idle states
    that wake within that time (0: poll instead of halting: no C-state exit, and on a VM
    with the haltpoll driver no hypervisor round trip; measured here: a Python cycle after
    a 0.7 ms sleep ran 1.4x faster, the composed suite's CPU and period error fell). It
    holds for the whole machine and costs power; the kernel drops it when the fd closes
    (also when the process dies). Usually needs root or a udev rule on the device.

    Args:
        max_latency_us: the latency asked, µs (< 0: do not ask).
        device: the PM QoS device (None: `CPU_LATENCY_DEVICE`).

    Returns:
        (fd or None, what was granted, as text for the log).
    """
    if max_latency_us < 0:
        return None, 'cpu latency not requested'
    device = CPU_LATENCY_DEVICE if device is None else device
    try:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
    except OSError as exc:
        return None, f'cpu latency {max_latency_us} us refused ({device}: {exc.strerror})'
    try:
        os.write(fd, int(max_latency_us).to_bytes(4, sys.byteorder, signed=True))
    except OSError as exc:
        os.close(fd)
        return None, f'cpu latency {max_latency_us} us refused ({device}: {exc.strerror})'
    return fd, f'cpu latency <= {max_latency_us} us held'
