"""Frame codec: golden bytes written by hand from the DBC, cantools round trips, fuzzing."""

from __future__ import annotations

import math

import can
import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hardware_bridge.codec import BAD_FRAME_KINDS, CodecError, FrameCodec, find_config_file


def std(**kwargs) -> can.Message:
    """A standard-id frame (python-can defaults to extended ids)."""
    return can.Message(is_extended_id=False, **kwargs)


FD_DBC = find_config_file('biped_io_fd.dbc')
CLASSIC_DBC = find_config_file('biped_io_classic.dbc')


@pytest.fixture(scope='module')
def fd() -> FrameCodec:
    return FrameCodec.from_dbc(FD_DBC)


@pytest.fixture(scope='module')
def classic() -> FrameCodec:
    return FrameCodec.from_dbc(CLASSIC_DBC)


ADC_SIGNALS = {
    'LC_L_FL': 0x1234,
    'LC_L_FR': 5000,
    'LC_L_RL': 0,
    'LC_L_RR': 65535,
    'LC_R_FL': 0x0102,
    'LC_R_FR': 0xABCD,
    'LC_R_RL': 1,
    'LC_R_RR': 0x8000,
    'ADC_COUNTER': 0x7F,
    'ADC_STATUS': 0x05,
}
# By hand: 16-bit little-endian cells at bytes 0..15 in DBC start-bit order, counter at
# bit 128 (byte 16), status at bit 136 (byte 17), bytes 18..19 unused (zero).
ADC_GOLDEN = bytes.fromhex('3412' '8813' '0000' 'ffff' '0201' 'cdab' '0100' '0080' '7f05' '0000')

DAC_SIGNALS = {
    'DAC_L_ANKLE_ROLL': -2,
    'DAC_R_ANKLE_ROLL': -32768,
    'DAC_L_ANKLE_PITCH': 32767,
    'DAC_R_ANKLE_PITCH': 0,
    'DAC_LEG_SWING': 256,
    'DAC_LATERAL_SWAY': -256,
    'DAC_COUNTER': 200,
    'DAC_STATUS': 1,
}
# Signed 16-bit two's complement: -2 = 0xFFFE -> fe ff; -32768 -> 00 80; 32767 -> ff 7f.
DAC_GOLDEN = bytes.fromhex('feff' '0080' 'ff7f' '0000' '0001' '00ff' 'c801' '0000')


def test_golden_adc_fd(fd: FrameCodec) -> None:
    m = fd.encode('ADC_LOADCELLS', ADC_SIGNALS)
    assert bytes(m.data) == ADC_GOLDEN
    assert m.arbitration_id == 0x100 and m.is_fd and m.bitrate_switch and not m.is_extended_id
    assert m.dlc == 20
    out = fd.decode(std(arbitration_id=0x100, data=ADC_GOLDEN, is_fd=True))
    assert out is not None and out.name == 'ADC_LOADCELLS'
    assert out.signals == ADC_SIGNALS


def test_golden_dac_fd(fd: FrameCodec) -> None:
    assert fd.encode_data('DAC_COMMAND', DAC_SIGNALS) == DAC_GOLDEN
    out = fd.decode(std(arbitration_id=0x200, data=DAC_GOLDEN, is_fd=True))
    assert out is not None and out.signals == DAC_SIGNALS


def test_golden_enc_and_ack_fd(fd: FrameCodec) -> None:
    enc = {
        'ENC_L_ANKLE_ROLL': 1,
        'ENC_R_ANKLE_ROLL': 2,
        'ENC_L_ANKLE_PITCH': 0xFFFF,
        'ENC_R_ANKLE_PITCH': 0x1000,
        'ENC_LEG_SWING': 3,
        'ENC_LATERAL_SWAY': 4,
        'ENC_COUNTER': 255,
        'ENC_STATUS': 0,
    }
    assert fd.encode_data('ENC_COUNTS', enc) == bytes.fromhex(
        '0100' '0200' 'ffff' '0010' '0300' '0400' 'ff00' '0000'
    )
    ack = {
        'DACACK_COUNTER': 9,
        'DACACK_LAST_COMMAND': 8,
        'DACACK_STATUS': 2,
        'DACACK_SATURATED': 0x21,
    }
    assert fd.encode_data('DAC_ACK', ack) == bytes([9, 8, 2, 0x21])


