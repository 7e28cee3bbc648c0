"""Signing time of a node: real time since 2015-01-01 in 10 µs units, never reused.

MAVLink 2 message signing (mavlink.io, "Message signing", Timestamp handling) wants each
node's signing timestamp to be real time — 10 µs units since 2015-01-01T00:00:00Z, 48 bits —
and never to repeat, across resets and power cycles:

- the node keeps its timestamp in persistent storage, written at least once a minute and
  at shutdown, and starts at boot from max(its clock, the stored value);
- every outgoing signed frame carries a timestamp greater than the previous one;
- a verified incoming timestamp greater than the node's own is adopted (the C library's
  ``signing->timestamp = max``), so a node whose clock is behind catches up.

:class:`SigningClock` is that state, pure (no I/O, no wall clock): the node's real-time clock
(RTC) is ``rtc_at_zero + t_us / 10`` of the injected time ``t_us``, optionally stepped or
made to drift (clock faults); the storage is read and written by the node through its
persistent-storage HAL. The PWM frames' freshness value (:mod:`protocols.secoc`) counts on
the same clock, so it never repeats either.
"""

from __future__ import annotations

import binascii
from datetime import UTC, datetime, timedelta

from protocols.errors import ProtocolError

SIGNING_EPOCH = datetime(2015, 1, 1, tzinfo=UTC)  # MAVLink signing epoch
US_PER_UNIT = 10  # [µs] one signing timestamp unit
TIMESTAMP_MAX = (1 << 48) - 1  # [10 µs] the signature's 48-bit field (until 2104)
PPM = 1_000_000  # [ppm] parts per million in one
STORAGE_KEY = "signing_time"  # the record a node keeps its signing time in
STORED_LEN = 8  # [B] record: 48-bit timestamp (little-endian), CRC-16/CCITT of it
CRC_INIT = 0xFFFF  # CRC-16/CCITT-FALSE initial value


def encode_stored(stamp: int) -> bytes:
    """The persistent-storage record of a signing timestamp."""
    body = stamp.to_bytes(6, "little")
    return body + binascii.crc_hqx(body, CRC_INIT).to_bytes(2, "little")


def decode_stored(record: bytes | None) -> int | None:
    """The timestamp of a storage record; None when there is none or it is damaged (a
    write cut short: the node then boots from its clock alone)."""
    if record is None or len(record) != STORED_LEN:
        return None
    body = record[:6]
    if binascii.crc_hqx(body, CRC_INIT) != int.from_bytes(record[6:], "little"):
        return None
    return int.from_bytes(body, "little")


