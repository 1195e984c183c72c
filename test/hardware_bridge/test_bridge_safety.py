"""The bridge's safety holes, each driven against the real bridge and mock over `virtual`.

Every test runs BridgeCore and MockHardware back to back (test_back_to_back.BackToBack) and
attacks them from the test: frames injected by another node on the same virtual channel
(`rig.intruder()`), a tap on the bridge's own bus (`TapBus`: records what the bridge sent,
makes a send or receive fail, or rewrites a received frame like a man in the middle), or
a bad call. The worst cases asserted here are the ones in docs/hardware-bridge.md.
"""

from __future__ import annotations

import math
from fractions import Fraction

import can
import numpy as np
import pytest

from hardware_bridge.bridge.core import ACK_LAG_FAULT, SEND_FAILS_BEFORE_REOPEN
from hardware_bridge.codec import CONFIG_DIR_ENV, FrameCodec, find_config_file
from hardware_bridge.mock import FaultSpec

DT = 0.001
WARM = 50  # cycles before an attack: the torque is enabled by then


class TapBus(can.BusABC):
    """The bridge's bus, tapped: records sends, can fail them, can rewrite received frames.

    Attributes:
        sent: (cycle tag, message) of every frame the bridge sent successfully.
        failed: (cycle tag, message) of every send that was made to fail.
        tag: set by the test before each cycle (the rig's cycle index).
        send_hook: called with each frame before it is sent; may raise.
        recv_hook: called with each received frame; returns the frame to deliver (or
            None to drop it); may raise.
        shutdown_error: raised by `shutdown()` (after the inner bus is closed) if set.
    """

    def __init__(self, inner: can.BusABC, send_hook=None, recv_hook=None) -> None:
        super().__init__(channel=inner.channel_info)
        self.inner = inner
        self.sent: list[tuple[int, can.Message]] = []
        self.failed: list[tuple[int, can.Message]] = []
        self.tag = 0
        self.send_hook = send_hook
        self.recv_hook = recv_hook
        self.shutdown_error: BaseException | None = None

    def send(self, msg, timeout=None):
        try:
            if self.send_hook is not None:
                self.send_hook(msg)
        except BaseException:
            self.failed.append((self.tag, msg))
            raise
        self.inner.send(msg, timeout)
        self.sent.append((self.tag, msg))

    def _recv_internal(self, timeout):
        while True:
            msg = self.inner.recv(timeout)
            if msg is None or self.recv_hook is None:
                return msg, False
            msg = self.recv_hook(msg)
            if msg is not None:
                return msg, False

    def shutdown(self):
        super().shutdown()
        self.inner.shutdown()
        if self.shutdown_error is not None:
            raise self.shutdown_error


def tapped(layout: str = 'fd', send_hook=None, recv_hook=None, **kwargs):
    """(rig kwargs, list of the TapBus objects the bridge opened)."""
    taps: list[TapBus] = []

    def wrap(bus, _bus_config):
        tap = TapBus(bus, send_hook, recv_hook)
        taps.append(tap)
        return tap

    return dict(layout=layout, wrap=wrap, **kwargs), taps


def warm_up(rig, n: int = WARM):
    for _ in range(n):
        out = rig.step()
    assert out.torque_enabled and out.faults == (), out.faults
    return out


def decoded(codec: FrameCodec, frames) -> list[tuple[str, dict]]:
    return [(d.name, d.signals) for _, m in frames if (d := codec.decode(m)) is not None]


def enabled_torque(name: str, sig: dict) -> bool:
    """An enabled D/A frame with a non-zero code."""
    if not name.startswith('DAC_COMMAND'):
        return False
    status = next(v for k, v in sig.items() if k.endswith('_STATUS'))
    codes = [v for k, v in sig.items() if not k.endswith(('_STATUS', '_COUNTER'))]
    return bool(status & 1) and any(codes)


def is_zero(name: str, sig: dict) -> bool:
    status = next(v for k, v in sig.items() if k.endswith('_STATUS'))
    codes = [v for k, v in sig.items() if not k.endswith(('_STATUS', '_COUNTER'))]
    return name.startswith('DAC_COMMAND') and not status & 1 and not any(codes)


def step_tagged(rig, taps, between=None):
    for tap in taps:
        tap.tag = rig.k
    return rig.step(between)


# -- 1. send errors: zero torque at once and every cycle, never an enabled frame ------------

def test_transient_send_error_retries_the_zero_frame_at_once_and_every_cycle(b2b) -> None:
    fail = {'n': 0}

    def hook(msg):
        if fail['n'] > 0:
            fail['n'] -= 1
            raise OSError(105, 'No buffer space available')

    kwargs, taps = tapped(send_hook=hook)
    rig = b2b(**kwargs)
    warm_up(rig)
    codec = rig.core._codec
    fail['n'] = 1  # one transient ENOBUFS on the next send (the enabled frame)
    k = rig.k
    out = step_tagged(rig, taps)
    assert not out.torque_enabled and 'bus_error' in out.fault_kinds()
    assert out.joint_state.effort == (0.0,) * 6
    this = decoded(codec, [f for f in taps[0].sent if f[0] == k])
    # the enabled frame failed; the zero frame (outputs disabled) went out in the same cycle
    assert [is_zero(n, s) for n, s in this] == [True]
    assert rig.core.diagnostics().buses_up == {'can0': True}  # not closed for a back-off
    for _ in range(5):  # latched: a zero frame every cycle
        k = rig.k
        out = step_tagged(rig, taps)
        this = decoded(codec, [f for f in taps[0].sent if f[0] == k])
        assert [is_zero(n, s) for n, s in this] == [True]
        assert not out.torque_enabled
    truth = rig.mock.truth()
    assert not truth.outputs_enabled and set(truth.dac_output_codes.values()) == {0}


def test_classic_failed_second_frame_leaves_no_enabled_first_frame(b2b) -> None:
    fail = {'n': 0}

    def hook(msg):
        if fail['n'] > 0 and msg.arbitration_id == 0x202:  # DAC_COMMAND_B
            fail['n'] -= 1
            raise can.CanOperationError('Transmit buffer full (simulated)')

    kwargs, taps = tapped('classic', send_hook=hook)
    rig = b2b(**kwargs)
    warm_up(rig)
    codec = rig.core._codec
    can1 = taps[1]
    fail['n'] = 1
    k = rig.k
    out = step_tagged(rig, taps)
    assert not out.torque_enabled and 'bus_error' in out.fault_kinds()
    this = decoded(codec, [f for f in can1.sent if f[0] == k])
    names = [n for n, _ in this]
    # A went out enabled before B failed; it is followed at once by zero A and zero B.
    assert names == ['DAC_COMMAND_A', 'DAC_COMMAND_A', 'DAC_COMMAND_B']
    assert [is_zero(n, s) for n, s in this] == [False, True, True]
    last = {n: s for n, s in this}
    assert all(is_zero(n, s) for n, s in last.items())
    rig.step()  # the mock latches this cycle's frames: A's last frame is the zero one
    truth = rig.mock.truth()
    assert not truth.outputs_enabled and set(truth.dac_output_codes.values()) == {0}


