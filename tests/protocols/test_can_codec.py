"""The DBC is the single truth: strict load, fast pack/unpack bit-identical to cantools, CRC-8."""

from __future__ import annotations

import itertools

import cantools
import crccheck.crc  # type: ignore[import-untyped]
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.can_codec import (
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    CanTransmitter,
    MessageLayout,
    compile_database,
    crc8_sae_j1850,
    e2e_crc,
    load_cantools_database,
    load_database,
    round_half_away,
)
from protocols.errors import DatabaseError, EncodeError

DB = load_database()
CDB = load_cantools_database()


def _random_raw(layout: MessageLayout, rng: np.random.Generator) -> list[int]:
    return [int(rng.integers(s.raw_min, s.raw_max + 1)) for s in layout.signals]


def test_dbc_loads_strictly_and_every_frame_is_e2e_protected() -> None:
    assert isinstance(CDB, cantools.database.can.Database)
    assert {m.name for m in CDB.messages} == set(DB.by_name)
    for m in CDB.messages:
        names = [s.name for s in m.signals]
        assert CRC_SIGNAL in names and COUNTER_SIGNAL in names
        assert not m.is_extended_frame and m.frame_id <= 0x7FF
    assert len({m.data_id for m in DB.messages}) == len(DB.messages)


def test_crc8_matches_crccheck() -> None:
    rng = np.random.default_rng(11)
    assert crc8_sae_j1850(b"123456789") == 0x4B == crccheck.crc.Crc8SaeJ1850.calc(b"123456789")
    for n in range(0, 12):
        for _ in range(200):
            data = bytes(int(b) for b in rng.integers(0, 256, size=n))
            assert crc8_sae_j1850(data) == crccheck.crc.Crc8SaeJ1850.calc(data)


def test_e2e_crc_covers_the_data_id_low_byte_first() -> None:
    body = b"\x05\x11\x22\x33"
    assert e2e_crc(0x1234, body) == crccheck.crc.Crc8SaeJ1850.calc(b"\x34\x12" + body)


def test_fast_path_is_bit_identical_to_cantools() -> None:
    rng = np.random.default_rng(5)
    for layout in DB.messages:
        for k in range(300):
            raw = _random_raw(layout, rng)
            counter = k % 16
            data = layout.pack(counter, raw)
            values = dict(zip(layout.signal_names, raw, strict=True))
            ref = CDB.encode_message(
                layout.name, {**values, CRC_SIGNAL: data[0], COUNTER_SIGNAL: counter}, scaling=False
            )
            assert data == bytes(ref)
            dec = CDB.decode_message(layout.frame_id, data, scaling=False, decode_choices=False)
            assert {n: dec[n] for n in layout.signal_names} == values
            assert layout.unpack(data) == tuple(raw)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(DB.messages), st.integers(0, 15), st.data())
def test_pack_unpack_round_trip(layout: MessageLayout, counter: int, data: st.DataObject) -> None:
    raw = [data.draw(st.integers(s.raw_min, s.raw_max)) for s in layout.signals]
    frame = layout.pack(counter, raw)
    assert len(frame) == layout.dlc
    assert layout.unpack(frame) == tuple(raw)
    assert frame[1] & 0x0F == counter
    assert frame[0] == e2e_crc(layout.data_id, frame[1:])


def test_pack_refuses_out_of_range_raw_values() -> None:
    pwm = DB.message("PWM_CMD_0")
    with pytest.raises(EncodeError, match=r"PWM_CMD_0\.Pulse02 raw 2501 .*\[0, 2500\]"):
        pwm.pack(0, [1500, 1500, 2501, 1500])
    with pytest.raises(EncodeError, match="takes 4 raw values"):
        pwm.pack(0, [1500])
    with pytest.raises(EncodeError, match="counter 16"):
        pwm.pack(16, [1500] * 4)
    with pytest.raises(EncodeError, match="missing"):
        pwm.encode(0, {"Pulse00": 1})
    with pytest.raises(EncodeError, match=r"not in tasr\.dbc"):
        DB.message("NOPE")


