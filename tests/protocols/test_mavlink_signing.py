"""MAVLink 2 signing: verified first, replays refused, forged far-future frames lock no one out."""

from __future__ import annotations

import hashlib
import itertools

import pymavlink
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError, ProtocolError
from protocols.fuzz import forge_prefix
from protocols.mavlink_codec import (
    DEFAULT_INITIAL_TIMESTAMP,
    DEFAULT_SIGNING_KEY,
    NEW_STREAM_WINDOW,
    MavlinkEncoder,
    SigningConfig,
    frame_signature,
    jetson_encoder,
    jetson_receiver,
    stm32_encoder,
    stm32_receiver,
)
from protocols.mavlink_messages import Attitude, CommandLong, Heartbeat, PositionTargetLocalNed
from protocols.mavlink_world import ReferenceSetpoint, position_target_from_reference
from protocols.signing_time import SigningClock
from tests.protocols.mav_helpers import resign

KEY = hashlib.sha256(b"test key").digest()
WRONG = hashlib.sha256(b"attacker").digest()


def _ref(t_us: int) -> PositionTargetLocalNed:
    return position_target_from_reference(ReferenceSetpoint(t_us, *([0.5] * 11)), 1, 1)


def test_signed_frame_layout_and_verification() -> None:
    enc = jetson_encoder(SigningConfig(key=KEY, link_id=7))
    frame = enc.encode(_ref(20_000), 20_000)
    assert frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED
    assert frame[-13] == 7
    stamp = int.from_bytes(frame[-12:-6], "little")
    assert stamp == DEFAULT_INITIAL_TIMESTAMP + 20_000 // 10
    # The signature covers key + frame from the magic through the timestamp.
    assert (
        frame[-6:]
        == hashlib.sha256(KEY + frame[:-6]).digest()[:6]
        == frame_signature(KEY, frame[:-6])
    )
    [got] = stm32_receiver(key=KEY).feed(frame)
    assert got.signed and got.link_id == 7 and got.signing_timestamp == stamp


def test_unsigned_wrong_key_and_replay_are_refused_and_counted() -> None:
    enc = jetson_encoder(SigningConfig(key=KEY))
    evil = jetson_encoder(SigningConfig(key=WRONG))
    rx = stm32_receiver(key=KEY)
    first = enc.encode(_ref(20_000), 20_000)
    frames = [
        first,
        enc.encode(_ref(40_000), 40_000, sign=False),  # unsigned
        evil.encode(_ref(60_000), 60_000),  # wrong key
        first,  # replay
        resign(first, KEY),  # same timestamp, re-signed: still a replay
        enc.encode(_ref(80_000), 80_000),
    ]
    got = rx.feed(b"".join(frames))
    assert [g.frame for g in got] == [frames[0], frames[5]]
    c = rx.counters
    assert (c.unsigned, c.bad_signature, c.replayed) == (1, 1, 2)


def test_the_jetsons_heartbeat_must_be_signed_telemetry_need_not_be() -> None:
    # the STM32 judges the Jetson's liveness by it: a replayed heartbeat must not count
    rx = stm32_receiver(key=KEY)
    ok = jetson_encoder(SigningConfig(key=KEY))
    bad = jetson_encoder(SigningConfig(key=WRONG))
    hb = Heartbeat(18, 8, 0, 0, 4)
    got = rx.feed(ok.encode(hb, 0, sign=False) + bad.encode(hb, 0) + ok.encode(hb, 0))
    assert [g.signed for g in got] == [True]
    assert (rx.counters.unsigned, rx.counters.bad_signature) == (1, 1)
    # telemetry to the Jetson goes unsigned, and a signed frame there is still verified
    jrx = jetson_receiver(key=KEY)
    stm32 = stm32_encoder(SigningConfig(key=KEY))
    att = Attitude(0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.1)
    got = jrx.feed(stm32.encode(att, 0) + stm32.encode(att, 0, sign=True))
    assert [g.signed for g in got] == [False, True]


def test_forged_far_future_frame_does_not_lock_out_the_genuine_sender() -> None:
    enc = jetson_encoder(SigningConfig(key=KEY))
    rx = stm32_receiver(key=KEY)
    genuine = enc.encode(_ref(20_000), 20_000)
    # The attacker copies a genuine frame, sets a far-future timestamp, cannot sign it.
    forged = resign(genuine, WRONG, timestamp=(1 << 48) - 2)
    later = [enc.encode(_ref(t), t) for t in (40_000, 60_000, 80_000)]
    got = rx.feed(genuine + forged + b"".join(later))
    assert [g.frame for g in got] == [genuine, *later]
    assert rx.counters.bad_signature == 1 and rx.counters.replayed == 0