def test_persistent_send_failure_zero_retried_every_cycle_then_reopened(b2b) -> None:
    broken = {'on': False}

    def hook(msg):
        if broken['on']:
            raise can.CanOperationError('bus-off (simulated)')

    kwargs, taps = tapped(send_hook=hook)
    rig = b2b(**kwargs)
    warm_up(rig)
    broken['on'] = True
    k0 = rig.k
    for i in range(SEND_FAILS_BEFORE_REOPEN):
        out = step_tagged(rig, taps)
        assert not out.torque_enabled
        tries = [m for t, m in taps[0].failed if t == k0 + i]
        assert tries, i  # a (zero) frame tried in every cycle
        assert rig.core.diagnostics().buses_up['can0'] == (i < SEND_FAILS_BEFORE_REOPEN - 1)
    # closed after 10 failed cycles, reopened after the back-off (10 ms): a new tap
    for _ in range(15):
        out = step_tagged(rig, taps)
        assert not out.torque_enabled
    assert len(taps) == 2 and rig.core.diagnostics().bus_reopens == 1


# -- 2. a second sender on a sensor id ----------------------------------------------------

@pytest.mark.parametrize('period', [1, 2, 4])
def test_second_sender_on_a_sensor_id_is_a_fault(b2b, period) -> None:
    rig = b2b('fd')
    codec = FrameCodec(rig.config.layout.codec.database)
    evil = rig.intruder()
    warm_up(rig)
    n = 4  # counter_conflict_rejects (config/hardware_bridge.yaml)

    def forge():
        frames = []
        while (m := evil.recv(0.0)) is not None:
            frames.append(m)
        if (rig.k - onset) % period:
            return
        d = next(codec.decode(m) for m in frames if m.arbitration_id == 0x110)
        sig = dict(d.signals)
        sig['ENC_COUNTER'] = (sig['ENC_COUNTER'] + 1) % 256  # right after the board's
        sig['ENC_L_ANKLE_PITCH'] = (sig['ENC_L_ANKLE_PITCH'] + 100) % 65536
        evil.send(codec.encode('ENC_COUNTS', sig))

    onset = rig.k
    first = None
    for _ in range(40):
        out = rig.step(forge)
        if 'counter_conflict' in out.fault_kinds():
            first = rig.k - 1
            break
    # The first forged frame is taken (it is the next in sequence); the board's next frame
    # is then a repeat: a reject every `period` cycles, the fault at the n-th.
    assert first == onset + 1 + period * (n - 1)
    assert 'ENC_COUNTS counters rejected in 4 of the last' in ' '.join(out.faults)
    assert not out.torque_enabled


# -- 3. foreign frames on the bridge's own ids; the D/A acknowledgement ----------------------

def latched_with_an_intruder(b2b):
    """(rig, codec, intruder bus): the bridge latched at zero torque (command stopped)."""
    rig = b2b('fd')
    codec = FrameCodec(rig.config.layout.codec.database)
    evil = rig.intruder()
    warm_up(rig)
    rig.commanding = False
    rig.core.clear_command()
    rig.step()
    assert rig.core.latched_fault.startswith('command_missing')
    return rig, codec, evil


def test_intruder_on_the_dac_id_and_the_ack_it_causes_are_faults(b2b) -> None:
    rig, codec, evil = latched_with_an_intruder(b2b)
    forged = {s: 20000 for s in rig.config.dac_signals}
    forged.update({'DAC_COUNTER': 200, 'DAC_STATUS': 1})
    evil.send(codec.encode('DAC_COMMAND', forged))  # after the bridge's zero frame
    out = rig.step()
    truth = rig.mock.truth()
    assert truth.outputs_enabled and set(truth.dac_output_codes.values()) == {20000}
    kinds = out.fault_kinds()
    assert {'foreign_command', 'dac_ack_mismatch'} <= kinds
    assert any('DAC_COMMAND x1 received from another sender' in f for f in out.faults)
    assert any('reports outputs enabled by' in f for f in out.faults)
    out = rig.step()  # the bridge's zero frame wins again; the ack agrees
    assert 'dac_ack_mismatch' not in out.fault_kinds()
    assert not rig.mock.truth().outputs_enabled
    while (evil.recv(0.0)) is not None:
        pass
    assert rig.core.diagnostics().dac_ack_mismatches == 1


def test_forged_ack_enable_bit_is_compared_with_what_was_sent(b2b) -> None:
    rig, codec, evil = latched_with_an_intruder(b2b)
    rig.step()  # the bridge sends zero frames with the outputs disabled
    seen = {}

    def forge_ack():
        while (m := evil.recv(0.0)) is not None:
            if (d := codec.decode(m)) is not None:
                seen[d.name] = d.signals
        ack = dict(seen['DAC_ACK'])
        ack['DACACK_COUNTER'] = (ack['DACACK_COUNTER'] + 1) % 256
        ack['DACACK_STATUS'] = 0x02  # "outputs enabled" for the bridge's last zero frame
        evil.send(codec.encode('DAC_ACK', ack))

    out = rig.step(forge_ack)
    last = seen['DAC_COMMAND']['DAC_COUNTER']
    assert (f'dac_ack_mismatch: the D/A board reports outputs enabled by command {last}, '
            'sent with the outputs disabled') in out.faults


def test_forged_ack_saturation_is_compared_with_the_codes_sent(b2b) -> None:
    rig, codec, evil = latched_with_an_intruder(b2b)
    rig.step()
    seen = {}

    def forge_ack():  # consistent enable bit and counter, but every channel "at full scale"
        while (m := evil.recv(0.0)) is not None:
            if (d := codec.decode(m)) is not None:
                seen[d.name] = d.signals
        ack = dict(seen['DAC_ACK'])
        ack['DACACK_COUNTER'] = (ack['DACACK_COUNTER'] + 1) % 256
        ack['DACACK_SATURATED'] = 0x3F
        evil.send(codec.encode('DAC_ACK', ack))

    out = rig.step(forge_ack)
    last = seen['DAC_ACK']['DACACK_LAST_COMMAND']
    assert (f'dac_ack_mismatch: the D/A board reports channels 0x3F at the end of their '
            f'range, which command {last} did not put there') in out.faults