def test_physical_to_raw_rounds_half_away_and_saturates() -> None:
    yaw = DB.message("IMU_YAW").signal("Yaw")
    assert yaw.to_raw(0.000151) == 2 and yaw.to_raw(-0.000149) == -1
    # Exact halves go away from zero (C lround); Python's round (cantools) goes to even.
    assert [round_half_away(x) for x in (0.5, 1.5, 2.5)] == [1, 2, 3]
    assert [round(x) for x in (0.5, 1.5, 2.5)] == [0, 2, 2]
    assert yaw.to_raw(10.0) == yaw.raw_max and yaw.to_raw(-10.0) == yaw.raw_min
    with pytest.raises(EncodeError, match="Yaw"):
        yaw.to_raw(10.0, saturate=False)
    with pytest.raises(EncodeError, match="finite"):
        yaw.to_raw(float("nan"))
    assert yaw.from_raw(31416) == pytest.approx(3.1416)
    depth = DB.message("DEPTH").signal("Depth")
    assert depth.to_raw(25.00005) == 250001 and depth.unit == "m"  # 0.1 mm LSB
    assert [round_half_away(x) for x in (2.5, -2.5, 1.49, -0.5)] == [3, -3, 1, -1]


def test_every_one_and_two_bit_error_is_detected() -> None:
    # The E2E CRC-8 catches all 1- and 2-bit errors at our frame lengths (the fuzz relies on it).
    tx = CanTransmitter()
    for layout in DB.messages:
        _, data = tx.frame(layout.name, [s.raw_max for s in layout.signals])
        nbits = 8 * len(data)
        for bits in itertools.chain(
            ((b,) for b in range(nbits)), itertools.combinations(range(nbits), 2)
        ):
            b = bytearray(data)
            for bit in bits:
                b[bit // 8] ^= 1 << (bit % 8)
            assert e2e_crc(layout.data_id, bytes(b[1:])) != b[0], (layout.name, bits)


def test_pwm_frames_carry_the_eighteen_channels() -> None:
    tx = CanTransmitter()
    pulses = [1000 + 50 * i for i in range(18)]
    frames = tx.pwm_frames(pulses)
    assert [fid for fid, _ in frames] == [0x200, 0x201, 0x202, 0x203, 0x204]
    for (fid, data), (layout, chans) in zip(frames, DB.pwm_messages, strict=True):
        assert fid == layout.frame_id
        assert [pulses[c] for c in chans] == list(layout.unpack(data))
    with pytest.raises(EncodeError, match="exactly 18"):
        tx.pwm_frames([1500] * 17)
    assert tx.next_counter("PWM_CMD_0") == 1


def test_counter_wraps_modulo_16() -> None:
    tx = CanTransmitter()
    ctrs = [tx.frame("DEPTH", [0])[1][1] & 0x0F for _ in range(20)]
    assert ctrs == [k % 16 for k in range(20)]


_DBC_BAD = {
    "big_endian": 'BO_ 16 X: 4 N\n SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" N\n'
    ' SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" N\n SG_ A : 23|8@0+ (1,0) [0|255] "" N\n',
    "E2E_CRC": 'BO_ 16 X: 4 N\n SG_ A : 16|8@1+ (1,0) [0|255] "" N\n',
    "whole number of steps": 'BO_ 16 X: 4 N\n SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" N\n'
    ' SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" N\n SG_ A : 16|8@1+ (0.3,0) [0|10] "" N\n',
}


@pytest.mark.parametrize("problem", sorted(_DBC_BAD))
def test_database_the_codec_cannot_represent_is_refused(problem: str) -> None:
    text = (
        'VERSION ""\nNS_ :\nBS_:\nBU_: N\n'
        + _DBC_BAD[problem]
        + (
            'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;\nBA_DEF_ BO_ "E2EDataID" INT 0 65535;\n'
            'BA_ "GenMsgCycleTime" BO_ 16 20;\nBA_ "E2EDataID" BO_ 16 1;\n'
        )
    )
    db = cantools.database.load_string(text, database_format="dbc", strict=True)
    with pytest.raises(DatabaseError, match=problem):
        compile_database(db)
