"""MAVLink 2 signing: verified first, replays refused, forged far-future frames lock no one out."""

from __future__ import annotations

import hashlib
import itertools

import pymavlink
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError, ProtocolError
from protocols.mavlink_codec import (
    DEFAULT_INITIAL_TIMESTAMP,
    DEFAULT_SIGNING_KEY,
    NEW_STREAM_WINDOW,
    MavlinkEncoder,
    SigningConfig,
    frame_signature,
    jetson_encoder,
    stm32_receiver,
)
from protocols.mavlink_messages import Heartbeat, PositionTargetLocalNed
from protocols.mavlink_world import ReferenceSetpoint, position_target_from_reference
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


def test_heartbeat_may_be_unsigned_but_a_signed_one_is_still_verified() -> None:
    rx = stm32_receiver(key=KEY)
    ok = jetson_encoder(SigningConfig(key=KEY))
    bad = jetson_encoder(SigningConfig(key=WRONG))
    hb = Heartbeat(18, 8, 0, 0, 4)
    got = rx.feed(ok.encode(hb, 0) + bad.encode(hb, 0, sign=True) + ok.encode(hb, 0, sign=True))
    assert [g.signed for g in got] == [False, True]
    assert rx.counters.bad_signature == 1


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
    reason="pins the pymavlink 2.4.50 signing defect that our receiver works around (issue "
    "4, the links); another version may have fixed it, and this check then has no subject",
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