def test_commanded_saturation_acknowledged_is_no_mismatch(b2b, tmp_path, monkeypatch) -> None:
    # Pitch limits above the D/A range (1.572 N m at 10 V): the codes clip at 32767 and the
    # mock's ack reports those channels saturated, as commanded.
    for name in ('hardware_bridge.yaml', 'biped_io_fd.dbc', 'mock_hardware.yaml'):
        text = find_config_file(name).read_text()
        if name == 'hardware_bridge.yaml':
            old = 'torque_limit_nm: [2.5, 2.5, 1.2, 1.2, 4.0, 4.0]'
            assert old in text
            text = text.replace(old, 'torque_limit_nm: [2.5, 2.5, 2.0, 2.0, 4.0, 4.0]')
        (tmp_path / name).write_text(text)
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path))
    rig = b2b('fd')
    warm_up(rig)
    rig.commanding = False
    saturated = set()
    for _ in range(4):
        t = rig.start_s + (rig.k - 1) * DT
        rig.core.set_command(t, rig.core.joint_names, [0.0, 0.0, 2.0, 2.0, 0.0, 0.0])
        out = rig.step()
        assert out.faults == () and out.torque_enabled, out.faults
        saturated |= out.warning_kinds()
    assert 'dac_saturated' in saturated
    assert rig.core.diagnostics().dac_saturated_mask == 0b1100


def test_ack_lag_beyond_the_bound_is_a_fault(b2b) -> None:
    k0 = 200
    rig = b2b(faults=[FaultSpec('drop_frame', 'DAC_COMMAND', k0 * DT, (k0 + 30) * DT)])
    first = rig.run_until(lambda out: 'dac_ack_mismatch' in out.fault_kinds(), 400)
    # The mock drops the frames it reads from cycle k0 on: those the bridge sent from
    # cycle k0 - 1 on. The ack of cycle k names the command of cycle k0 - 2, whose lag
    # behind the bridge's last frame (cycle k - 1) is k - k0 + 1.
    assert first == k0 + ACK_LAG_FAULT - 1
    assert f'is {ACK_LAG_FAULT} frames old' in ' '.join(rig.out.faults)


# -- 4. time ------------------------------------------------------------------------------

def test_frozen_clock_is_a_fault(b2b) -> None:
    rig = b2b('fd')
    warm_up(rig)
    t = rig.start_s + (rig.k - 1) * DT
    for i in range(2000):
        rig.mock.cycle(t)
        out = rig.core.cycle(t)
        rig.core.set_command(t, rig.core.joint_names, [0.1] * 6)  # a "fresh" command
        assert not out.torque_enabled, i
        assert 'clock_stalled' in out.fault_kinds()
    assert rig.core.diagnostics().clock_stalls == 2000


def test_command_timeout_counts_cycles_under_a_crawling_clock(b2b) -> None:
    rig = b2b('fd')
    warm_up(rig)
    rig.commanding = False
    t = rig.start_s + (rig.k - 1) * DT
    rig.core.set_command(t, rig.core.joint_names, [0.1] * 6)
    enabled = []
    for _ in range(50):  # 1 us per cycle: the stamp never gets 5 ms old
        t += 1e-6
        rig.mock.cycle(t)
        enabled.append(rig.core.cycle(t).torque_enabled)
    assert enabled == [True] * 5 + [False] * 45  # command_timeout_cycles = 5


@pytest.mark.parametrize('start_s', [0.0, 0.1, 1.7, 123.456, 10000.7])
def test_enabled_cycles_after_the_last_command_do_not_depend_on_rounding(b2b, start_s) -> None:
    """4 or 5 with the age in seconds alone (float sums of absolute times); always 5 now."""
    counts = set()
    for stop in range(WARM, WARM + 12):
        rig = b2b('fd', start_s=start_s)
        for _ in range(stop):
            rig.step()
        rig.commanding = False
        after = [rig.step().torque_enabled for _ in range(8)]
        rig.close()
        counts.add(after.index(False))
    assert counts == {5}  # command_timeout_cycles = round(5 ms x 1 kHz)


# -- 5. encoders: plausible motion, and recovery without a rezero ---------------------------

def mitm_rig(b2b, name: str, edit):
    """A warmed-up rig whose bridge receives frame `name` rewritten from now on.

    `edit(signals)` returns the signals to deliver instead (None: the frame as it is), like
    a man in the middle between the board and the bridge.
    """
    holder = []

    def hook(msg):
        rig = holder[0] if holder else None
        if rig is None or rig.k < rig.onset or msg.arbitration_id != frame_id:
            return msg
        d = rig.core._codec.decode(msg)
        sig = None if d is None else edit(dict(d.signals))
        return msg if sig is None else rig.core._codec.encode(name, sig)

    kwargs, _ = tapped(recv_hook=hook)
    rig = b2b(**kwargs)
    frame_id = rig.config.layout.codec.spec(name).frame_id
    rig.onset = 10**9
    holder.append(rig)
    warm_up(rig)
    rig.onset = rig.k
    return rig


def test_encoder_spike_inside_the_old_limit_is_rejected_and_recovered(b2b) -> None:
    left = {'frames': 3}

    def spike(sig):  # +3999 counts = 0.449 rad in 1 ms (old limit 4000), for 3 frames
        if left['frames'] <= 0:
            return None
        left['frames'] -= 1
        sig['ENC_L_ANKLE_PITCH'] = (sig['ENC_L_ANKLE_PITCH'] + 3999) % 65536
        return sig

    rig = mitm_rig(b2b, 'ENC_COUNTS', spike)
    before = rig.out.joint_state
    for _ in range(3):
        out = rig.step()
        assert 'encoder_jump' in ' '.join(out.faults) and not out.torque_enabled
        assert abs(out.joint_state.position[2] - before.position[2]) < 0.01
        assert abs(out.joint_state.velocity[2]) < 2.0  # not the 120 rad/s of the spike
    for _ in range(3):  # true frames again: taken at once, no rezero
        out = rig.step()
        assert 'encoder_jump' not in out.fault_kinds()
    truth = rig.mock.truth()
    k = 2 * math.pi / (2000 * 28)
    assert out.joint_state.position[2] == pytest.approx(
        truth.joint_angle_rad['left_ankle_pitch'], abs=2 * k)
    assert out.fault_kinds() == {'fault_latched'}
    rig.core.reset_faults()
    out = rig.step()
    assert out.torque_enabled and out.faults == ()


# -- 6. load cells: a frozen board, cells near the rails ------------------------------------

def test_frozen_load_cell_board_is_a_fault(b2b) -> None:
    frozen: dict = {}

    def freeze(sig):  # every cell stuck at its onset value, the counter keeps counting
        if not frozen:
            frozen.update({s: v for s, v in sig.items() if s.startswith('LC_')})
        sig.update(frozen)
        return sig

    rig = mitm_rig(b2b, 'ADC_LOADCELLS', freeze)
    first = rig.run_until(lambda out: 'load_cells_frozen' in out.fault_kinds(), 200)
    assert first == rig.onset + rig.config.load_cells.stuck_cycles
    assert 'all 8 cells of ADC_LOADCELLS (ADC_BOARD) unchanged for 50 samples' in ' '.join(
        rig.out.faults)