def timestamp_of(when: datetime) -> int:
    """The signing timestamp [10 µs since 2015-01-01T00:00:00Z] of an aware datetime."""
    if when.tzinfo is None:
        raise ProtocolError(f"time {when.isoformat()} has no time zone: give one (e.g. Z)")
    delta = when - SIGNING_EPOCH
    stamp = (delta // timedelta(microseconds=1)) // US_PER_UNIT
    if not 0 <= stamp <= TIMESTAMP_MAX:
        raise ProtocolError(
            f"time {when.isoformat()} is not allowed: 2015-01-01T00:00:00Z .. "
            f"{datetime_of(TIMESTAMP_MAX).isoformat()} (48-bit signing timestamps)"
        )
    return stamp


def datetime_of(stamp: int) -> datetime:
    """The UTC datetime of a signing timestamp [10 µs since 2015-01-01]."""
    return SIGNING_EPOCH + timedelta(microseconds=stamp * US_PER_UNIT)


def parse_start(text: str) -> int:
    """The signing timestamp of an ISO 8601 date or date-time (UTC when no offset is given).

    ``2024-01-01``, ``2024-01-01T12:00:00Z`` and ``2024-01-01T13:00:00+01:00`` are the same
    kind of value; anything else raises :class:`ProtocolError` saying what is allowed.
    """
    try:
        when = datetime.fromisoformat(text)
    except (TypeError, ValueError) as exc:
        raise ProtocolError(
            f"start time {text!r} is not allowed: an ISO 8601 date or date-time such as "
            "2024-01-01 or 2024-01-01T12:00:00Z"
        ) from exc
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return timestamp_of(when)


class SigningClock:
    """A node's signing time (pure state; time is injected as integer µs).

    ``rtc_at_zero`` is what the node's real-time clock reads at ``t_us = 0`` [10 µs since
    2015] (``rtc_at_boot``, when given, what it reads at boot instead: a clock that lost the
    time reads 0); ``stored`` the timestamp its persistent storage holds (None: nothing
    stored); ``boot_us`` when the node booted. From then on:

    - :meth:`now` is the node's clock: the RTC, run on from ``stored + 1`` when the RTC was
      behind the storage at boot (a clock reset), so it never goes back past the storage;
    - :attr:`boot_timestamp` is :meth:`now` at boot: anything signed before it was signed
      before this boot (an earlier session, or before a reset);
    - :meth:`next` gives an outgoing frame its timestamp: max(previous + 1, now);
    - :meth:`observe` adopts a greater verified incoming timestamp;
    - :meth:`stored_value` is what to persist: every timestamp used, and the clock.
    """

    __slots__ = (
        "_anchor_reading",
        "_anchor_us",
        "_boot_lead",
        "_boot_us",
        "_last",
        "_ppm",
        "_stored",
    )

    def __init__(
        self,
        rtc_at_zero: int,
        *,
        stored: int | None = None,
        boot_us: int = 0,
        rtc_at_boot: int | None = None,
    ) -> None:
        for name, value in (
            ("rtc_at_zero", rtc_at_zero),
            ("stored", stored or 0),
            ("rtc_at_boot", rtc_at_boot or 0),
        ):
            if not 0 <= value <= TIMESTAMP_MAX:
                raise ProtocolError(
                    f"signing clock {name} {value} is not allowed: 0..{TIMESTAMP_MAX} (48 bits)"
                )
        # the RTC reads _anchor_reading [10 µs] at _anchor_us [µs]
        self._anchor_us = 0 if rtc_at_boot is None else boot_us
        self._anchor_reading = rtc_at_zero if rtc_at_boot is None else rtc_at_boot
        self._ppm = 0  # [ppm] RTC rate error
        self._stored = stored
        self._boot(boot_us)

    def _boot(self, boot_us: int) -> None:
        self._boot_us = boot_us
        floor = -1 if self._stored is None else self._stored
        self._boot_lead = max(0, floor + 1 - self.rtc(boot_us))  # [10 µs]
        self._last = self.now(boot_us) - 1  # [10 µs] the newest timestamp used or adopted

    def start_rtc(self, rtc_at_zero: int, boot_us: int = 0) -> None:
        """Set what the RTC reads at t = 0, and boot again at ``boot_us``: for a node that
        learns the time base after it booted (a real-time run agrees on its common start
        then) and has signed nothing yet."""
        if not 0 <= rtc_at_zero <= TIMESTAMP_MAX:
            raise ProtocolError(f"signing clock rtc_at_zero {rtc_at_zero} is not allowed: 48 bits")
        self._anchor_us, self._anchor_reading = 0, rtc_at_zero
        self._boot(boot_us)

    def rtc(self, t_us: int) -> int:
        """The real-time clock's reading at ``t_us`` [10 µs since 2015], 0 at the least."""
        dt = t_us - self._anchor_us
        return max(0, self._anchor_reading + dt * (PPM + self._ppm) // (US_PER_UNIT * PPM))

    def now(self, t_us: int) -> int:
        """The node's clock at ``t_us`` [10 µs]: the RTC, never behind the storage at boot."""
        return self.rtc(t_us) + self._boot_lead

    @property
    def boot_timestamp(self) -> int:
        """The node's clock when it booted [10 µs]."""
        return self.now(self._boot_us)

    @property
    def last(self) -> int:
        """The newest timestamp used or adopted [10 µs]."""
        return self._last

    def next(self, t_us: int) -> int:
        """The timestamp of the next outgoing signed frame sent at ``t_us`` [10 µs]."""
        stamp = max(self._last + 1, self.now(t_us))
        if stamp > TIMESTAMP_MAX:
            raise ProtocolError(f"signing timestamp {stamp} exceeds 48 bits")
        self._last = stamp
        return stamp

    def observe(self, stamp: int) -> None:
        """Adopt a verified incoming timestamp when it is greater than the node's own."""
        self._last = max(self._last, stamp)

    def stored_value(self, t_us: int) -> int:
        """What the node persists at ``t_us``: no later boot may reuse a timestamp up to it."""
        return max(self._last, self.now(t_us))

    def adjust_rtc(self, t_us: int, *, step: int = 0, ppm: int | None = None) -> None:
        """From ``t_us`` on the RTC reads ``step`` [10 µs] more and runs ``ppm`` fast
        (negative: behind, slow); ``ppm`` None keeps the rate. For clock faults."""
        reading = self.rtc(t_us) + step
        self._anchor_us, self._anchor_reading = t_us, max(0, reading)
        if ppm is not None:
            self._ppm = int(ppm)


__all__ = [
    "SIGNING_EPOCH",
    "STORAGE_KEY",
    "TIMESTAMP_MAX",
    "US_PER_UNIT",
    "SigningClock",
    "datetime_of",
    "decode_stored",
    "encode_stored",
    "parse_start",
    "timestamp_of",
]
