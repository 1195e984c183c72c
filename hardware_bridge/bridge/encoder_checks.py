"""Stage 1b of the bridge cycle: encoder samples checked, unwrapped, differentiated.

Per accepted frame (`take`): each joint's counter step must be within the joint's fastest
motion over the sample periods since its last accepted sample, else the frame is dropped
(`encoder_jump`); a joint "off track" (several rejected frames that follow each other: an
offset, e.g. a counter board reset) is only accepted again by a frame that jumps back. Per
cycle (`update`): the angle and the filtered velocity (EncoderUnwrapper and
DifferentiatingFilter inlined for speed; tested equal), then the dead-encoder check
(`check_frozen`: a joint unchanged while its partner ankle really moved, `encoder_frozen`).
"""

from __future__ import annotations

import math
from typing import Final

from biped_common.faults import Fault, FaultKind
from hardware_bridge.bridge.buses import TIME_EPS_S
from hardware_bridge.bridge.config import NO_PARTNER, BridgeConfig
from hardware_bridge.bridge.frames import RxMessage

#: Rejected encoder samples in a row from which a joint is "off track" (an offset, not a
#: spike): only a frame that jumps back within the joint's reach is accepted again.
OFFSET_FRAMES: Final[int] = 3

#: Tolerance on a step limit computed from a float number of sample periods, counts.
_PERIOD_EPS: Final[float] = 1e-6


