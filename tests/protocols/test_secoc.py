"""Authenticated PWM commands (SecOC style): the MAC, the freshness value, the verifier."""

from __future__ import annotations

import pytest

from protocols.can_codec import CanTransmitter, load_database
from protocols.errors import ProtocolError
from protocols.fuzz import PWM_ATTACKS, pwm_fuzz_stream
from protocols.secoc import (
    DEFAULT_PWM_KEY,
    FV_WINDOW,
    PwmAuthenticator,
    PwmVerifier,
    pwm_mac,
    rebuild_freshness,
)
from protocols.signing_time import SigningClock

DB = load_database()
START = 3287 * 86_400 * 100_000  # [10 µs] 2024-01-01
COMMANDS = [m.name for m in DB.authenticated_by("PWM_AUTH")]


def test_the_dbc_names_the_authenticated_frames_and_the_key() -> None:
    auth = DB.message("PWM_AUTH")
    assert [f"PWM_CMD_{k}" for k in range(5)] + ["TAU_ACHIEVED"] == COMMANDS
    assert auth.frame_id > max(DB.message(n).frame_id for n in COMMANDS)  # arbitrates last
    assert (auth.secoc_data_id, auth.secoc_key_id, auth.dlc) == (0x2206, 1, 8)


def test_the_mac_covers_ids_payloads_and_the_full_freshness_value() -> None:
    frames = [(0x200, bytes(8)), (0x201, bytes(range(8)))]
    base = pwm_mac(DEFAULT_PWM_KEY, 0x2206, 1234, frames)
    assert pwm_mac(DEFAULT_PWM_KEY, 0x2206, 1234 + (1 << 20), frames) != base  # full FV
    assert pwm_mac(DEFAULT_PWM_KEY, 0x2206, 1234, [(0x202, bytes(8)), frames[1]]) != base
    assert pwm_mac(bytes(32), 0x2206, 1234, frames) != base
    assert 0 <= base < 1 << 32


@pytest.mark.parametrize("offset", [-400_000, -1, 0, 1, 400_000])
def test_the_freshness_value_is_rebuilt_nearest_the_clock(offset: int) -> None:
    now = START + 12_345_678
    fv = now + offset
    assert rebuild_freshness(fv & 0xFFFFF, now) == fv


def test_a_replayed_or_altered_set_never_verifies() -> None:
    clock = SigningClock(START)
    stm32, tx = PwmAuthenticator(SigningClock(START)), CanTransmitter()
    v = PwmVerifier(clock, COMMANDS)

    def tick(t_us: int) -> list[tuple[int, bytes]]:
        cmds = [*tx.pwm_frames((1500,) * 18), tx.frame("TAU_ACHIEVED", [1, 2, 3])]
        return [*cmds, tx.frame("PWM_AUTH", stm32.auth_raw(cmds, t_us))]

    def feed(frames: list[tuple[int, bytes]], t_us: int) -> object:
        got = None
        for fid, data in frames:
            if fid == DB.message("PWM_AUTH").frame_id:
                got = v.verify_raw(fid, data, t_us)
            else:
                v.offer_raw(fid, data, t_us)
        return got

    first = tick(1_000_000)
    assert feed(first, 1_000_500) is not None
    assert feed(first, 1_020_500) is None  # replayed: its freshness value is not newer
    late = tick(1_040_000)
    assert feed(late, 1_040_000 + 10 * FV_WINDOW + 10) is None  # older than the window
    altered = tick(1_060_000)
    fid, data = altered[0]
    altered[0] = (fid, DB.message("PWM_CMD_0").pack(data[1] & 0x0F, [1900] * 4))
    assert feed(altered, 1_060_500) is None
    c = v.counters
    assert (c.authenticated, c.stale, c.bad_mac) == (1, 2, 1)


def test_configuration_errors() -> None:
    clock = SigningClock(START)
    with pytest.raises(ProtocolError, match="exactly 32 bytes"):
        PwmAuthenticator(clock, b"short")
    with pytest.raises(ProtocolError, match="subset"):
        PwmVerifier(clock, ["IMU_YAW"])


def test_fuzzed_attacks_move_nothing_and_cost_no_genuine_set() -> None:
    st = pwm_fuzz_stream(2_000, seed=5)
    assert set(st.by_kind) == set(PWM_ATTACKS) and st.inputs > 3_000
    v = PwmVerifier(SigningClock(st.start), COMMANDS)
    auth_id = DB.message("PWM_AUTH").frame_id
    applied = []
    for t_us, fid, data in st.frames:
        if fid == auth_id:
            got = v.verify_raw(fid, data, t_us)
            if got is not None:
                applied.append(got)
        else:
            v.offer_raw(fid, data, t_us)
    by_tick = [
        tuple((d.frame_id, d.raw) for d in got) for got in applied
    ]  # what the actuator node applied
    genuine = [
        tuple(
            (fid, dict(zip(DB.by_id[fid].signal_names, DB.by_id[fid].unpack(data), strict=True)))
            for fid, data in cmds
        )
        for cmds in st.genuine
    ]
    assert by_tick == genuine  # every genuine set applied, in order, and nothing else
