"""Listeners on the MAVLink receiver see exactly the frames that passed, in order."""

from __future__ import annotations

from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.mavlink_codec import Received, jetson_encoder, stm32_receiver
from protocols.mavlink_messages import CommandLong, Heartbeat, PositionTargetLocalNed
from protocols.mavlink_world import ReferenceSetpoint, position_target_from_reference

HB = Heartbeat(18, 8, 0, 0, 4)


def _ref(t_us: int) -> PositionTargetLocalNed:
    return position_target_from_reference(ReferenceSetpoint(t_us, *([0.75] * 11)), 1, 1)


def _parts() -> tuple[list[bytes], list[bytes]]:
    """Good frames with refused ones between them: (the stream's parts, the good frames)."""
    enc = jetson_encoder()
    good = [enc.encode(HB, 0), enc.encode(_ref(20_000), 20_000)]
    crc = bytearray(enc.encode(HB, 20_000))
    crc[12] ^= 0x40  # CRC error
    unsigned = enc.encode(_ref(40_000), 40_000, sign=False)  # must be signed
    replayed = good[1]  # same signing timestamp again
    wrong_target = enc.encode(replace(_ref(60_000), target_system=2), 60_000, validate=False)
    good.append(enc.encode(CommandLong.arm_disarm(True, 1, 1), 80_000))
    out_of_range = enc.encode(replace(_ref(100_000), x=1500.0), 100_000, validate=False)
    good.append(enc.encode(_ref(120_000), 120_000))
    parts = [good[0], bytes(crc), good[1], unsigned, replayed, b"junk", wrong_target]
    return [*parts, good[2], out_of_range, good[3]], good


def _stream() -> tuple[bytes, list[bytes]]:
    parts, good = _parts()
    return b"".join(parts), good


def test_a_listener_sees_the_accepted_frames_only_in_order() -> None:
    stream, good = _stream()
    rx = stm32_receiver()
    seen: list[Received] = []
    rx.add_listener(seen.append)
    returned = rx.feed(stream)
    assert [r.frame for r in seen] == good
    assert seen == returned
    c = rx.counters
    assert c.frames_ok == len(good)
    assert (c.crc_error, c.unsigned, c.replayed, c.wrong_target, c.out_of_range) == (1,) * 5


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=60))
def test_listeners_follow_feed_whatever_the_chunking(sizes: list[int]) -> None:
    stream, good = _stream()
    rx = stm32_receiver()
    seen: list[Received] = []
    rx.add_listener(seen.append)
    returned: list[Received] = []
    pos = 0
    for n in sizes:
        before = len(seen)
        got = rx.feed(stream[pos : pos + n])
        assert seen[before:] == got  # called within the feed that returns the frame
        returned += got
        pos += n
    returned += rx.feed(stream[pos:])
    assert seen == returned
    assert [r.frame for r in seen] == good


def test_listeners_run_in_the_order_added_and_can_be_removed() -> None:
    parts, good = _parts()
    rx = stm32_receiver()
    calls: list[tuple[str, int]] = []

    def first(r: Received) -> None:
        calls.append(("first", r.seq))

    def second(r: Received) -> None:
        calls.append(("second", r.seq))

    rx.add_listener(first)
    rx.add_listener(second)
    [a, b] = rx.feed(b"".join(parts[:3]))  # the first two good frames, a bad one between
    assert calls == [("first", a.seq), ("second", a.seq), ("first", b.seq), ("second", b.seq)]
    rx.remove_listener(first)
    calls.clear()
    rest = rx.feed(b"".join(parts[3:]))
    assert [r.frame for r in (a, b, *rest)] == good
    assert calls == [("second", r.seq) for r in rest]
    with pytest.raises(ValueError):
        rx.remove_listener(first)


def test_a_failing_listener_leaves_the_receiver_consistent() -> None:
    stream, good = _stream()
    rx = stm32_receiver()

    def fail(r: Received) -> None:
        raise RuntimeError("listener failed")

    rx.add_listener(fail)
    with pytest.raises(RuntimeError):
        rx.feed(stream)
    rx.remove_listener(fail)
    assert rx.pending_bytes == 0 and rx.feed(b"") == []  # consumed: nothing delivered twice
    assert rx.counters.frames_ok == len(good)