def test_golden_classic(classic: FrameCodec) -> None:
    sig = {
        'DAC_L_ANKLE_ROLL': -1,
        'DAC_R_ANKLE_ROLL': 0x0102,
        'DAC_L_ANKLE_PITCH': -32768,
        'DAC_A_COUNTER': 3,
        'DAC_A_STATUS': 1,
    }
    m = classic.encode('DAC_COMMAND_A', sig)
    assert bytes(m.data) == bytes.fromhex('ffff' '0201' '0080' '03' '01')
    assert not m.is_fd and m.dlc == 8 and m.arbitration_id == 512
    c = {'LC_R_RL': 0x1111, 'LC_R_RR': 0x2222, 'ADC_C_COUNTER': 4, 'ADC_C_STATUS': 0}
    m = classic.encode('ADC_LOADCELLS_C', c)
    assert bytes(m.data) == bytes.fromhex('1111' '2222' '04' '00') and m.dlc == 6


@pytest.mark.parametrize('dbc', [FD_DBC, CLASSIC_DBC])
def test_round_trip_against_cantools(dbc) -> None:
    codec = FrameCodec.from_dbc(dbc)
    for name in codec.message_names:
        spec = codec.spec(name)
        for k in range(5):
            sig = {}
            for i, s in enumerate(spec.signals):
                span = s.raw_max - s.raw_min
                sig[s.name] = s.raw_min + (i * 7919 + k * 104729) % (span + 1)
            data = codec.encode_data(name, sig)
            assert data == codec.reference_encode(name, sig)
            assert codec.reference_decode(name, data) == sig
            out = codec.decode(codec.encode(name, sig))
            assert out is not None and out.signals == sig


SYNTH_DBC = '''VERSION ""
BS_:
BU_: A B
BO_ 291 ODD: 8 A
 SG_ FLAG : 0|1@1+ (1,0) [0|0] "" B
 SG_ TEMP : 1|12@1- (0.5,-10) [-100|100] "degC" B
 SG_ SPEED : 13|20@1+ (0.01,0) [0|0] "m/s" B
 SG_ TAIL : 40|7@1+ (1,0) [0|100] "" B
'''


@pytest.fixture(scope='module')
def synth() -> FrameCodec:
    return FrameCodec(cantools.database.load_string(SYNTH_DBC, database_format='dbc'))


def test_shift_mask_path_matches_cantools(synth: FrameCodec) -> None:
    spec = synth.spec('ODD')
    assert spec.struct_format is None  # not byte-aligned: shift/mask path
    for sig in (
        {'FLAG': 1, 'TEMP': -10.0, 'SPEED': 12.34, 'TAIL': 99},
        {'FLAG': 0, 'TEMP': 55.5, 'SPEED': 0.0, 'TAIL': 0},
        {'FLAG': 1, 'TEMP': -100.0, 'SPEED': 10485.75, 'TAIL': 100},
    ):
        data = synth.encode_data('ODD', sig)
        assert data == synth.reference_encode('ODD', sig)
        out = synth.decode(std(arbitration_id=291, data=data, is_fd=False))
        ref = synth.reference_decode('ODD', data)
        assert out is not None
        assert out.signals.keys() == ref.keys()
        for k, v in ref.items():
            assert out.signals[k] == pytest.approx(v)


UNRANGED_DBC = '''VERSION ""
BS_:
BU_: A B
BO_ 292 SIGNED: 8 A
 SG_ PAD : 0|3@1+ (1,0) [0|0] "" B
 SG_ ANGLE : 3|12@1- (1,0) [0|0] "" B
 SG_ RATE : 15|9@1- (0.5,1) [0|0] "" B
'''