@pytest.mark.skipif(
    pymavlink.__version__ != "2.4.50",
    reason="pins the pymavlink 2.4.50 signing defect that our receiver works around; another "
    "version may have fixed it, and this check then has no subject (the installed pymavlink: "
    "no issue removes this skip)",
)
def test_pymavlink_2_4_50_is_locked_out_by_the_same_forgery() -> None:
    # Why the receiver verifies the signature itself: pymavlink stores the forged
    # timestamp before checking the signature, then refuses the genuine frames.
    enc = jetson_encoder(SigningConfig(key=KEY))
    genuine = enc.encode(_ref(20_000), 20_000)
    forged = resign(genuine, WRONG, timestamp=(1 << 48) - 2)
    later = enc.encode(_ref(40_000), 40_000)
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    mav.signing.secret_key = KEY
    msgs = mav.parse_buffer(genuine + forged + later) or []
    assert [m.get_type() for m in msgs] == ["SET_POSITION_TARGET_LOCAL_NED", "BAD_DATA", "BAD_DATA"]
    assert mav.signing.goodsig_count == 1 and mav.signing.badsig_count == 2


def test_new_stream_older_than_the_window_is_refused() -> None:
    rx = stm32_receiver(key=KEY)
    now = jetson_encoder(SigningConfig(key=KEY, link_id=0))
    rx.feed(now.encode(_ref(120_000_000), 120_000_000))  # 120 s in
    old_start = DEFAULT_INITIAL_TIMESTAMP + 120_000_000 // 10 - NEW_STREAM_WINDOW - 1
    other = jetson_encoder(SigningConfig(key=KEY, link_id=1, initial_timestamp=old_start))
    fresh = jetson_encoder(SigningConfig(key=KEY, link_id=2, initial_timestamp=old_start + 2))
    assert rx.feed(other.encode(_ref(0), 0)) == []
    assert rx.counters.replayed == 1
    assert len(rx.feed(fresh.encode(_ref(0), 0))) == 1


def test_timestamps_strictly_increase_and_follow_simulated_time() -> None:
    enc = jetson_encoder(SigningConfig(key=KEY))
    stamps = []
    for t in (0, 0, 0, 5, 20_000, 20_000, 10):  # same or earlier times still increase
        stamps.append(int.from_bytes(enc.encode(_ref(t - t % 1000), t)[-12:-6], "little"))
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert stamps[4] == DEFAULT_INITIAL_TIMESTAMP + 2000
    assert enc.signing_timestamp == stamps[-1] + 1


def test_runs_are_deterministic() -> None:
    def run() -> bytes:
        enc = jetson_encoder()
        return b"".join(enc.encode(_ref(t), t) for t in range(0, 1_000_000, 20_000))

    assert run() == run()


def test_signing_configuration_errors() -> None:
    with pytest.raises(ProtocolError, match="exactly 32 bytes"):
        SigningConfig(key=b"0" * 31)
    with pytest.raises(ProtocolError, match="link_id 256"):
        SigningConfig(link_id=256)
    with pytest.raises(ProtocolError, match="48 bits"):
        SigningConfig(initial_timestamp=1 << 48)
    with pytest.raises(ProtocolError, match="need a SigningConfig"):
        MavlinkEncoder(1, 191, None, ["SET_POSITION_TARGET_LOCAL_NED"])
    unsigned_only = MavlinkEncoder(1, 191, None)
    with pytest.raises(EncodeError, match="must be signed"):
        unsigned_only.encode(_ref(0), 0, sign=True)


def test_default_key_is_the_published_development_key() -> None:
    assert hashlib.sha256(b"tasr-fil development link key").digest() == DEFAULT_SIGNING_KEY
    assert len(DEFAULT_SIGNING_KEY) == 32


# --- signing time: sessions, resets, the future ---------------------------------------------