def test_load_cell_near_full_scale_is_dead(b2b) -> None:
    rig = mitm_rig(b2b, 'ADC_LOADCELLS', lambda sig: {**sig, 'LC_R_FL': 65534})  # 1 below
    first = rig.run_until(lambda out: 'load_cell_dead' in out.fault_kinds(), 20)
    assert first == rig.onset + rig.config.load_cells.dead_cycles - 1
    assert 'right_front_left at 65534 counts for 3 samples' in ' '.join(rig.out.faults)


# -- 7. command types -----------------------------------------------------------------------

BAD = [True, np.bool_(True), '1e3', 10**400, 1 + 0j, None, math.nan, np.float64('inf'),
       np.float32('nan'), [1.0], object()]


@pytest.mark.parametrize(('offset_s', 'text'), [(-0.0061, 'command_stale: age 6.1 ms'),
                                                (+0.0061, 'command_stale: stamp 6.1 ms in')])
@pytest.mark.parametrize('armed', [True, False])
def test_a_fresh_command_of_an_old_or_future_sample_is_never_tried(b2b, offset_s, text,
                                                                   armed) -> None:
    """Set every cycle (never held too long) but stamped 6.1 ms before (or after) the sample.

    Only the stamp-age check can refuse it: no enabled D/A frame, whether the torque was on
    before (latched) or never (not armed: refused every cycle, nothing latched).
    """
    kwargs, taps = tapped()
    rig = b2b(**kwargs)
    if armed:
        warm_up(rig)
    rig.commanding = False
    codec = rig.core._codec
    k0 = rig.k
    for _ in range(20):
        t = rig.start_s + rig.k * DT
        rig.core.set_command(t + offset_s, rig.core.joint_names, [0.5] * 6)
        out = step_tagged(rig, taps)
        assert not out.torque_enabled and out.joint_state.effort == (0.0,) * 6
        assert any(f.startswith(text) for f in out.faults), out.faults
    sent = decoded(codec, [f for f in taps[0].sent if f[0] >= k0])
    assert sent and not [n for n, s in sent if enabled_torque(n, s)]
    assert rig.core.latched_fault.startswith(text if armed else '')
    assert bool(rig.core.latched_fault) == armed


@pytest.mark.parametrize('where', ['effort', 'stamp'])
@pytest.mark.parametrize('bad', BAD, ids=lambda v: type(v).__name__ + ':' + repr(v)[:12])
def test_command_that_is_not_a_finite_real_is_invalid(b2b, bad, where) -> None:
    rig = b2b('fd')
    warm_up(rig)
    rig.commanding = False
    t = rig.start_s + (rig.k - 1) * DT
    efforts = [0.1] * 6
    if where == 'effort':
        efforts[3] = bad
        rig.core.set_command(t, rig.core.joint_names, efforts)  # never raises
    else:
        rig.core.set_command(bad, rig.core.joint_names, efforts)
    out = rig.step()
    assert out.fault_kinds() == {'command_invalid'} and not out.torque_enabled
    rig.step()
    truth = rig.mock.truth()
    assert not truth.outputs_enabled and set(truth.dac_output_codes.values()) == {0}


@pytest.mark.parametrize('good', [np.float32(0.5), np.int64(1), Fraction(1, 2), 1])
def test_real_numbers_of_other_types_are_accepted(b2b, good) -> None:
    rig = b2b('fd')
    warm_up(rig)
    rig.commanding = False
    t = rig.start_s + (rig.k - 1) * DT
    rig.core.set_command(np.float64(t), rig.core.joint_names, [0.0, 0.0, good, 0, 0, 0])
    out = rig.step()
    assert out.torque_enabled, out.faults
    assert out.joint_state.effort[2] == pytest.approx(float(good), abs=1e-4)


# -- 8. no bus exception escapes; close() always tries the zero frames ----------------------

@pytest.mark.parametrize('exc', [RuntimeError('driver bug'), TypeError('bad arg'),
                                 AttributeError('no socket'), OSError(105, 'ENOBUFS'),
                                 can.CanError('bus-off')])
def test_no_exception_from_a_bus_escapes_cycle_or_close(b2b, exc) -> None:
    state = {'send': False, 'recv': False}

    def send_hook(msg):
        if state['send']:
            raise exc

    def recv_hook(msg):
        if state['recv']:
            raise exc
        return msg

    kwargs, taps = tapped(send_hook=send_hook, recv_hook=recv_hook)
    rig = b2b(**kwargs)
    warm_up(rig)
    state['recv'] = True
    k = rig.k
    out = step_tagged(rig, taps)
    assert 'bus_error' in out.fault_kinds() and not out.torque_enabled
    assert [m for t, m in taps[0].sent if t == k]  # the zero frame still went out
    state['recv'] = False
    for _ in range(20):
        rig.step()
    state['send'] = True
    for _ in range(3):
        out = rig.step()
        assert 'bus_error' in out.fault_kinds()
    taps[-1].shutdown_error = exc
    assert rig.core.close() is False  # tried, could not send: reported, not raised
    d = rig.core.diagnostics()
    assert d.close_zero_sent is False and type(exc).__name__ in d.close_error
    assert d.buses_up == {'can0': False}


def test_close_during_a_backoff_still_sends_the_zero_frames(b2b) -> None:
    state = {'recv': False}

    def recv_hook(msg):
        if state['recv']:
            raise can.CanOperationError('bus-off (simulated)')
        return msg

    kwargs, taps = tapped(recv_hook=recv_hook)
    rig = b2b(**kwargs)
    warm_up(rig)
    state['recv'] = True
    rig.step()
    state['recv'] = False
    assert rig.core.diagnostics().buses_up == {'can0': False}  # in its 10 ms back-off
    assert rig.core.close() is True
    assert rig.core.diagnostics().close_zero_sent is True
    assert len(taps) == 2 and [m for _, m in taps[1].sent]  # reopened for the zero frame
    rig.mock.cycle(rig.start_s + rig.k * DT)
    truth = rig.mock.truth()
    assert not truth.outputs_enabled and set(truth.dac_output_codes.values()) == {0}


# -- 9. edges ---------------------------------------------------------------------------

@pytest.mark.parametrize(('extra', 'backlog'), [(0, False), (1, True)])
def test_exactly_max_frames_waiting_is_not_a_backlog(b2b, extra, backlog) -> None:
    rig = b2b('fd')
    evil = rig.intruder()
    warm_up(rig)
    bound = rig.config.max_frames_per_cycle
    junk = can.Message(arbitration_id=0x7F0, is_extended_id=False, data=bytes(8), is_fd=True)

    def flood():  # the mock sent its 3 frames: fill up to the bound (+ extra)
        for _ in range(bound - 3 + extra):
            evil.send(junk)

    out = rig.step(flood)
    assert ('rx_backlog' in out.fault_kinds()) == backlog, out.faults
    assert out.torque_enabled == (not backlog)
    while evil.recv(0.0) is not None:
        pass