@pytest.mark.parametrize('raw', [-2048, 2047, -1, 0, 1])
def test_unaligned_signed_decode_at_the_raw_ends_matches_cantools(raw: int) -> None:
    """The shift/mask path's sign extension at the raw min and max (no DBC range to hide it)."""
    codec = FrameCodec(cantools.database.load_string(UNRANGED_DBC, database_format='dbc'))
    spec = codec.spec('SIGNED')
    assert spec.struct_format is None  # shift/mask path
    rate = -256 if raw < 0 else 255  # RATE (9 bits) at its own end, next to ANGLE
    word = (0b101 | ((raw & 0xFFF) << 3) | ((rate & 0x1FF) << 15))
    data = word.to_bytes(8, 'little')
    ref = codec.reference_decode('SIGNED', data)
    assert ref['ANGLE'] == raw and ref['RATE'] == rate * 0.5 + 1
    out = codec.decode(std(arbitration_id=292, data=data, is_fd=False))
    assert out is not None, codec.counters.last_error
    assert out.signals == ref


def test_decode_out_of_range_counted_and_dropped(synth: FrameCodec) -> None:
    synth.counters.out_of_range = 0
    # TAIL raw 127 > DBC max 100: dropped whole, nothing returned.
    word = 127 << 40
    out = synth.decode(std(arbitration_id=291, data=word.to_bytes(8, 'little')))
    assert out is None
    assert synth.counters.out_of_range == 1
    assert 'TAIL' in synth.counters.last_error


@pytest.mark.parametrize(
    ('message', 'kind'),
    [
        (std(arbitration_id=0x7FF, data=b'', is_fd=True), 'unknown_id'),
        (std(arbitration_id=0x100, data=bytes(16), is_fd=True), 'wrong_length'),
        (std(arbitration_id=0x100, data=bytes(20), is_fd=False, check=False), 'wrong_format'),
        (can.Message(arbitration_id=0x100, is_extended_id=True, data=bytes(20), is_fd=True),
         'unknown_id'),
        (std(arbitration_id=0x200, is_remote_frame=True, dlc=16), 'wrong_format'),
        (can.Message(is_error_frame=True), 'error_frame'),
    ],
)
def test_bad_frames_counted_per_kind(message: can.Message, kind: str) -> None:
    codec = FrameCodec.from_dbc(FD_DBC)
    assert codec.decode(message) is None
    counts = codec.counters.as_dict()
    assert counts[kind] == 1
    assert sum(counts.values()) == 1
    assert codec.counters.last_error


def test_dlc_mismatch_is_wrong_length(fd: FrameCodec) -> None:
    m = fd.encode('DAC_ACK', {'DACACK_COUNTER': 0, 'DACACK_LAST_COMMAND': 0,
                               'DACACK_STATUS': 0, 'DACACK_SATURATED': 0})
    m.dlc = 3
    before = fd.counters.wrong_length
    assert fd.decode(m) is None
    assert fd.counters.wrong_length == before + 1


def test_encode_errors_name_the_problem(fd: FrameCodec) -> None:
    sig = dict(DAC_SIGNALS)
    with pytest.raises(CodecError, match='missing signals'):
        fd.encode('DAC_COMMAND', {k: v for k, v in sig.items() if k != 'DAC_STATUS'})
    with pytest.raises(CodecError, match='unknown signals'):
        fd.encode('DAC_COMMAND', {**sig, 'BOGUS': 1})
    with pytest.raises(CodecError, match=r'DAC_LEG_SWING raw value 40000 outside \[-32768, 32767'):
        fd.encode('DAC_COMMAND', {**sig, 'DAC_LEG_SWING': 40000})
    with pytest.raises(CodecError, match='not finite'):
        fd.encode('DAC_COMMAND', {**sig, 'DAC_LEG_SWING': float('inf')})
    with pytest.raises(CodecError, match='not a number'):
        fd.encode('DAC_COMMAND', {**sig, 'DAC_LEG_SWING': 'x'})
    with pytest.raises(CodecError, match='not in this codec'):
        fd.encode('NOPE', sig)
    # A float that rounds to an int is accepted (the checked path).
    assert fd.encode_data('DAC_COMMAND', {**sig, 'DAC_LEG_SWING': 255.6}) == DAC_GOLDEN