def test_a_frame_signed_before_the_receivers_boot_is_refused() -> None:
    # the STM32 booted at 10 s of the session (a reset); the Jetson's frame of 5 s is older
    boot = SigningClock(DEFAULT_INITIAL_TIMESTAMP, boot_us=10_000_000)
    rx = stm32_receiver(key=KEY, clock=boot)
    enc = jetson_encoder(SigningConfig(key=KEY))
    old, new = enc.encode(_ref(5_000_000), 5_000_000), enc.encode(_ref(10_020_000), 10_020_000)
    got = rx.feed(old + new, 10_021_000)
    assert [g.frame for g in got] == [new]
    assert rx.counters.replayed == 1


def test_a_frame_of_an_earlier_session_is_refused_whatever_its_stream() -> None:
    today = SigningConfig(key=KEY, initial_timestamp=DEFAULT_INITIAL_TIMESTAMP + 8_640_000_000)
    rx = stm32_receiver(key=KEY, clock=SigningClock(today.initial_timestamp))
    yesterday = MavlinkEncoder(255, 190, SigningConfig(key=KEY), ["COMMAND_LONG"])  # a GCS
    disarm = yesterday.encode(CommandLong.arm_disarm(False, 1, 1), 50_000_000)
    assert rx.feed(disarm, 3_000_000) == [] and rx.counters.replayed == 1


def test_a_frame_from_the_future_is_refused_and_locks_no_one_out() -> None:
    clock = SigningClock(DEFAULT_INITIAL_TIMESTAMP)
    rx = stm32_receiver(key=KEY, clock=clock)
    enc = jetson_encoder(SigningConfig(key=KEY))
    rerun = jetson_encoder(SigningConfig(key=KEY))  # the same session's start, another run
    ahead = rerun.encode(_ref(8_000_000), 8_000_000)  # 5 s ahead, the same stream
    near = jetson_encoder(SigningConfig(key=KEY, link_id=3)).encode(_ref(3_050_000), 3_050_000)
    genuine = [enc.encode(_ref(t), t) for t in (3_000_000, 3_020_000, 3_040_000)]
    got = rx.feed(genuine[0] + ahead + near + genuine[1] + genuine[2], 3_000_100)
    assert [g.frame for g in got] == [genuine[0], near, genuine[1], genuine[2]]
    assert rx.counters.future == 1  # 50 ms ahead is within the window, 5 s is not
    # without the time the check cannot apply (as pymavlink's receiver, which has none)
    assert len(stm32_receiver(key=KEY).feed(ahead)) == 1


def test_a_verified_newer_timestamp_is_adopted_by_the_node() -> None:
    # a Jetson whose clock lost the time runs on from its storage: behind the STM32
    jetson_clock = SigningClock(
        DEFAULT_INITIAL_TIMESTAMP,
        stored=DEFAULT_INITIAL_TIMESTAMP,
        boot_us=2_000_000,
        rtc_at_boot=0,
    )
    jrx = jetson_receiver(key=KEY, clock=jetson_clock)
    jenc = jetson_encoder(SigningConfig(key=KEY), clock=jetson_clock)
    stm32 = stm32_encoder(SigningConfig(key=KEY))
    hb = stm32.encode(Heartbeat(12, 0, 0, 0, 4), 2_500_000)  # signed, the session's time
    before = jenc.encode(_ref(2_600_000), 2_600_000)
    assert len(jrx.feed(hb, 2_600_000)) == 1  # 2.5 s ahead: within the Jetson's window
    after = jenc.encode(_ref(2_620_000), 2_620_000)
    stamp = int.from_bytes(after[-12:-6], "little")
    assert int.from_bytes(before[-12:-6], "little") < DEFAULT_INITIAL_TIMESTAMP + 250_000 < stamp


def test_an_unsigned_frame_forged_over_a_signed_one_swallows_nothing() -> None:
    # a forged HEARTBEAT header whose CRC is solved over the genuine frame's first 9 bytes:
    # refused where frames must be signed, delivered beside the genuine one where not
    genuine = jetson_encoder(SigningConfig(key=KEY)).encode(_ref(20_000), 20_000)
    prefix = forge_prefix(genuine)
    assert len(prefix) == 12
    rx = stm32_receiver(key=KEY)
    assert [g.frame for g in rx.feed(prefix + genuine)] == [genuine]
    assert rx.counters.unsigned == 1
    loose = stm32_receiver(key=KEY, require_signed=())
    got = [g.frame for g in loose.feed(prefix + genuine)]
    assert got == [prefix + genuine[:9], genuine] and loose.counters.overlap == 1