@pytest.mark.parametrize(('lost', 'fault'), [(5, False), (6, True)])
def test_lost_frames_tolerated_up_to_board_silent_cycles(b2b, lost, fault) -> None:
    k0 = 200
    rig = b2b(faults=[FaultSpec('drop_frame', 'ENC_COUNTS', k0 * DT, count=lost)])
    warm_up(rig)
    faults = set()
    for _ in range(k0 + lost + 5 - WARM):
        faults |= rig.step().fault_kinds()
    d = rig.core.diagnostics()
    assert rig.config.board_silent_cycles == 5
    if fault:
        assert 'board_silent' in faults
    else:
        assert faults == set(), faults
        assert rig.out.torque_enabled
        assert d.frames_lost['ENC_COUNTS'] == lost  # the first frame back is taken
        assert d.counter_rejects['ENC_COUNTS'] == 0


def test_rezero_refused_while_the_torque_is_enabled(b2b) -> None:
    rig = b2b('fd')
    warm_up(rig, 100)
    pos = rig.out.joint_state.position
    with pytest.raises(RuntimeError, match='rezero refused: the torque is enabled'):
        rig.core.rezero_encoders()
    assert rig.step().joint_state.position[2] == pytest.approx(pos[2], abs=0.01)
    rig.commanding = False
    rig.core.clear_command()
    rig.step()
    rig.core.rezero_encoders()  # outputs disabled: allowed
    assert rig.step().joint_state.position == (0.0,) * 6


# -- fuzz: the invariant under mixed hostile traffic ----------------------------------------

def _fuzz_frames(rng, codec: FrameCodec, latest: dict, sensor_names, dac_names):
    """One cycle's hostile frames: a mix of forged, foreign, malformed and error frames."""
    out = []
    for _ in range(rng.poisson(8.0)):
        kind = rng.integers(9)
        if kind <= 2 and latest:  # a board's frame replayed with a forged counter / values
            name = sensor_names[rng.integers(len(sensor_names))]
            if name not in latest:
                continue
            sig = dict(latest[name])
            top = {x.name: x.raw_max for x in codec.spec(name).signals}
            for s in sig:
                if s.endswith('_COUNTER'):
                    sig[s] = (sig[s] + int(rng.choice([0, 1, 1, 2, -1, 7, 128]))) % 256
                elif kind == 1 and not s.endswith('_STATUS'):
                    sig[s] = int(rng.integers(0, top[s] + 1))
                elif kind == 2 and s.endswith('_STATUS'):
                    sig[s] = int(rng.integers(0, 8))
            out.append(codec.encode(name, sig))
        elif kind == 3:  # a foreign D/A command, enabled, random codes
            name = dac_names[rng.integers(len(dac_names))]
            sig = {s.name: int(rng.integers(s.raw_min, s.raw_max + 1))
                   for s in codec.spec(name).signals}
            out.append(codec.encode(name, sig))
        elif kind == 4:  # a known id with the wrong length
            name = sensor_names[rng.integers(len(sensor_names))]
            spec = codec.spec(name)
            n = int(rng.choice([0, 1, 7, 8, 12, 24, 32, 64]))
            if n != spec.length:
                out.append(can.Message(arbitration_id=spec.frame_id, is_fd=True,
                                       is_extended_id=False, data=rng.bytes(n)))
        elif kind == 5:  # an error frame
            out.append(can.Message(is_error_frame=True, arbitration_id=0x20000004,
                                   is_extended_id=True, data=bytes(8)))
        elif kind == 6:  # right length, random bytes
            name = sensor_names[rng.integers(len(sensor_names))]
            spec = codec.spec(name)
            out.append(can.Message(arbitration_id=spec.frame_id, is_fd=spec.is_fd,
                                   is_extended_id=False, data=rng.bytes(spec.length)))
        elif kind == 7:  # unknown / extended / remote frames
            if rng.random() < 0.5:
                out.append(can.Message(arbitration_id=int(rng.integers(0x300, 0x7FF)),
                                       is_extended_id=False, is_fd=True,
                                       data=rng.bytes(16)))
            else:
                out.append(can.Message(arbitration_id=0x110, is_extended_id=True,
                                       is_remote_frame=True, dlc=8))
        else:  # a valid frame with plausible values, counter right after the board's
            name = sensor_names[rng.integers(len(sensor_names))]
            if name in latest:
                sig = dict(latest[name])
                for s in sig:
                    if s.endswith('_COUNTER'):
                        sig[s] = (sig[s] + 1) % 256
                    elif s.startswith(('LC_', 'ENC_')) and not s.endswith('_STATUS'):
                        sig[s] = (sig[s] + int(rng.integers(-20, 21))) % 65536
                    elif s == 'DACACK_STATUS':
                        sig[s] = int(rng.choice([0, 2, 4]))
                out.append(codec.encode(name, sig))
    return out


@pytest.mark.parametrize(('layout', 'cycles', 'p_error', 'min_frames'), [
    ('fd', 6000, 0.003, 20_000),
    # Classic: its two D/A frames are sent one after the other, and a failed second one
    # cannot recall the first (docs: limits), so this run has no send errors.
    ('classic', 2000, 0.0, 6_000),
])
def test_fuzz_no_enabled_torque_in_a_faulted_cycle_and_no_exception(
        b2b, layout, cycles, p_error, min_frames) -> None:
    """Seeded: >= 20,000 hostile frames, garbage commands, bus errors, stalled clock.

    Attacks come in bursts of 50 cycles with 50 quiet cycles between them (resets asked
    for), so the invariant is checked while the torque is being enabled and disabled.
    """
    fuzz(b2b, layout, cycles, p_error, min_frames, split=False)


@pytest.mark.parametrize(('layout', 'cycles', 'p_error', 'min_frames'), [
    ('fd', 6000, 0.003, 20_000),
    ('classic', 2000, 0.0, 6_000),
])
def test_fuzz_split_path_no_enabled_torque_in_a_faulted_cycle(
        b2b, layout, cycles, p_error, min_frames) -> None:
    """The same fuzz through receive -> set_command -> transmit (the composed suite's cycle).

    Each cycle's command is set between its receive and its transmit; receive's
    provisional outputs never report the torque enabled and nothing is sent before transmit.
    """
    fuzz(b2b, layout, cycles, p_error, min_frames, split=True)