def test_load_errors(tmp_path) -> None:
    with pytest.raises(CodecError, match='not found'):
        FrameCodec.from_dbc(tmp_path / 'missing.dbc')
    bad = tmp_path / 'bad.dbc'
    bad.write_text('this is not a dbc BO_ x')
    with pytest.raises(CodecError, match='cannot parse'):
        FrameCodec.from_dbc(bad)
    with pytest.raises(CodecError, match='not in the DBC'):
        FrameCodec.from_dbc(FD_DBC, ['ADC_LOADCELLS', 'NOPE'])
    big = tmp_path / 'big.dbc'
    big.write_text('VERSION ""\nBS_:\nBU_: A\nBO_ 1 BE: 2 A\n SG_ X : 7|16@0+ (1,0) [0|0] "" A\n')
    with pytest.raises(CodecError, match='little-endian'):
        FrameCodec.from_dbc(big)


FUZZ_CODEC = FrameCodec.from_dbc(FD_DBC)


FUZZ_SPECS = [FUZZ_CODEC.spec(n) for n in FUZZ_CODEC.message_names]


@st.composite
def fuzz_frames(draw) -> tuple[can.Message, bool]:
    """(frame, valid): half valid frames of the DBC (any payload), half anything at all."""
    if draw(st.booleans()):
        spec = draw(st.sampled_from(FUZZ_SPECS))
        data = draw(st.binary(min_size=spec.length, max_size=spec.length))
        return can.Message(arbitration_id=spec.frame_id, is_extended_id=False,
                           is_fd=spec.is_fd, bitrate_switch=spec.is_fd, data=data), True
    m = can.Message(
        arbitration_id=draw(st.one_of(st.sampled_from([0x100, 0x110, 0x200, 0x201]),
                                      st.integers(0, 0x7FF))),
        is_extended_id=draw(st.booleans()),
        is_fd=(fd := draw(st.booleans())),
        is_remote_frame=draw(st.booleans()) and not fd,
        is_error_frame=draw(st.booleans()),
        data=(data := draw(st.binary(min_size=0, max_size=64))),
        check=False,
    )
    m.dlc = max(0, len(data) + draw(st.integers(-2, 2)))
    return m, False


@settings(max_examples=400, deadline=None)
@given(frame=fuzz_frames())
def test_fuzz_decoder_never_raises(frame):
    m, valid = frame
    codec = FUZZ_CODEC
    before = dict(codec.counters.as_dict())
    out = codec.decode(m)
    after = codec.counters.as_dict()
    changed = {k: after[k] - before[k] for k in after if after[k] != before[k]}
    assert len(changed) == 1 and next(iter(changed.values())) == 1  # exactly one count
    kind = next(iter(changed))
    assert (out is not None) or not valid  # every valid frame decodes
    if out is None:
        assert kind in BAD_FRAME_KINDS
    else:
        assert kind == 'decoded'
        spec = codec.spec(out.name)
        assert set(out.signals) == set(spec.signal_names)
        # Re-encoding gives the same signals (not always the same bytes: padding bits
        # outside every signal, e.g. bytes 14-15 of ENC_COUNTS, are not kept).
        again = codec.encode_data(out.name, out.signals)
        m.data = bytearray(again)
        assert codec.decode(m).signals == out.signals


