"""What a topic's stamps and sequence numbers say of the messages lost between them."""

from __future__ import annotations

import numpy as np


def stamp_gaps(t_s: np.ndarray, period_s: float | None = None) -> dict[str, float]:
    """What a topic's sorted stamps say of messages lost between them.

    Args:
        t_s: the stamps, sorted, s.
        period_s: the topic's period (default: the median step of the stamps).

    Returns:
        messages; gaps (steps longer than 1.5 periods); missing (the periods those gaps
        skip: a step of k periods misses k - 1 messages); max_gap_s (the longest step).
    """
    steps = np.diff(t_s)
    if not steps.size:
        return {'messages': float(t_s.size), 'gaps': 0.0, 'missing': 0.0, 'max_gap_s': 0.0}
    period = float(period_s) if period_s else float(np.median(steps))
    over = steps[steps > 1.5 * period] if period > 0 else steps[:0]
    return {'messages': float(t_s.size), 'gaps': float(over.size),
            'missing': float(np.sum(np.rint(over / period) - 1.0)) if over.size else 0.0,
            'max_gap_s': float(steps.max())}


#: Sequences are uint32 and wrap: a step is taken modulo this.
SEQUENCE_MODULO = 2**32


def sequence_gaps(log_s: np.ndarray, sequence: np.ndarray,
                  period_s: float | None = None) -> dict[str, float]:
    """What a topic's message sequences say: messages lost, and periods the cycle missed.

    The recorders of this package put the number of the cycle record a message was made
    from in its MCAP sequence (uint32, wrapping). Messages in log-time order: a sequence
    step of one expected step (one record; at a decimated publish rate the median step)
    is contiguous, a longer one skips records the recorder lost. A log-time step over 1.5
    periods whose sequence is contiguous is a period the cycle itself missed (a deadline,
    no message lost).

    Args:
        log_s: the messages' log times, s (the sample stamps on this package's bags).
        sequence: their sequence fields, same order.
        period_s: the topic's period (default: the median log-time step).

    Returns:
        sequenced (1: the topic carries sequences, 0: all are 0 and nothing else is
        returned); seq_gaps (sequence steps over the expected one); lost (the records
        those skip); missed_gaps (log-time gaps with a contiguous sequence); missed_periods
        (the periods those skip); out_of_order (steps of 0 or backwards).
    """
    seq = np.asarray(sequence).astype(np.int64)
    if seq.size < 2 or not np.any(seq):
        return {'sequenced': 0.0}
    t = np.asarray(log_s, dtype=float)
    if np.any(np.diff(t) < 0):                   # a bag's topic is in log-time order
        order = np.argsort(t, kind='stable')
        t, seq = t[order], seq[order]
    d = np.diff(seq) % SEQUENCE_MODULO
    forward = (d > 0) & (d < SEQUENCE_MODULO // 2)
    expected = max(1.0, float(np.median(d[forward]))) if np.any(forward) else 1.0
    k = np.where(forward, np.rint(d / expected), 0.0)
    skipped = forward & (k > 1)
    steps = np.diff(t)
    period = float(period_s) if period_s else float(np.median(steps))
    missed = (steps > 1.5 * period) & forward & (k == 1) if period > 0 else \
        np.zeros(steps.shape, bool)
    return {'sequenced': 1.0, 'seq_gaps': float(np.count_nonzero(skipped)),
            'lost': float(np.sum(k[skipped] - 1.0)),
            'missed_gaps': float(np.count_nonzero(missed)),
            'missed_periods': float(np.sum(np.rint(steps[missed] / period) - 1.0))
            if np.any(missed) else 0.0,
            'out_of_order': float(np.count_nonzero(~forward))}