def fuzz(b2b, layout: str, cycles: int, p_error: float, min_frames: int, *, split: bool):
    """Run the seeded fuzz; `split`: drive receive / set_command / transmit, else cycle."""
    rng = np.random.default_rng(20261216)
    flaky = {'p': 0.0}
    errors = [OSError(105, 'ENOBUFS'), can.CanOperationError('bus-off'), RuntimeError('x'),
              TypeError('y')]

    def send_hook(msg):
        if rng.random() < flaky['p']:
            raise errors[rng.integers(len(errors))]

    def recv_hook(msg):
        if rng.random() < flaky['p'] / 20:
            raise errors[rng.integers(len(errors))]
        return msg

    kwargs, taps = tapped(layout, send_hook=send_hook, recv_hook=recv_hook)
    rig = b2b(**kwargs)
    codec = FrameCodec(rig.config.layout.codec.database)
    buses = rig.config.layout.buses
    evil = [rig.intruder(i) for i in range(len(buses))]
    bus_of = {m: i for i, b in enumerate(buses) for m in b.messages}
    sensor = [m for b in buses for m in b.messages if 'BRIDGE' not in codec.spec(m).senders]
    dac = [m for b in buses for m in b.messages if m.startswith('DAC_COMMAND')]
    by_id = {codec.spec(m).frame_id: bus_of[m] for m in bus_of}
    warm_up(rig)
    for tap in taps:
        tap.sent.clear()
    latest: dict = {}
    injected = enabled_cycles = faulted_cycles = 0
    t = rig.start_s + (rig.k - 1) * DT
    bad_commands = [True, '1', 10**400, None, math.nan, 1j]

    def command(t: float, attack: bool) -> list:
        r = rng.random()
        if r < 0.01 and attack:
            efforts = [bad_commands[rng.integers(len(bad_commands))]] * 6
        else:
            efforts = rig.command(t)
        rig.core.set_command(t, rig.core.joint_names, efforts)
        return efforts

    for cycle in range(cycles):
        if rng.random() > 0.002:  # now and then the clock stalls
            t += DT
        rig.mock.cycle(t)
        for bus in evil:
            while (m := bus.recv(0.0)) is not None:
                if (d := codec.decode(m)) is not None and d.name in sensor:
                    latest[d.name] = d.signals
        attack = (cycle // 50) % 2 == 0
        frames = _fuzz_frames(rng, codec, latest, sensor, dac) if attack else []
        flaky['p'] = p_error if attack else 0.0
        for m in frames:  # on the bus of its id (unknown ids: any bus)
            evil[by_id.get(m.arbitration_id, int(rng.integers(len(evil))))].send(m)
        injected += len(frames)
        for tap in taps:
            tap.tag = cycle
        if split:
            last_latch = rig.core.latched_fault
            sample = rig.core.receive(t)
            assert not sample.torque_enabled
            assert not [f for tap in taps for f in tap.sent if f[0] == cycle]  # nothing yet
            efforts = command(t, attack)
            out = rig.core.transmit()
            assert out.joint_state.position == sample.joint_state.position
            # transmit keeps receive's faults (and adds its own); only a reset drops the latch
            gone = [f for f in sample.faults if f not in out.faults]
            assert not gone or (gone == [f'fault_latched: {last_latch}']
                                and 'fault_reset' in out.warning_kinds()), (gone, out.faults)
            if out.torque_enabled:  # this sample's command, in this very cycle
                assert out.joint_state.effort == pytest.approx(efforts, abs=1e-3)
        else:
            out = rig.core.cycle(t)
        sent = decoded(codec, [f for tap in taps for f in tap.sent if f[0] == cycle])
        if out.faults:
            faulted_cycles += 1
            assert not out.torque_enabled
            assert not [f for f in sent if enabled_torque(*f)], (cycle, out.faults)
            assert out.joint_state.effort == (0.0,) * 6
        else:
            enabled_cycles += out.torque_enabled
        assert all(map(math.isfinite, out.joint_state.position + out.joint_state.velocity))
        assert all(map(math.isfinite, out.load_cells.data))
        if not split:
            command(t, attack)
        if not attack and cycle % 10 == 0:
            rig.core.reset_faults()
        for tap in taps:  # keep memory flat
            tap.sent.clear()
            tap.failed.clear()
    print(f"fuzz: {injected} frames injected, {faulted_cycles} faulted cycles, "
          f"{enabled_cycles} enabled cycles")
    assert injected >= min_frames
    # both states were exercised: the invariant was checked on many faulted cycles, and
    # the torque came back between the attacks
    assert faulted_cycles > cycles // 6 and enabled_cycles > cycles // 60, (
        faulted_cycles, enabled_cycles)
    flaky['p'] = 0.0
    assert rig.core.close() in (True, False)


# -- 10. the split cycle: receive -> set_command -> transmit (the composed suite) -----------

def split_step(rig, taps, efforts=None, between=None):
    """One cycle through the split path: the command of this sample sent by its transmit.

    Returns (receive's outputs, transmit's outputs, the frames sent in the cycle decoded).
    `efforts`: the command set between receive and transmit (None: rig.command of the
    sample); `between(sample)`: called there instead of set_command when given.
    """
    t = rig.start_s + rig.k * DT
    for tap in taps:
        tap.tag = rig.k
    rig.mock.cycle(t)
    sample = rig.core.receive(t)
    assert not [f for tap in taps for f in tap.sent if f[0] == rig.k]  # nothing sent yet
    if between is not None:
        between(sample)
    else:
        rig.out = sample
        rig.core.set_command(t, rig.core.joint_names,
                             rig.command(t) if efforts is None else efforts)
    out = rig.core.transmit()
    rig.out = out
    codec = rig.core._codec
    sent = decoded(codec, [f for tap in taps for f in tap.sent if f[0] == rig.k])
    rig.k += 1
    return sample, out, sent


def dac_codes(config, sent) -> list[int]:
    """The D/A codes per joint (configured order) of a cycle's enabled frames."""
    codes = {}
    for name, sig in sent:
        if name.startswith('DAC_COMMAND'):
            codes.update({k: v for k, v in sig.items() if k in config.dac_signals})
    return [codes[s] for s in config.dac_signals]


@pytest.mark.parametrize('layout', ['fd', 'classic'])
def test_split_sends_the_command_of_the_sample_in_the_same_cycle(b2b, layout) -> None:
    kwargs, taps = tapped(layout)
    rig = b2b(**kwargs)
    warm_up(rig)
    efforts = [0.3, -0.2, 0.5, -0.5, 1.0, -1.0]
    sample, out, sent = split_step(rig, taps, efforts)
    assert not sample.torque_enabled and sample.joint_state.effort == (0.0,) * 6
    assert sample.faults == () and out.faults == () and out.torque_enabled
    expected = [round(e / d.torque_per_code_nm) for e, d in zip(efforts, rig.config.dacs,
                                                               strict=True)]
    assert all(is_zero(n, s) is False for n, s in sent) and sent
    assert dac_codes(rig.config, sent) == expected
    assert out.joint_state.effort == pytest.approx(efforts, abs=1e-3)
    # a new command next cycle: its own codes, not the previous one's
    sample, out, sent = split_step(rig, taps, [-e for e in efforts])
    assert dac_codes(rig.config, sent) == [-c for c in expected]