@pytest.mark.parametrize('dbc', [FD_DBC, CLASSIC_DBC])
def test_seeded_fuzz_decodes_exactly_the_valid_frames(dbc) -> None:
    """2,000 frames: 1,000 valid (random payloads), 1,000 of them broken one way each."""
    import random

    rng = random.Random(6)
    codec = FrameCodec.from_dbc(dbc)
    specs = [codec.spec(n) for n in codec.message_names]
    known = {s.frame_id for s in specs}
    decoded = 0
    for _ in range(1000):
        spec = rng.choice(specs)
        data = bytes(rng.getrandbits(8) for _ in range(spec.length))
        good = can.Message(arbitration_id=spec.frame_id, is_extended_id=False,
                           is_fd=spec.is_fd, bitrate_switch=spec.is_fd, data=data)
        out = codec.decode(good)
        assert out is not None and out.name == spec.name, codec.counters.last_error
        decoded += 1
        again = codec.encode_data(out.name, out.signals)
        assert codec.decode(can.Message(arbitration_id=spec.frame_id, is_fd=spec.is_fd,
                                        is_extended_id=False, data=again)).signals == out.signals
        how = rng.randrange(5)
        bad = can.Message(arbitration_id=spec.frame_id, is_fd=spec.is_fd, data=data,
                          is_extended_id=False, check=False)
        if how == 0:
            bad.data = bytearray(data[:-1])
            bad.dlc = len(bad.data)
        elif how == 1:
            bad.is_extended_id = True
        elif how == 2:
            bad.is_error_frame = True
        elif how == 3:
            bad.arbitration_id = next(i for i in range(0x300, 0x7FF) if i not in known)
        else:
            bad.is_fd = not spec.is_fd
            if bad.is_fd is False and len(data) > 8:
                bad.data = bytearray(data[:8])
                bad.dlc = 8
        assert codec.decode(bad) is None
    counts = codec.counters.as_dict()
    assert decoded == 1000 and counts['decoded'] == 2000  # each valid one decoded twice
    assert sum(counts[k] for k in BAD_FRAME_KINDS) == 1000


@pytest.mark.parametrize('dbc', [FD_DBC, CLASSIC_DBC])
def test_tuple_paths_match_the_dict_paths(dbc) -> None:
    codec = FrameCodec.from_dbc(dbc)
    for name in codec.message_names:
        spec = codec.spec(name)
        sigs = spec.signals
        values = [s.raw_min + (17 * i) % (s.raw_max - s.raw_min) for i, s in enumerate(sigs)]
        as_dict = dict(zip(spec.signal_names, values, strict=True))
        m = codec.encode_values(name, values)
        assert bytes(m.data) == bytes(codec.encode(name, as_dict).data)
        assert (m.is_fd, m.arbitration_id, m.is_extended_id) == (spec.is_fd, spec.frame_id, False)
        got_spec, got = codec.decode_values(m)
        assert got_spec is spec and list(got) == values


def test_encode_values_errors(fd: FrameCodec) -> None:
    n = len(fd.spec('DAC_COMMAND').signals)
    with pytest.raises(CodecError, match='5 values for 8 signals'):
        fd.encode_values('DAC_COMMAND', [0] * 5)
    with pytest.raises(CodecError, match='raw value 40000 outside'):
        fd.encode_values('DAC_COMMAND', [40000] + [0] * (n - 1))
    with pytest.raises(CodecError, match='not finite'):
        fd.encode_values('DAC_COMMAND', [math.nan] + [0] * (n - 1))


RANGED_DBC = '''VERSION ""
BS_:
BU_: A B
BO_ 512 CMD: 4 A
 SG_ CODE : 0|16@1- (1,0) [-1000|1000] "code" B
 SG_ COUNTER : 16|8@1+ (1,0) [0|0] "" B
 SG_ STATUS : 24|8@1+ (1,0) [0|1] "" B
'''


def test_struct_fast_paths_enforce_the_dbc_range() -> None:
    """A byte-aligned frame (struct path) with DBC [min|max]: encode refuses out of range."""
    codec = FrameCodec(cantools.database.load_string(RANGED_DBC, database_format='dbc'))
    assert codec.spec('CMD').struct_format is not None and codec.spec('CMD').checked
    ok = codec.encode_values('CMD', [1000, 7, 1])
    assert bytes(ok.data) == codec.reference_encode(
        'CMD', {'CODE': 1000, 'COUNTER': 7, 'STATUS': 1})
    for values, text in (([1001, 0, 0], 'CODE value 1001.0 outside DBC range'),
                         ([-1001, 0, 0], 'CODE value -1001.0 outside'),
                         ([0, 0, 2], 'STATUS value 2.0 outside DBC range')):
        with pytest.raises(CodecError, match=text):
            codec.encode_values('CMD', values)
        with pytest.raises(CodecError, match=text):
            codec.encode_data('CMD', dict(zip(('CODE', 'COUNTER', 'STATUS'), values,
                                              strict=True)))