class EncoderStage:
    """The joints' encoder state: counts, angles, velocities and the plausibility checks.

    `cycle` and `now_s` are the bridge cycle's (set by `begin_cycle`).

    Args:
        config: the bridge configuration.
    """

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        n = len(config.joint_names)
        self._n = n
        joint_index = {j: i for i, j in enumerate(config.joint_names)}
        self.cycle = 0
        self.now_s: float | None = None
        self._rad_per_count = [c.rad_per_count for c in config.encoders]
        self._zero_rad = [c.zero_offset_rad for c in config.encoders]
        self.last_raw: list[int | None] = [None] * n
        self._unwrapped = [0] * n
        self._max_step = list(config.max_step_counts)
        self.pos = list(self._zero_rad)
        self._vel = [0.0] * n
        self._vel_t: list[float | None] = [None] * n
        self._vel_dt = [-1.0] * n
        self._vel_a = [0.0] * n
        self._wc = 2.0 * math.pi * config.velocity_cutoff_hz
        self.fresh = [False] * n
        self._enc_heard = [0] * n  # cycle of each joint's last encoder sample
        self._off_run = [0] * n  # consecutive rejected (implausible) samples per joint
        self._any_off = False  # some joint has rejected samples (the slow path)
        self._rej_raw = [0] * n  # raw counts of the last rejected sample
        self._rej_cycle = [0] * n  # ... and its cycle
        self._rej_seq = [0] * n  # ... its message's frame sequence number
        self._rej_s = [0.0] * n  # ... and the stamp of its cycle
        self._rate_hz = config.loop_rate_hz
        self._cycle_step = [0] * n
        self._frozen_run = [0] * n
        # the partner's lowest / highest unwrapped counts since the joint's last change
        self._partner_lo = [0] * n
        self._partner_hi = [0] * n
        self._partner_pairs = [
            (j, joint_index[p])
            for j, p in enumerate(config.encoder_partners)
            if p != NO_PARTNER
        ]
        self.jump_event: Fault | None = None  # this cycle's encoder_jump
        self.implausible: dict[str, int] = {}  # frames dropped per message (diagnostics)

    def begin_cycle(self, cycle: int, now_s: float) -> None:
        """A new cycle: nothing fresh yet."""
        self.cycle = cycle
        self.now_s = now_s
        n = self._n
        self._cycle_step = [0] * n
        self.fresh = [False] * n
        self.jump_event = None

    def rezero(self) -> None:
        """Make the next encoder sample the new zero of every joint (as at start-up)."""
        n = self._n
        self.last_raw = [None] * n
        self._unwrapped = [0] * n
        self.pos = list(self._zero_rad)
        self._vel = [0.0] * n
        self._vel_t = [None] * n
        self._frozen_run = [0] * n
        self._partner_lo = [0] * n
        self._partner_hi = [0] * n
        self._off_run = [0] * n
        self._any_off = False

    def take(self, rx: RxMessage, values: tuple[int, ...]) -> bool:
        """Check a frame's encoder counts; apply them all, or none (False: frame dropped)."""
        last_raw = self.last_raw
        max_step = self._max_step
        any_off = self._any_off
        steps = []
        for j, s, mask, half in rx.encoders:
            raw = values[s] & mask
            lr = last_raw[j]
            d = 0 if lr is None else ((raw - lr + half) & mask) - half
            ms = max_step[j]
            # beyond one cycle's motion, or a joint off track: the full check
            if (d > ms or d < -ms or any_off) and not self._plausible(
                    rx, j, raw, d, mask, half):
                return False
            steps.append((j, raw, d))
        unwrapped = self._unwrapped
        cstep = self._cycle_step
        efresh = self.fresh
        heard = self._enc_heard
        cyc = self.cycle
        for j, raw, d in steps:
            last_raw[j] = raw
            unwrapped[j] += d
            cstep[j] += d
            efresh[j] = True
            heard[j] = cyc
        if any_off:
            off = self._off_run
            for j, _, _ in steps:
                off[j] = 0
            self._any_off = any(off)
        return True

    def update(self, now_s: float, faults: list[Fault]) -> None:
        """The cycle's angles and velocities (DifferentiatingFilter inlined); frozen check."""
        pos = self.pos
        vel = self._vel
        fresh = self.fresh
        vel_t = self._vel_t
        vel_dt = self._vel_dt
        vel_a = self._vel_a
        unwrapped = self._unwrapped
        k_rad = self._rad_per_count
        zero = self._zero_rad
        for j in range(self._n):
            if fresh[j]:
                x = k_rad[j] * unwrapped[j] + zero[j]
                t0 = vel_t[j]
                vel_t[j] = now_s
                if t0 is not None:
                    dt = now_s - t0
                    if dt > 0:
                        if abs(dt - vel_dt[j]) > TIME_EPS_S:  # exp only when T changes
                            vel_dt[j] = dt
                            vel_a[j] = math.exp(-self._wc * dt)
                        a = vel_a[j]
                        vel[j] = a * vel[j] + (1.0 - a) * (x - pos[j]) / dt
                pos[j] = x
        if self._partner_pairs:
            self._check_frozen(faults)

    def velocities(self) -> tuple[float, ...]:
        """The velocities to report this cycle.

        A joint whose frame is merely missing this cycle (jitter: a warning) keeps its last
        position and filtered velocity; once its frame is silent for more than
        `board_silent_cycles` (a fault, torque zero) it reports velocity 0, so a frozen
        velocity is never published as live.
        """
        vel = self._vel
        fresh = self.fresh
        if all(fresh):
            return tuple(vel)
        silent_before = self.cycle - self.config.board_silent_cycles
        heard = self._enc_heard
        return tuple(
            v if f or heard[j] >= silent_before else 0.0
            for j, (v, f) in enumerate(zip(vel, fresh, strict=True))
        )

    def _check_frozen(self, faults: list[Fault]) -> None:
        """The dead-encoder check: a joint unchanged while its partner ankle really moved.

        The partner's motion is the range (highest - lowest unwrapped counts) it covered
        since the joint's last change, not the sum of its |steps|: a still partner
        dithering across a count boundary (+1, -1, +1 ...) covers 1 count however long it
        dithers, so it never trips the check on a healthy, still joint, while real motion
        counts in full. The range rather than the net displacement |now - then|: a partner
        that swings out and back (rocking) while the joint shows nothing is caught too, and
        the range only grows, so once the partner moved `encoder_partner_motion_counts` the
        fault stays until the joint changes.
        """
        cfg = self.config
        fresh = self.fresh
        step = self._cycle_step
        unwrapped = self._unwrapped
        run = self._frozen_run
        lo = self._partner_lo
        hi = self._partner_hi
        frozen_n = cfg.encoder_frozen_cycles
        motion_n = cfg.encoder_partner_motion_counts
        for j, p in self._partner_pairs:
            u = unwrapped[p]
            if fresh[j] and step[j]:
                run[j] = 0
                lo[j] = hi[j] = u
                continue
            if fresh[j]:
                run[j] += 1
            if u < lo[j]:
                lo[j] = u
            elif u > hi[j]:
                hi[j] = u
            moved = hi[j] - lo[j]
            if run[j] >= frozen_n and moved >= motion_n:
                faults.append(Fault(
                    FaultKind.ENCODER_FROZEN,
                    f'{cfg.joint_names[j]} unchanged for {run[j]} samples while '
                    f'{cfg.joint_names[p]} moved through a range of {moved} counts'
                ))

    def _plausible(
        self, rx: RxMessage, j: int, raw: int, d: int, mask: int, half: int
    ) -> bool:
        """The full plausibility check of joint j's step `d`; False: frame rejected.

        Plausible: within the joint's fastest motion over the sample periods since its
        last accepted sample (`_periods_since`: so the true counts are accepted again
        after a spike, an outage or a stall of the bridge's own cycle, however the joint
        moved meanwhile); see `_back_on_track` for a joint whose last samples were
        rejected.
        """
        periods = self._periods_since(rx, self._enc_heard[j], rx.heard_seq, rx.heard_s)
        lim = math.ceil(self._max_step[j] * periods - _PERIOD_EPS)
        if self._off_run[j]:
            ok = self._back_on_track(rx, j, raw, d, lim, mask, half)
        else:
            ok = -lim <= d <= lim
        if not ok:
            self._reject_step(rx, j, raw, d, lim, periods)
        return ok

    def _periods_since(self, rx: RxMessage, cycle: int, seq: int, stamp_s: float | None
                       ) -> float:
        """Sample periods (at least 1) since a sample of `rx` taken in `cycle` at `stamp_s`.

        The most of three counts, each a lower bound of the time between the two samples
        that one failure mode hides from the others: the bridge's cycles (a board outage:
        its counter resumes +1 after it, but the joint moved meanwhile), the frames the
        board sent by its rolling counter, `seq` then (frames queued during a stall of
        the bridge's cycle and read in one cycle, one of them lost on the wire), and the
        time between the two cycles' stamps x the loop rate (a stall whose old frames were
        not queued: the newest frame's counter jump is a reject and resynchronises, so
        only the stamps tell that 50 ms went by in one cycle).
        """
        k = self.cycle - cycle
        frames = rx.seq - seq
        if frames > k:
            k = frames
        if stamp_s is not None:
            t = (self.now_s - stamp_s) * self._rate_hz  # type: ignore[operator]
            if t > k:
                return t
        return k if k > 1 else 1

    def _back_on_track(self, rx: RxMessage, j: int, raw: int, d: int, lim: int, mask: int,
                       half: int) -> bool:
        """After rejected frames of joint j: is this one plausible again?

        It must lie within the joint's reach from its last accepted sample (`d` within
        `lim`). After `OFFSET_FRAMES` or more rejected frames that followed each other
        smoothly (an offset, e.g. a counter board reset, not a spike), it must also jump
        back from them: a smooth continuation of the offset track is never taken for
        motion, however long the outage made the reach.
        """
        if d > lim or d < -lim:
            return False
        if self._off_run[j] < OFFSET_FRAMES:
            return True
        periods = self._periods_since(rx, self._rej_cycle[j], self._rej_seq[j], self._rej_s[j])
        back = ((raw - self._rej_raw[j] + half) & mask) - half
        reach = math.ceil(self._max_step[j] * periods - _PERIOD_EPS)
        return back > reach or back < -reach

    def _reject_step(self, rx: RxMessage, j: int, raw: int, d: int, lim: int, periods: float
                     ) -> None:
        """Drop a frame whose step of joint j is implausible; report it (fault)."""
        self.implausible[rx.name] += 1
        run = self._off_run[j] + 1
        self._off_run[j] = run
        self._any_off = True
        self._rej_raw[j] = raw
        self._rej_cycle[j] = self.cycle
        self._rej_seq[j] = rx.seq
        self._rej_s[j] = self.now_s  # type: ignore[assignment]
        held = (f'; {run} frames off track: counter board reset? rezero_encoders() with '
                'the outputs disabled' if run >= OFFSET_FRAMES else '')
        self.jump_event = Fault(
            FaultKind.ENCODER_JUMP,
            f'{self.config.joint_names[j]} jumped {d} counts (> {lim} in {periods:.4g} sample '
            f'period(s)) in {rx.name} (frame dropped{held})', subjects=(rx.name,))