def test_split_outputs_and_diagnostics_equal_the_cycle_path(b2b) -> None:
    """receive() then transmit() with the command set between cycles is cycle() exactly."""
    a, b = b2b('fd'), b2b('fd')
    for k in range(300):
        if k == 120:  # the controller stops (latched command_missing), then resets
            for rig in (a, b):
                rig.commanding = False
                rig.core.clear_command()
        if k >= 160:  # a reset asked every cycle, refused until the command is back
            for rig in (a, b):
                rig.commanding = True
                rig.core.reset_faults()
        out_a = a.step()
        t = b.start_s + b.k * DT
        b.mock.cycle(t)
        b.core.receive(t)
        out_b = b.out = b.core.transmit()
        if b.commanding:
            b.core.set_command(t, b.core.joint_names, b.command(t))
        b.k += 1
        assert out_b == out_a, k
    assert b.core.diagnostics() == a.core.diagnostics()
    assert a.out.torque_enabled and a.core.diagnostics().fault_cycles['command_missing'] > 0


def test_split_command_timeout_counts_the_cycle_it_was_set_in(b2b) -> None:
    kwargs, taps = tapped()
    rig = b2b(**kwargs)
    warm_up(rig)
    rig.commanding = False
    _, out, _ = split_step(rig, taps, [0.1] * 6)  # the last command
    enabled = [out.torque_enabled]
    for _ in range(10):
        _, out, sent = split_step(rig, taps, between=lambda sample: None)
        enabled.append(out.torque_enabled)
        if not out.torque_enabled:
            assert not [f for f in sent if enabled_torque(*f)]
    assert enabled == [True] * 5 + [False] * 6  # command_timeout_cycles = 5, as cycle()
    assert 'command_stale' in out.fault_kinds()


def test_split_faulted_cycle_sends_no_enabled_frame(b2b) -> None:
    kwargs, taps = tapped()
    rig = b2b(**kwargs)
    warm_up(rig)
    # a command fault found by transmit: reported, zero frame, no enabled one
    sample, out, sent = split_step(rig, taps, [0.1, 0.1, math.nan, 0.1, 0.1, 0.1])
    assert sample.faults == ()
    assert out.fault_kinds() == {'command_invalid'} and not out.torque_enabled
    assert out.joint_state.effort == (0.0,) * 6
    assert sent and all(is_zero(n, s) for n, s in sent)
    # the latch shows in the next receive; a sensor fault found by receive (stalled
    # clock) keeps a valid command of the sample at zero too
    rig.k -= 1  # the same time again
    taps[0].sent.clear()
    sample, out, sent = split_step(rig, taps, [0.1] * 6)
    assert {'clock_stalled', 'fault_latched'} <= sample.fault_kinds()
    assert 'clock_stalled' in out.fault_kinds() and not out.torque_enabled
    assert sent and all(is_zero(n, s) for n, s in sent)


def test_split_reset_clears_the_latch_and_enables_in_the_same_cycle(b2b) -> None:
    kwargs, taps = tapped()
    rig = b2b(**kwargs)
    warm_up(rig)
    rig.core.clear_command()
    _, out, _ = split_step(rig, taps, between=lambda sample: None)
    latch = rig.core.latched_fault
    assert latch.startswith('command_missing')
    rig.core.reset_faults()
    sample, out, sent = split_step(rig, taps, [0.2] * 6)
    assert sample.faults == (f'fault_latched: {latch}',)  # as of the last cycle
    assert out.torque_enabled and out.faults == () and 'fault_reset' in out.warning_kinds()
    assert any(enabled_torque(*f) for f in sent)


def test_split_misuse_is_refused(b2b) -> None:
    rig = b2b('fd')
    warm_up(rig)
    with pytest.raises(RuntimeError, match='transmit\\(\\) without a receive'):
        rig.core.transmit()
    t = rig.start_s + rig.k * DT
    rig.core.receive(t)
    for call in (lambda: rig.core.receive(t + DT), lambda: rig.core.cycle(t + DT)):
        with pytest.raises(RuntimeError, match='awaits its transmit'):
            call()
    rig.core.clear_command()
    rig.core._torque_enabled = False  # (the outputs were disabled before this receive)
    with pytest.raises(RuntimeError, match='between receive\\(\\) and transmit\\(\\)'):
        rig.core.rezero_encoders()
    rig.core.transmit()
    with pytest.raises(RuntimeError, match='transmit\\(\\) without a receive'):
        rig.core.transmit()
    with pytest.raises(ValueError, match='not finite'):
        rig.core.receive(math.nan)


def test_split_shutdown_sends_zero_frames(b2b) -> None:
    kwargs, taps = tapped()
    rig = b2b(**kwargs)
    warm_up(rig)
    rig.core.begin_shutdown()
    n = rig.config.shutdown_zero_cycles
    for _ in range(n):
        assert not rig.core.shutdown_complete
        _, out, sent = split_step(rig, taps, [0.1] * 6)  # a valid command: still zero
        assert not out.torque_enabled and sent and all(is_zero(nm, s) for nm, s in sent)
    assert rig.core.shutdown_complete and rig.core.latched_fault == ''


# -- 11. encoder checks without false trips: a dithering partner, a stalled PC --------------

class EncoderRewrite:
    """The bridge's receive hook: ENC_COUNTS values rewritten per frame, frames dropped.

    From `start()` on, `edit(i, signals)` rewrites the i-th ENC_COUNTS frame since then
    (i counted by the frame's own rolling counter, so frames dropped later still count);
    `drop[frame_id]` frames of that id are dropped next (a stall whose frames were not
    queued: only the newest reach the bridge); `drop_enc` lists ENC frame indices lost.
    """

    def __init__(self, edit=None) -> None:
        self.edit = edit
        self.codec: FrameCodec | None = None
        self.enc_id = -1
        self.i: int | None = None
        self.last_counter = 0
        self.drop: dict[int, int] = {}
        self.drop_enc: set[int] = set()

    def start(self, rig) -> None:
        self.codec = rig.core._codec
        self.enc_id = rig.config.layout.codec.spec('ENC_COUNTS').frame_id
        self.i = -1

    def __call__(self, msg):
        if self.i is not None and msg.arbitration_id == self.enc_id:
            sig = dict(self.codec.decode(msg).signals)
            c = sig['ENC_COUNTER']
            self.i = 0 if self.i < 0 else self.i + (c - self.last_counter) % 256
            self.last_counter = c
            if self.edit is not None:
                self.edit(self.i, sig)
                msg = self.codec.encode('ENC_COUNTS', sig)
            if self.i in self.drop_enc:
                return None
        left = self.drop.get(msg.arbitration_id, 0)
        if left:
            self.drop[msg.arbitration_id] = left - 1
            return None
        return msg


