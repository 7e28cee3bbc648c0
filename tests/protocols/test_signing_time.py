"""Signing time: real time since 2015 in 10 µs, a node's clock never behind its storage."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from protocols.errors import ProtocolError
from protocols.signing_time import (
    TIMESTAMP_MAX,
    SigningClock,
    datetime_of,
    decode_stored,
    encode_stored,
    parse_start,
    timestamp_of,
)

JAN_2024 = 3287 * 86_400 * 100_000  # [10 µs] 2024-01-01T00:00:00Z


@pytest.mark.parametrize(
    "text", ["2024-01-01", "2024-01-01T00:00:00Z", "2024-01-01T01:00:00+01:00", "2024-01-01 00:00"]
)
def test_start_times_parse_to_signing_timestamps(text: str) -> None:
    assert parse_start(text) == JAN_2024


def test_conversions_round_trip_and_bad_times_are_refused() -> None:
    when = datetime(2025, 6, 1, 8, 30, 0, 123_450, tzinfo=UTC)
    assert datetime_of(timestamp_of(when)) == when
    for bad in ("yesterday", "2014-12-31", "2200-01-01", ""):
        with pytest.raises(ProtocolError, match="not allowed"):
            parse_start(bad)
    with pytest.raises(ProtocolError, match="no time zone"):
        timestamp_of(datetime(2025, 1, 1))  # a naive time, on purpose


def test_a_clock_boots_from_its_rtc_or_past_its_storage() -> None:
    fresh = SigningClock(JAN_2024, boot_us=0)
    assert fresh.boot_timestamp == JAN_2024 and fresh.now(20_000) == JAN_2024 + 2_000
    # the storage is ahead of the RTC (the clock went back): it runs on from the storage
    behind = SigningClock(JAN_2024, stored=JAN_2024 + 500_000, boot_us=0)
    assert behind.boot_timestamp == JAN_2024 + 500_001
    assert behind.now(1_000_000) == JAN_2024 + 600_001
    # the storage is behind: the RTC wins
    ahead = SigningClock(JAN_2024, stored=JAN_2024 - 1, boot_us=0)
    assert ahead.boot_timestamp == JAN_2024
    # a clock that lost the time reads 0 at boot
    reset = SigningClock(JAN_2024, stored=JAN_2024 + 7, boot_us=3_000_000, rtc_at_boot=0)
    assert reset.rtc(3_000_000) == 0 and reset.boot_timestamp == JAN_2024 + 8


def test_outgoing_timestamps_strictly_increase_and_adopt_newer_ones() -> None:
    c = SigningClock(JAN_2024)
    stamps = [c.next(t) for t in (0, 0, 5, 20_000, 10)]
    assert stamps == [JAN_2024, JAN_2024 + 1, JAN_2024 + 2, JAN_2024 + 2_000, JAN_2024 + 2_001]
    c.observe(JAN_2024 + 9_000)  # a verified incoming timestamp, newer
    assert c.next(30_000) == JAN_2024 + 9_001
    c.observe(JAN_2024)  # an older one changes nothing
    assert c.stored_value(40_000) == JAN_2024 + 9_001
    assert c.stored_value(2_000_000) == JAN_2024 + 200_000  # the clock, when it is ahead


def test_a_stored_value_is_never_reused_after_a_reset() -> None:
    first = SigningClock(JAN_2024)
    used = [first.next(t) for t in range(0, 1_000_000, 20_000)]
    record = encode_stored(first.stored_value(1_000_000))
    # the RTC reset to the session start: the next boot starts past every used timestamp
    second = SigningClock(JAN_2024, stored=decode_stored(record), boot_us=0)
    assert second.next(0) > max(used)


def test_rtc_faults_step_and_drift() -> None:
    c = SigningClock(JAN_2024)
    c.adjust_rtc(1_000_000, step=50_000)  # +0.5 s
    assert c.rtc(1_000_000) == JAN_2024 + 150_000
    c.adjust_rtc(2_000_000, ppm=200_000)  # 20 % fast from 2 s on
    assert c.rtc(3_000_000) == JAN_2024 + 250_000 + 120_000


def test_storage_records_are_checked() -> None:
    rec = encode_stored(JAN_2024)
    assert len(rec) == 8 and decode_stored(rec) == JAN_2024
    assert decode_stored(None) is None
    assert decode_stored(rec[:-1]) is None  # cut short
    assert decode_stored(bytes([rec[0] ^ 1]) + rec[1:]) is None  # damaged
    with pytest.raises(ProtocolError, match="48 bits"):
        SigningClock(TIMESTAMP_MAX + 1)
