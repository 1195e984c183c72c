"""The bridge's validated configuration, loaded from config/hardware_bridge*.yaml (ROS 2 params)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from hardware_bridge.calibration import DacCalibration, EncoderCalibration
from hardware_bridge.codec.layout import NODE_NAME, BusLayout, layout_from_params
from hardware_bridge.codec.params import ConfigError, Params, find_config_file

#: Default bridge parameter file (CAN FD, one bus).
DEFAULT_CONFIG: Final[str] = 'hardware_bridge.yaml'

#: Bridge node name; the DBC sender of the frames the bridge transmits.
BRIDGE_NODE: Final[str] = 'BRIDGE'

#: Partner value meaning "no partner joint".
NO_PARTNER: Final[str] = 'none'

#: Default fastest plausible joint speed, rad/s: about 3x the ~6 rad/s at which a 0.5 m
#: tall robot hits the ground when it falls (sqrt(2 g / L)), far above balancing motion.
DEFAULT_MAX_JOINT_SPEED_RADPS: Final[float] = 20.0

#: Default rail margin of the load-cell dead check: 1 % of a 16-bit converter's range.
DEFAULT_RAIL_MARGIN_COUNTS: Final[int] = 655


@dataclass(frozen=True)
class LoadCellConfig:
    """Load-cell calibration, positions and plausibility checks.

    Attributes:
        newtons_per_count: gain per cell, N/count.
        offset_counts: zero-load counts per cell (replaced by a tare).
        tare_samples: samples averaged by a tare.
        tare_max_force_n: a tare is refused while the total measured force exceeds this, N.
        x_in_sole_m: cell x in its sole frame, m.
        y_in_sole_m: cell y in its sole frame, m.
        dead_low_counts: a cell at or below this many counts ...
        dead_high_counts: ... or at or above this many ...
        dead_cycles: ... for this many samples in a row is dead (fault).
        stuck_cycles: identical counts for this many samples while another cell varies:
            stuck (fault); every cell of one frame identical for this many samples (its
            counter advancing): the frame's cells are frozen (fault).
        rail_margin_counts: a cell within this many counts of a rail (at or below
            `dead_low_counts + margin`, at or above `dead_high_counts - margin`) counts as
            at the rail for the dead check (a saturated amplifier reads just off the rail).
    """

    newtons_per_count: tuple[float, ...]
    offset_counts: tuple[float, ...]
    tare_samples: int
    tare_max_force_n: float
    x_in_sole_m: tuple[float, ...]
    y_in_sole_m: tuple[float, ...]
    dead_low_counts: int
    dead_high_counts: int
    dead_cycles: int
    stuck_cycles: int
    rail_margin_counts: int = 0


@dataclass(frozen=True)
class BridgeConfig:
    """Everything the bridge core needs.

    Attributes:
        layout: buses, DBC, codec, loop rate.
        joint_names: the configured joint set (a command must name exactly these).
        encoder_signals: DBC signal of each joint's encoder counter.
        dac_signals: DBC signal of each joint's DAC code.
        dac_ack_message: the D/A board's acknowledgement message ('' if none).
        cell_names: load-cell names; 'left_*' cells form the left foot, 'right_*' the right.
        cell_signals: DBC signal of each cell.
        load_cells: load-cell calibration and checks.
        encoders: per-joint encoder calibration.
        encoder_partners: per joint, the joint that must move with it (the other ankle of
            its plane), or 'none'.
        encoder_frozen_cycles: counter unchanged this many samples while the partner
            covered a range (highest - lowest count since the joint's last change) of
            `encoder_partner_motion_counts`: dead encoder (fault).
        encoder_partner_motion_counts: see above.
        max_step_counts: per joint, the largest plausible counter step in one cycle
            (`ceil(max_joint_speed_radps * counts_per_rad / loop_rate_hz)`, or the YAML's
            `encoders.max_step_counts` for every joint); a frame whose step exceeds it times
            the sample periods since the joint's last accepted sample (bridge cycles, board
            frames by the rolling counter or the stamps' time, whichever is most) is
            rejected (`encoder_jump`).
        velocity_cutoff_hz: differentiating filter cut-off, Hz.
        dacs: per-joint D/A conversion.
        command_timeout_s: maximum command age, s.
        board_silent_cycles: a board unheard for more cycles than this is a fault.
        max_counter_gap: a rolling counter may advance by 1..this (lost frames); other
            values (repeat, jump) reject the frame. At least `board_silent_cycles + 1`, so a
            board back within the silence tolerance is accepted on its first frame.
        counter_conflict_rejects: counter rejects of one message in this many distinct
            cycles ...
        counter_conflict_window_cycles: ... within this many cycles: two senders on one id
            (fault `counter_conflict`).
        shutdown_zero_cycles: cycles whose zero-torque frames must all be delivered on
            shutdown.
        shutdown_max_cycles: the shutdown gives up after this many cycles (frames that
            could not be sent are reported in the diagnostics).
        reopen_backoff_initial_s: first bus-reopen delay after an error, s.
        reopen_backoff_max_s: reopen delay cap (doubling), s.
        max_frames_per_cycle: frames read per bus per cycle at most.
        source: file the config came from.
    """

    layout: BusLayout
    joint_names: tuple[str, ...]
    encoder_signals: tuple[str, ...]
    dac_signals: tuple[str, ...]
    dac_ack_message: str
    cell_names: tuple[str, ...]
    cell_signals: tuple[str, ...]
    load_cells: LoadCellConfig
    encoders: tuple[EncoderCalibration, ...]
    encoder_partners: tuple[str, ...]
    encoder_frozen_cycles: int
    encoder_partner_motion_counts: int
    max_step_counts: tuple[int, ...]
    velocity_cutoff_hz: float
    dacs: tuple[DacCalibration, ...]
    command_timeout_s: float
    board_silent_cycles: int
    max_counter_gap: int
    shutdown_zero_cycles: int
    shutdown_max_cycles: int
    reopen_backoff_initial_s: float
    reopen_backoff_max_s: float
    max_frames_per_cycle: int
    source: str = ''
    counter_conflict_rejects: int = 4
    counter_conflict_window_cycles: int = 16

    @property
    def loop_rate_hz(self) -> float:
        """The cycle rate, Hz."""
        return self.layout.loop_rate_hz

    @property
    def command_timeout_cycles(self) -> int:
        """Cycles a command is used for at most: `round(command_timeout_s * loop_rate_hz)`."""
        return max(1, round(self.command_timeout_s * self.layout.loop_rate_hz))


def _signal_owner(layout: BusLayout) -> dict[str, str]:
    owner = {}
    for name in layout.codec.message_names:
        for sig in layout.codec.spec(name).signal_names:
            owner[sig] = name
    return owner


def bridge_config_from_params(params: Params, base_dir: Path | None = None) -> BridgeConfig:
    """Validate the bridge parameters and build its configuration.

    Raises:
        ConfigError: naming the offending key and the reason.
    """
    layout = layout_from_params(params, base_dir)
    codec = layout.codec
    owner = _signal_owner(layout)
    joints = params.get_strs('joint_names')
    n = len(joints)
    if n == 0 or len(set(joints)) != n:
        raise params.fail('joint_names', 'expected distinct, non-empty joint names')
    enc = params.get_strs('encoder_signals', length=n)
    dac = params.get_strs('dac_signals', length=n)
    cells = params.get_strs('cell_names')
    m = len(cells)
    if len(set(cells)) != m:
        raise params.fail('cell_names', 'cell names must be distinct')
    for foot in ('left', 'right'):
        if not any(c.startswith(f'{foot}_') for c in cells):
            raise params.fail('cell_names', f'no {foot}_* cell: both feet need cells')
    if any(not c.startswith(('left_', 'right_')) for c in cells):
        raise params.fail('cell_names', "every cell name must start with 'left_' or 'right_'")
    cell_sigs = params.get_strs('cell_signals', length=m)
    for key, sigs, tx in (('encoder_signals', enc, False), ('dac_signals', dac, True),
                          ('cell_signals', cell_sigs, False)):
        if len(set(sigs)) != len(sigs):
            raise params.fail(key, 'signals must be distinct')
        for i, s in enumerate(sigs):
            if s not in owner:
                raise params.fail(f'{key}[{i}]', f'signal {s} is in no message of the layout')
            senders = codec.spec(owner[s]).senders
            if tx != (BRIDGE_NODE in senders):
                what = 'sent by' if tx else 'received by'
                raise params.fail(
                    f'{key}[{i}]', f'signal {s} ({owner[s]}) is not a frame {what} {BRIDGE_NODE}'
                )
    # Encoder counters wrap on their raw bits and DAC codes are the converter's integers:
    # their DBC signals must be plain integers (scale 1, offset 0). Cell signals may carry
    # a scale / offset: the calibration applies to their physical value (raw * scale +
    # offset, in counts).
    for key, sigs in (('encoder_signals', enc), ('dac_signals', dac)):
        for i, s in enumerate(sigs):
            spec = next(x for x in codec.spec(owner[s]).signals if x.name == s)
            if not spec.is_identity:
                raise params.fail(
                    f'{key}[{i}]',
                    f'signal {s} has scale {spec.scale} / offset {spec.offset} in the DBC: '
                    'encoder counters and DAC codes must be raw integers (scale 1, offset 0)',
                )
    ack = params.get_str('dac_ack_message') if params.has('dac_ack_message') else ''
    if ack and ack not in codec.message_names:
        raise params.fail('dac_ack_message', f'{ack} is not a message of the layout')

    lc = 'load_cells'
    dead_low = params.get_int(f'{lc}.dead_low_counts', 0, lo=-(1 << 31), hi=1 << 32)
    dead_high = params.get_int(f'{lc}.dead_high_counts', 65535, lo=-(1 << 31), hi=1 << 32)
    if dead_high <= dead_low:
        raise params.fail(f'{lc}.dead_high_counts', 'must exceed dead_low_counts')
    load_cells = LoadCellConfig(
        newtons_per_count=params.get_floats(f'{lc}.newtons_per_count', m, lo=1e-12),
        offset_counts=params.get_floats(f'{lc}.offset_counts', m),
        tare_samples=params.get_int(f'{lc}.tare_samples', 200, lo=1, hi=1_000_000),
        tare_max_force_n=params.get_float(f'{lc}.tare_max_force_n', 5.0, lo=0.0, hi=1e4),
        x_in_sole_m=params.get_floats(f'{lc}.x_in_sole_m', m, lo=-1.0, hi=1.0),
        y_in_sole_m=params.get_floats(f'{lc}.y_in_sole_m', m, lo=-1.0, hi=1.0),
        dead_low_counts=dead_low,
        dead_high_counts=dead_high,
        dead_cycles=params.get_int(f'{lc}.dead_cycles', 3, lo=1, hi=100_000),
        stuck_cycles=params.get_int(f'{lc}.stuck_cycles', 50, lo=2, hi=1_000_000),
        rail_margin_counts=params.get_int(
            f'{lc}.rail_margin_counts', DEFAULT_RAIL_MARGIN_COUNTS, lo=0,
            hi=max(0, (dead_high - dead_low) // 4)),
    )

    e = 'encoders'
    # The counter width is the DBC signal's; a `counter_bits` in the YAML must agree.
    widths = [
        next(x for x in codec.spec(owner[s]).signals if x.name == s).length_bits for s in enc
    ]
    if params.has(f'{e}.counter_bits'):
        bits = params.get_int(f'{e}.counter_bits', lo=2, hi=64)
        for i, w in enumerate(widths):
            if w != bits:
                raise params.fail(
                    f'{e}.counter_bits',
                    f'{bits} bits, but DBC signal {enc[i]} ({joints[i]}) is {w} bits wide',
                )
    cpr = params.get_float(f'{e}.counts_per_motor_rev', lo=1.0)
    gears = params.get_floats(f'{e}.gear_ratio', n, lo=1e-6)
    signs = params.get_floats(f'{e}.sign', n, 1.0)
    zeros = params.get_floats(f'{e}.zero_offset_rad', n, 0.0, lo=-100.0, hi=100.0)
    encoders = []
    for i in range(n):
        try:
            encoders.append(EncoderCalibration(cpr, gears[i], signs[i], zeros[i], widths[i]))
        except ValueError as exc:
            raise params.fail(f'{e}.sign[{i}]', str(exc)) from None
    partners = params.get_strs(f'{e}.partner_joints', [NO_PARTNER] * n, length=n)
    for i, p in enumerate(partners):
        if p != NO_PARTNER and (p not in joints or p == joints[i]):
            raise params.fail(f'{e}.partner_joints[{i}]', f'{p!r} is not another joint')

    rate = layout.loop_rate_hz
    if params.has(f'{e}.max_step_counts'):
        max_step = (params.get_int(f'{e}.max_step_counts', lo=1, hi=1 << 62),) * n
        step_key = f'{e}.max_step_counts'
    else:
        speeds = params.get_floats(f'{e}.max_joint_speed_radps', n, DEFAULT_MAX_JOINT_SPEED_RADPS,
                                   lo=1e-3, hi=1e5)
        max_step = tuple(
            max(1, math.ceil(speeds[i] / abs(encoders[i].rad_per_count) / rate - 1e-9))
            for i in range(n)
        )
        step_key = f'{e}.max_joint_speed_radps'
    for i, w in enumerate(widths):
        half = 1 << (w - 1)
        if max_step[i] >= half:
            raise params.fail(
                step_key,
                f'{joints[i]}: a step of {max_step[i]} counts per cycle must be below half the '
                f'{w}-bit counter range ({half}): a larger step cannot be told from a '
                'wrap-around',
            )

    d = 'dac'
    effs = params.get_floats(f'{d}.efficiency', n, lo=1e-6, hi=1.0)
    limits = params.get_floats(f'{d}.torque_limit_nm', n, lo=1e-6, hi=1e4)
    code_min = params.get_int(f'{d}.code_min', -32768, hi=-1)
    code_max = params.get_int(f'{d}.code_max', 32767, lo=1)
    dacs = tuple(
        DacCalibration(
            gear_ratio=gears[i],
            efficiency=effs[i],
            torque_limit_nm=limits[i],
            torque_constant_nm_per_a=params.get_float(
                f'{d}.torque_constant_nm_per_a', lo=1e-9, hi=100.0
            ),
            amplifier_gain_a_per_v=params.get_float(
                f'{d}.amplifier_gain_a_per_v', lo=1e-9, hi=1000.0
            ),
            full_scale_v=params.get_float(f'{d}.full_scale_v', 10.0, lo=1e-6, hi=1000.0),
            code_min=code_min,
            code_max=code_max,
        )
        for i in range(n)
    )
    for s in dac:
        spec = next(x for x in codec.spec(owner[s]).signals if x.name == s)
        if code_min < spec.raw_min or code_max > spec.raw_max:
            raise params.fail(
                f'{d}.code_min',
                f'code range [{code_min}, {code_max}] exceeds signal {s} '
                f'[{spec.raw_min}, {spec.raw_max}]',
            )
        # The DBC [min|max] range (physical value of a code: code * scale + offset).
        for key, code in (('code_min', code_min), ('code_max', code_max)):
            phys = code * spec.scale + spec.offset
            if (spec.phys_min is not None and phys < spec.phys_min) or (
                spec.phys_max is not None and phys > spec.phys_max
            ):
                raise params.fail(
                    f'{d}.{key}',
                    f'code {code} is outside the DBC range [{spec.phys_min}, '
                    f'{spec.phys_max}] of signal {s}',
                )
    backoff0 = params.get_float('reopen_backoff_initial_s', 0.01, lo=1e-4, hi=60.0)
    zero_cycles = params.get_int('shutdown_zero_cycles', 10, lo=1, hi=10_000)
    # A bus receives one frame per board message per cycle: reading at most that many would
    # take a full queue for a backlog (rx_backlog) in normal operation; twice leaves room
    # for one late frame per message.
    rx_per_cycle = max(
        (sum(1 for m in bus.messages
             if BRIDGE_NODE not in layout.codec.spec(m).senders) for bus in layout.buses),
        default=1,
    )
    max_frames = params.get_int('max_frames_per_cycle', 64, lo=2 * rx_per_cycle, hi=100_000)
    silent = params.get_int('board_silent_cycles', 5, lo=1, hi=126)
    # A board silent for up to `silent` cycles is tolerated (a warning); the counter of its
    # first frame back then skips `silent` frames: that gap must be accepted, or the frame
    # is dropped and the tolerance is one cycle shorter than configured.
    gap = params.get_int('max_counter_gap', silent + 1, lo=1, hi=127)
    if gap < silent + 1:
        raise params.fail(
            'max_counter_gap',
            f'{gap} is below board_silent_cycles + 1 = {silent + 1}: the first frame of a '
            f'board back after {silent} silent cycles (tolerated) would be dropped',
        )
    conflict_n = params.get_int('counter_conflict_rejects', 4, lo=2, hi=1000)
    conflict_w = params.get_int('counter_conflict_window_cycles', 16, lo=conflict_n,
                                hi=100_000)
    return BridgeConfig(
        layout=layout,
        joint_names=joints,
        encoder_signals=enc,
        dac_signals=dac,
        dac_ack_message=ack,
        cell_names=cells,
        cell_signals=cell_sigs,
        load_cells=load_cells,
        encoders=tuple(encoders),
        encoder_partners=partners,
        encoder_frozen_cycles=params.get_int(f'{e}.frozen_cycles', 100, lo=2, hi=1_000_000),
        encoder_partner_motion_counts=params.get_int(
            f'{e}.partner_motion_counts', 50, lo=1, hi=1 << 30
        ),
        max_step_counts=max_step,
        velocity_cutoff_hz=params.get_float(f'{e}.velocity_cutoff_hz', 50.0, lo=1e-3, hi=1e5),
        dacs=dacs,
        command_timeout_s=params.get_float('command_timeout_s', 0.005, lo=1e-5, hi=10.0),
        board_silent_cycles=silent,
        max_counter_gap=gap,
        shutdown_zero_cycles=zero_cycles,
        shutdown_max_cycles=params.get_int(
            'shutdown_max_cycles', max(200, 2 * zero_cycles), lo=zero_cycles, hi=1_000_000
        ),
        reopen_backoff_initial_s=backoff0,
        reopen_backoff_max_s=params.get_float('reopen_backoff_max_s', 1.0, lo=backoff0, hi=3600),
        max_frames_per_cycle=max_frames,
        source=params.source,
        counter_conflict_rejects=conflict_n,
        counter_conflict_window_cycles=conflict_w,
    )


def load_bridge_config(
    path: str | Path = DEFAULT_CONFIG, *, check_budget: bool = True
) -> BridgeConfig:
    """Load and validate a bridge parameter YAML; refuse a layout over its bus-load budget.

    Args:
        path: a path, or a file name looked up with `find_config_file`.
        check_budget: refuse a layout over its bus-load budget (BusLoadError).

    Raises:
        ConfigError: missing file, bad or unknown key (named in the message and in
            `.key`; a misspelt key gets the closest known one suggested).
        BusLoadError: a bus over budget.
    """
    path = find_config_file(str(path))
    params = Params.load(path, NODE_NAME)
    config = bridge_config_from_params(params, path.parent)
    params.refuse_unused()
    if check_budget:
        config.layout.check_budget()
    return config


__all__ = [
    'BRIDGE_NODE',
    'DEFAULT_CONFIG',
    'BridgeConfig',
    'ConfigError',
    'LoadCellConfig',
    'bridge_config_from_params',
    'load_bridge_config',
]