def rewrite_rig(b2b, hook: EncoderRewrite):
    kwargs, _ = tapped(recv_hook=hook)
    rig = b2b(**kwargs)
    warm_up(rig)
    hook.start(rig)
    return rig


def test_partner_dither_for_60_s_does_not_trip_the_frozen_check(b2b) -> None:
    """A still ankle whose partner dithers +-1 count for 60 s: never `encoder_frozen`.

    Fails on the old check, which summed the partner's |steps| (50 after 50 cycles: the
    fault at the 100th unchanged sample).
    """
    held = {}

    def still_and_dither(i, sig):
        if i == 0:
            held.update(L=sig['ENC_L_ANKLE_ROLL'], R=sig['ENC_R_ANKLE_ROLL'])
        sig['ENC_L_ANKLE_ROLL'] = held['L']
        sig['ENC_R_ANKLE_ROLL'] = (held['R'] + i % 2) % 65536  # +1, -1, +1 ...

    rig = rewrite_rig(b2b, EncoderRewrite(still_and_dither))
    assert rig.config.encoder_partner_motion_counts == 50
    faults = set()
    for _ in range(60_000):
        faults |= rig.step().fault_kinds()
    assert faults == set(), faults
    assert rig.out.torque_enabled


@pytest.mark.parametrize(('frames_per_count', 'fault_at'), [(1, 100), (4, 200)])
def test_frozen_encoder_trips_once_the_partner_really_moved(b2b, frames_per_count,
                                                            fault_at) -> None:
    """A frozen ankle whose partner really moves 50 counts: `encoder_frozen` in the bound.

    left_ankle_pitch frozen (one count after its last true value), the right ankle moves
    1 count per `frames_per_count` frames up to 50 counts then dithers: the fault comes with
    the 100th unchanged sample, or with the sample the partner's range reaches 50 if later.
    """
    held = {}

    def frozen_and_moving(i, sig):
        if i == 0:  # a last change of the frozen joint at i = 0 (+1 count)
            held.update(L=(sig['ENC_L_ANKLE_PITCH'] + 1) % 65536, R=sig['ENC_R_ANKLE_PITCH'])
        moved = min(i // frames_per_count, 50)
        if moved == 50:
            moved -= i % 2  # dithering at the far end adds nothing
        sig['ENC_L_ANKLE_PITCH'] = held['L']
        sig['ENC_R_ANKLE_PITCH'] = (held['R'] + moved) % 65536

    rig = rewrite_rig(b2b, EncoderRewrite(frozen_and_moving))
    onset = rig.k
    k = rig.run_until(lambda out: 'encoder_frozen' in out.fault_kinds(), 400)
    assert k == onset + fault_at
    assert ('encoder_frozen: left_ankle_pitch unchanged for 100 samples' in ' '.join(
        rig.out.faults)) is (fault_at == 100)
    assert 'right_ankle_pitch moved through a range of 50 counts' in ' '.join(rig.out.faults)
    assert not rig.out.torque_enabled


STALL_CASES = [
    # (bridge cycle gap ms, frames queued, ENC frames of the gap lost on the wire)
    (20, True, ()),
    (50, True, ()),
    (20, True, (9,)),  # queued, one lost: two frames 2 ms apart read in one cycle
    (20, False, ()),
    (50, False, ()),
    (5, False, ()),  # fewer lost than max_counter_gap: the newest frame is taken at once
]


@pytest.mark.parametrize(('gap_ms', 'queued', 'lost'), STALL_CASES)
def test_encoder_jump_not_tripped_by_a_stalled_bridge_cycle(b2b, gap_ms, queued, lost) -> None:
    """A stall of the bridge's own cycle never makes a healthy encoder an `encoder_jump`.

    The PC stalls `gap_ms` between two bridge cycles while the mock keeps sending and
    left_ankle_pitch moves at the largest plausible speed (`max_step_counts` = 179 counts per
    counter-board frame, 20 rad/s): the true samples are taken. Before the fix every case
    but the queued ones without a loss tripped it (and the joint then stayed off track).

    Queued: every frame of the gap waits on the bus (read in the resumed cycle, up to
    `max_frames_per_cycle`: a 50 ms gap is 153 frames, `rx_backlog` for the cycles that read
    the backlog, as specified). Not queued: only each board's newest frame is left (the
    counter jump is frames lost in the late cycle, so the newest frame is taken at once).
    The split cycle keeps the command fresh; a gap beyond the command timeout is the fault
    `cycle_late` (and nothing else).
    """
    step_counts = 179
    base = {}

    def max_speed(i, sig):
        if i == 0:
            base['L'] = sig['ENC_L_ANKLE_PITCH']
        sig['ENC_L_ANKLE_PITCH'] = (base['L'] + step_counts * i) % 65536

    hook = EncoderRewrite(max_speed)
    hook.drop_enc = set(lost)
    rig = rewrite_rig(b2b, hook)
    taps: list = []
    assert rig.config.max_step_counts[2] == step_counts
    rad = 2 * math.pi / (2000 * 28)
    for _ in range(5):
        _, out, _ = split_step(rig, taps)
    assert out.faults == ()
    p0 = out.joint_state.position[2] - step_counts * 4 * rad  # the position at frame 0
    for _ in range(gap_ms - 1):  # the bridge stalls, the boards keep sending
        rig.mock.cycle(rig.start_s + rig.k * DT)
        rig.k += 1
    if not queued:
        for name in ('ADC_LOADCELLS', 'ENC_COUNTS', 'DAC_ACK'):
            hook.drop[rig.config.layout.codec.spec(name).frame_id] = gap_ms - 1
    faults = []
    for _ in range(10):
        _, out, _ = split_step(rig, taps)
        faults.append(out.fault_kinds())
    assert not [f for f in faults if 'encoder_jump' in f], faults
    # a gap beyond the command timeout (5 ms) is the fault cycle_late (latched), no other
    if gap_ms <= 5:
        assert faults == [set()] * 10, faults
    else:
        assert out.faults[-1].startswith('fault_latched: cycle_late'), out.faults
        assert faults[0] == ({'cycle_late', 'rx_backlog'} if queued and gap_ms == 50
                             else {'cycle_late'}), faults
        # (queued 50 ms: 153 frames, two cycles read the backlog)
        backlog = 1 if queued and gap_ms == 50 else 0
        assert faults[1:] == ([{'fault_latched', 'rx_backlog'}] * backlog
                              + [{'fault_latched'}] * (9 - backlog)), faults
    # the angle of the last frame read: the true samples were all taken
    assert out.joint_state.position[2] == pytest.approx(p0 + step_counts * hook.i * rad)
