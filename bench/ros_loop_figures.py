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


def lost_period_causes(starts_ns: Sequence[int] | np.ndarray, steps: dict[str, Sequence[int]],
                       lo_ns: int, hi_ns: int) -> dict[str, float]:
    """What each lost period of a recorded loop was, from its steps' times and counters.

    A lost period, start k -> start k+1 longer than 2 ms, has two parts that can make it
    long: step k running past deadline k+1 (its overrun), and start k+1 coming after it
    could (after both the deadline and step k's end: its lateness). It is `lost_in_step`
    when the overrun is the larger, else `lost_late_wake`.

    A long step is told apart by its thread's counters inside it: a major page fault
    (`lost_step_major_fault`: code or data read back from disk), a block (`..._blocked`: a
    voluntary switch, i.e. it waited on a lock such as the GIL, or on I/O), a preemption by
    the kernel (`..._preempted`), with `gc_ns` given a garbage collection of its process
    during it (`..._gc`: pure CPU, no counter sees it), or none of them (`..._unseen`: the
    thread ran on but its virtual CPU did not, the hypervisor's doing). A step can show
    several. A late start is `lost_wake_gil` when its thread switched voluntarily between
    step k's end and its start more often than the sleep explains (one switch when the loop
    slept, i.e. step k ended before deadline k+1; none when it did not), `lost_wake_preempted`
    when it was preempted then, else the machine's (`lost_wake_unseen`).

    Args:
        starts_ns: the loop's cycle starts (CLOCK_MONOTONIC ns), one per step.
        steps: per step, `end_ns`, `major_faults`, `blocked`, `preempted`, `wait_switches`,
            `wait_preempted`, `deadline_ns` (bench/ros_loop_record.py's `STEP_KEYS`), as long
            as `starts_ns`; without `wait_*` the late starts are not judged, without
            `deadline_ns` deadline k+1 is taken as start k + 1 ms; optional `gc_ns`, the
            process's collections as flat (start, end, generation) triples.
        lo_ns: the measured window's start: the periods with both starts in [lo_ns, hi_ns]
            are judged (as `period_figures` of `window_ns` counts them).
        hi_ns: its end.

    Returns:
        the counts above; `gc_collections` and `gc_max_ms`, the collections in the window
        and the longest; `step_p50_us` / `step_p99_us` / `step_max_us` of the steps in it.
    """
    s = np.asarray(starts_ns, dtype=np.int64)
    keys = ['end_ns', 'major_faults', 'blocked', 'preempted']
    keys += [k for k in ('wait_switches', 'wait_preempted', 'deadline_ns') if k in steps]
    arrays = {k: np.asarray(steps[k], dtype=np.int64) for k in keys}
    n = min(s.size, *(a.size for a in arrays.values()))
    s = s[:n]
    a = {k: v[:n] for k, v in arrays.items()}
    inside = (s >= lo_ns) & (s <= hi_ns)
    step_ns = a['end_ns'] - s
    if 'deadline_ns' in a:
        deadline = a['deadline_ns']
    else:
        deadline = np.concatenate([[s[0] if n else 0], s[:-1] + PERIOD_NS])
    out: dict[str, float] = {}
    idx = np.zeros(0, dtype=np.int64)
    if n >= 2:
        idx = np.flatnonzero((np.diff(s) > LOST_PERIOD_NS) & inside[:-1] & inside[1:])
    end_k, nxt = a['end_ns'][idx], idx + 1
    overrun = end_k - deadline[nxt]
    lateness = s[nxt] - np.maximum(end_k, deadline[nxt])
    in_step = overrun > lateness
    long_idx = idx[in_step]
    fault = a['major_faults'][long_idx] > 0
    blocked = a['blocked'][long_idx] > 0
    preempted = a['preempted'][long_idx] > 0
    out['lost_in_step'] = int(long_idx.size)
    out['lost_late_wake'] = int(idx.size - long_idx.size)
    out['lost_step_major_fault'] = int(np.count_nonzero(fault))
    out['lost_step_blocked'] = int(np.count_nonzero(blocked))
    out['lost_step_preempted'] = int(np.count_nonzero(preempted))
    if 'gc_ns' in steps:  # long steps with a garbage collection of their process inside
        g = np.asarray(steps['gc_ns'], dtype=np.int64).reshape(-1, 3)
        lo, hi = s[long_idx], a['end_ns'][long_idx]
        collected = np.array([bool(np.any((g[:, 0] < e) & (g[:, 1] > b))) for b, e in
                              zip(lo, hi, strict=True)], dtype=bool).reshape(-1)
        out['lost_step_gc'] = int(np.count_nonzero(collected))
        g_in = g[(g[:, 0] >= lo_ns) & (g[:, 0] <= hi_ns)]  # not the start-up's collect
        out['gc_max_ms'] = float((g_in[:, 1] - g_in[:, 0]).max() * 1e-6) if len(g_in) else 0.0
        out['gc_collections'] = len(g_in)
    else:
        collected = np.zeros(long_idx.size, dtype=bool)
    out['lost_step_unseen'] = int(np.count_nonzero(~(fault | blocked | preempted | collected)))
    if 'wait_switches' in a:
        wake = nxt[~in_step]  # the late start is the next step's
        slept = (a['end_ns'][wake - 1] < deadline[wake]).astype(np.int64)
        gil = a['wait_switches'][wake] > slept
        pre = a['wait_preempted'][wake] > 0
        out['lost_wake_gil'] = int(np.count_nonzero(gil))
        out['lost_wake_preempted'] = int(np.count_nonzero(pre))
        out['lost_wake_unseen'] = int(np.count_nonzero(~(gil | pre)))
    window_steps = step_ns[inside] * 1e-3
    for q, name in ((50, 'step_p50_us'), (99, 'step_p99_us')):
        out[name] = float(np.percentile(window_steps, q)) if window_steps.size else 0.0
    out['step_max_us'] = float(window_steps.max()) if window_steps.size else 0.0
    return out


def overlapping_period_us(starts_ns: Sequence[int] | np.ndarray,
                          other_starts_ns: Sequence[int] | np.ndarray) -> float:
    """The other loop's longest period overlapping this loop's longest one, µs (0: none).

    This loop's longest stall, was it the machine's? A same-window sentinel stalled as long
    at the same time says so; a sentinel that ran on (periods of ~1 ms then) says the stall
    was this loop's or its CPU's alone.
    """
    s = np.asarray(starts_ns, dtype=np.int64)
    o = np.asarray(other_starts_ns, dtype=np.int64)
    if s.size < 2 or o.size < 2:
        return 0.0
    k = int(np.argmax(np.diff(s)))
    lo, hi = s[k], s[k + 1]
    # other's periods [o[j], o[j+1]] with o[j] < hi and o[j+1] > lo
    j = np.flatnonzero((o[:-1] < hi) & (o[1:] > lo))
    if not j.size:
        return 0.0
    return float(np.max(o[j + 1] - o[j]) * 1e-3)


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
