"""The figures of bench/ros_loop.py: cycle periods, sample-to-command ages, CPU and steal.

Pure arithmetic on recorded series and reads of /proc: no process is started here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

#: The loop period, ns.
PERIOD_NS = 1_000_000
#: A start-to-start period longer than this loses at least one cycle.
LOST_PERIOD_NS = 2_000_000


def period_figures(periods_ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """Period-error and lost-cycle figures of a series of start-to-start periods.

    Args:
        periods_ns: cycle start-to-start periods, ns.

    Returns:
        `period_err_p50_us`, `period_err_p99_us`, `period_err_max_us` (|period - 1 ms|) and
        `lost_cycles` (periods > 2 ms); zeros for an empty series.
    """
    p = np.asarray(periods_ns, dtype=np.int64)
    if p.size == 0:
        return {'period_err_p50_us': 0.0, 'period_err_p99_us': 0.0, 'period_err_max_us': 0.0,
                'lost_cycles': 0}
    err_us = np.abs(p - PERIOD_NS) * 1e-3
    return {
        'period_err_p50_us': float(np.percentile(err_us, 50)),
        'period_err_p99_us': float(np.percentile(err_us, 99)),
        'period_err_max_us': float(err_us.max()),
        'lost_cycles': int(np.count_nonzero(p > LOST_PERIOD_NS)),
    }


def lost_intervals_ns(starts_ns: Sequence[int] | np.ndarray) -> np.ndarray:
    """The (start, next start) pairs of the lost periods (longer than 2 ms), ns, shape (n, 2)."""
    s = np.asarray(starts_ns, dtype=np.int64)
    if s.size < 2:
        return np.zeros((0, 2), dtype=np.int64)
    lost = np.flatnonzero(np.diff(s) > LOST_PERIOD_NS)
    return np.column_stack([s[lost], s[lost + 1]])


def shared_lost_cycles(starts_ns: Sequence[int] | np.ndarray,
                       other_starts_ns: Sequence[int] | np.ndarray) -> int:
    """How many of a loop's lost periods overlap a lost period of another loop.

    Two loops in processes of their own that lose a period at the same time were stalled
    by the machine (a hypervisor's preemption of the whole VM, an interrupt storm); a loss
    of one alone was either the machine stalling only its CPU or the loop's own doing.

    Args:
        starts_ns: the loop's cycle starts, CLOCK_MONOTONIC ns, increasing.
        other_starts_ns: the other loop's, on the same clock.
    """
    mine = lost_intervals_ns(starts_ns)
    other = lost_intervals_ns(other_starts_ns)
    if not len(mine) or not len(other):
        return 0
    # other's intervals are sorted and disjoint: the last one starting before my end
    j = np.searchsorted(other[:, 0], mine[:, 1], side='left') - 1
    ok = j >= 0
    overlap = np.zeros(len(mine), dtype=bool)
    overlap[ok] = other[j[ok], 1] > mine[ok, 0]
    return int(np.count_nonzero(overlap))


def latency_figures(latency_ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """Sample-to-command p50 / p99 in µs (zeros for an empty series)."""
    a = np.asarray(latency_ns, dtype=np.float64) * 1e-3
    if a.size == 0:
        return {'sample_to_command_p50_us': 0.0, 'sample_to_command_p99_us': 0.0}
    return {'sample_to_command_p50_us': float(np.percentile(a, 50)),
            'sample_to_command_p99_us': float(np.percentile(a, 99))}


def proc_cpu_s(pid: int) -> float:
    """CPU time (utime + stime, all threads) of a live process, s, from /proc/<pid>/stat.

    Raises:
        OSError: no such process (or no /proc).
    """
    text = Path(f'/proc/{pid}/stat').read_text()
    # comm (field 2) may hold spaces and parentheses: split after its closing one
    rest = text[text.rindex(')') + 2:].split()
    utime, stime = int(rest[11]), int(rest[12])  # fields 14 and 15 of proc(5)
    return (utime + stime) / os.sysconf('SC_CLK_TCK')


def steal_s(stat_path: str | Path = '/proc/stat') -> float:
    """CPU time the hypervisor gave to others while this machine's CPUs wanted to run, s.

    The `steal` column (the 8th value) of the aggregate `cpu` line of proc(5)'s /proc/stat,
    summed over the CPUs; 0.0 where the line has no such column (bare metal reports 0 too).
    A virtual CPU taken away stops every thread on it: a cycle thread's wake-up, or the
    thread holding the GIL that the cycle thread waits for.

    Raises:
        OSError: the file cannot be read.
        ValueError: it has no aggregate `cpu` line.
    """
    for line in Path(stat_path).read_text().splitlines():
        fields = line.split()
        if fields and fields[0] == 'cpu':
            ticks = int(fields[8]) if len(fields) > 8 else 0
            return ticks / os.sysconf('SC_CLK_TCK')
    msg = f'{stat_path}: no aggregate cpu line'
    raise ValueError(msg)


def window_ns(values: Sequence[int], lo_ns: int, hi_ns: int) -> np.ndarray:
    """The values (ns) within [lo_ns, hi_ns], as an int64 array."""
    a = np.asarray(values, dtype=np.int64)
    return a[(a >= lo_ns) & (a <= hi_ns)]
