"""Authenticated actuator commands on CAN, in the manner of AUTOSAR SecOC (pure, no I/O).

The E2E CRC and counter of :mod:`protocols.can_codec` catch errors, not senders: any node on
the bus can send a PWM_CMD frame with a valid CRC. So every tick the STM32 follows its
actuator commands (the frames whose DBC attribute ``SecOCAuthenticator`` names PWM_AUTH:
PWM_CMD_0..4 and TAU_ACHIEVED) with a PWM_AUTH frame carrying

- ``Freshness``: the low 20 bits of the freshness value FV, the STM32's signing time
  (:class:`~protocols.signing_time.SigningClock`: 10 µs since 2015-01-01, persisted, so it
  never repeats across resets and sessions; 2²⁰ · 10 µs = 10.5 s of range);
- ``Mac``: the first 32 bits of HMAC-SHA256(key, SecOCDataID (2 B) ‖ FV (6 B) ‖ for each
  authenticated frame of the tick in id order: its id (2 B) and its payload), all
  little-endian.

The actuator node holds the commands whose CRC, length and ranges are right (the MAC and
FV give freshness, so the E2E counter does not decide here: a spoofer that takes the next
counter cannot get the genuine frame refused) and applies them only when the tick's
PWM_AUTH verifies: FV rebuilt from its 20 bits as the value nearest the node's own clock,
within ±``FV_WINDOW`` of it and newer than the last accepted FV, and the MAC equal over
exactly one frame of each expected id. It keeps the newest ``CANDIDATES`` frames of each id,
so the genuine set still verifies beside a spoofed or replayed frame. A spoofed frame never
verifies; a replayed set carries an old FV. Either way no actuator moves.
"""

from __future__ import annotations

import hashlib
import hmac
import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

from protocols.can_codec import CanDatabase, DecodedCanFrame, e2e_crc, load_database
from protocols.errors import ProtocolError
from protocols.signing_time import SigningClock

AUTH_FRAME = "PWM_AUTH"  # the DBC frame carrying the MAC
FRESHNESS_BITS = 20  # [bit] transmitted part of the freshness value
MAC_BITS = 32  # [bit] transmitted part of the MAC
MAC_BYTES = MAC_BITS // 8
FV_BYTES = 6  # [B] the full freshness value in the MAC's input (48-bit signing time)
KEY_LEN = 32  # [B] HMAC-SHA256 key
# [10 µs] how far the freshness value may be from the actuator node's clock: the PWM frames
# arrive a few ms after the STM32's tick; its signing time may lead its RTC by the 100 ms a
# Jetson frame can move it (protocols.mavlink_codec.STM32_FUTURE_WINDOW)
FV_WINDOW = 20_000  # 200 ms
# A published development key (as the MAVLink one): deterministic runs and tests. Replace
# it on real hardware.
DEFAULT_PWM_KEY = hashlib.sha256(b"tasr-fil development CAN key").digest()

CANDIDATES = 3  # frames of one id held for a tick: the genuine one and two intruders
MAX_TRIES = 8  # MACs computed at most per PWM_AUTH (candidate combinations)
# [µs] a command held this close before a PWM_AUTH came in its tick (a set arrives within
# about 1 ms): beside the genuine one it is an intruder; older, left over from a tick before
INTRUDER_WINDOW_US = 10_000

_FV_MOD = 1 << FRESHNESS_BITS
_FV_MASK = _FV_MOD - 1


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes) or len(key) != KEY_LEN:
        raise ProtocolError(
            f"PWM authentication key of {len(key) if isinstance(key, bytes) else type(key)} "
            f"is not allowed: exactly {KEY_LEN} bytes"
        )


def pwm_mac(key: bytes, data_id: int, fv: int, frames: Iterable[tuple[int, bytes]]) -> int:
    """The 32-bit MAC of a tick's authenticated ``frames`` ((id, payload), id order)."""
    parts = [data_id.to_bytes(2, "little"), fv.to_bytes(FV_BYTES, "little")]
    for fid, data in frames:
        parts.append(fid.to_bytes(2, "little"))
        parts.append(data)
    # one-shot HMAC over the joined input: the same MAC as updating an hmac object
    return int.from_bytes(hmac.digest(key, b"".join(parts), "sha256")[:MAC_BYTES], "little")


def rebuild_freshness(truncated: int, near: int) -> int:
    """The full freshness value with low bits ``truncated`` nearest to ``near`` [10 µs]."""
    base = (near & ~_FV_MASK) | (truncated & _FV_MASK)
    return min((base - _FV_MOD, base, base + _FV_MOD), key=lambda v: (abs(v - near), v))


class PwmAuthenticator:
    """The STM32's side: the PWM_AUTH raw values of one tick's authenticated frames."""

    def __init__(
        self, clock: SigningClock, key: bytes = DEFAULT_PWM_KEY, db: CanDatabase | None = None
    ) -> None:
        _check_key(key)
        self._db = load_database() if db is None else db
        self._layout = self._db.message(AUTH_FRAME)
        self._ids = frozenset(m.frame_id for m in self._db.authenticated_by(AUTH_FRAME))
        self._clock = clock
        self._key = key

    @property
    def authenticated_ids(self) -> frozenset[int]:
        """The frame ids PWM_AUTH authenticates."""
        return self._ids

    def auth_raw(self, frames: Sequence[tuple[int, bytes]], t_us: int) -> dict[str, int]:
        """PWM_AUTH's raw values for the authenticated ``frames`` sent in the tick at
        ``t_us`` (others, such as the heartbeat, are left out)."""
        fv = self._clock.next(t_us)
        mine = sorted((fid, data) for fid, data in frames if fid in self._ids)
        mac = pwm_mac(self._key, self._layout.secoc_data_id, fv, mine)
        return {"Freshness": fv & _FV_MASK, "Mac": mac}


@dataclass(slots=True)
class PwmAuthCounters:
    """What the actuator node's verifier saw."""

    authenticated: int = 0  # ticks whose commands verified and were applied
    bad_mac: int = 0  # MAC mismatch: a spoofed or missing frame, or a forged PWM_AUTH
    stale: int = 0  # freshness value not newer than the last, or outside the window
    intruders: int = 0  # frames beside a verified tick's commands: spoofed or replayed
    discarded: int = 0  # commands no PWM_AUTH verified (the tick's PWM_AUTH was lost)

    def as_dict(self) -> dict[str, int]:
        """Counters by name (for recording)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


class PwmVerifier:
    """The actuator node's side: holds the tick's commands until PWM_AUTH verifies them.

    ``expected`` are the names of the commands the node applies each tick (PWM_CMD_0..4,
    and TAU_ACHIEVED in the ideal-actuator rehearsal); a tick's set verifies only with
    exactly one of each.
    """

    def __init__(
        self,
        clock: SigningClock,
        expected: Iterable[str],
        key: bytes = DEFAULT_PWM_KEY,
        db: CanDatabase | None = None,
    ) -> None:
        _check_key(key)
        self._db = load_database() if db is None else db
        self._layout = self._db.message(AUTH_FRAME)
        allowed = {m.name for m in self._db.authenticated_by(AUTH_FRAME)}
        self._expected = frozenset(expected)
        if not self._expected or not self._expected <= allowed:
            raise ProtocolError(
                f"authenticated commands {sorted(self._expected)} are not allowed: a "
                f"non-empty subset of {sorted(allowed)}"
            )
        self._clock = clock
        self._key = key
        self._order = tuple(m for m in self._db.messages if m.name in self._expected)
        self._by_id = {m.frame_id: m for m in self._order}
        self._held: dict[str, list[tuple[DecodedCanFrame, bytes]]] = {}
        self._last_fv: int | None = None
        self.counters = PwmAuthCounters()
        self.last_failure = ""

    @property
    def clock(self) -> SigningClock:
        """The node's clock the freshness values are judged by."""
        return self._clock

    def offer(self, decoded: DecodedCanFrame, data: bytes) -> None:
        """Hold a command until the tick's PWM_AUTH (the newest ``CANDIDATES`` of each id:
        the MAC decides which is genuine)."""
        if decoded.name in self._expected:
            held = self._held.setdefault(decoded.name, [])
            if any(d == bytes(data) for _, d in held):
                return  # the same frame again (a duplicate on the bus): nothing new
            held.append((decoded, bytes(data)))
            if len(held) > CANDIDATES:
                self.counters.intruders += len(held) - CANDIDATES
                del held[:-CANDIDATES]

    def offer_raw(self, frame_id: int, data: bytes, t_us: int) -> bool:
        """Hold a command frame whose DLC, E2E CRC and ranges are right, whatever its
        counter; False when it is not one (or not a command of this node)."""
        layout = self._by_id.get(frame_id)
        if layout is None or len(data) != layout.dlc:
            return False
        if e2e_crc(layout.data_id, data[1:]) != data[0]:
            return False
        raw = layout.unpack(data)
        if not all(s.raw_min <= v <= s.raw_max for s, v in zip(layout.signals, raw, strict=True)):
            return False
        values = dict(zip(layout.signal_names, raw, strict=True))
        decoded = DecodedCanFrame(t_us, layout.name, frame_id, data[1] & 0x0F, values, 0)
        self.offer(decoded, data)
        return True

    def verify(self, auth: DecodedCanFrame, t_us: int) -> tuple[DecodedCanFrame, ...] | None:
        """The held commands, in id order, when ``auth`` (a decoded PWM_AUTH) verifies them at
        ``t_us`` (they are then released); else None, and they stay held (a forged PWM_AUTH
        cannot make the genuine one find nothing)."""
        now = self._clock.now(t_us)
        fv = rebuild_freshness(auth.raw["Freshness"], now)
        if abs(fv - now) > FV_WINDOW or (self._last_fv is not None and fv <= self._last_fv):
            self.counters.stale += 1
            self.last_failure = f"freshness {fv} not fresh at {now} (last {self._last_fv})"
            return None
        # commands of an earlier tick (its PWM_AUTH lost, or replayed then) are no part of
        # this one: the STM32 sends a tick's commands within a millisecond before it
        held: dict[str, list[tuple[DecodedCanFrame, bytes]]] = {}
        for name, items in self._held.items():
            recent = [it for it in items if t_us - it[0].timestamp_us < INTRUDER_WINDOW_US]
            self.counters.discarded += len(items) - len(recent)
            if recent:
                held[name] = recent
        self._held = held
        missing = sorted(self._expected - set(held))
        want = auth.raw["Mac"].to_bytes(MAC_BYTES, "little")
        # per id in id order, newest first: with nothing intruding one MAC decides
        per_id = [list(reversed(held[m.name])) for m in self._order if m.name in held]
        for tries, combo in enumerate(itertools.product(*per_id)):
            if missing or tries >= MAX_TRIES:
                break
            mac = pwm_mac(
                self._key,
                self._layout.secoc_data_id,
                fv,
                ((d.frame_id, data) for d, data in combo),
            )
            if hmac.compare_digest(mac.to_bytes(MAC_BYTES, "little"), want):
                self._last_fv = fv
                self._clock.observe(fv)  # what the node persists covers it
                self.counters.authenticated += 1
                # the others were sent in this tick beside ours: spoofed or replayed
                self.counters.intruders += sum(len(v) for v in held.values()) - len(combo)
                self._held = {}
                return tuple(d for d, _ in combo)
        self.counters.bad_mac += 1
        self.last_failure = "MAC mismatch" + (f" (missing {missing})" if missing else "")
        return None

    def verify_raw(
        self, frame_id: int, data: bytes, t_us: int
    ) -> tuple[DecodedCanFrame, ...] | None:
        """As :meth:`verify`, from a PWM_AUTH frame whose DLC and E2E CRC are right
        (whatever its counter: the freshness value decides); None for anything else."""
        layout = self._layout
        if frame_id != layout.frame_id or len(data) != layout.dlc:
            return None
        if e2e_crc(layout.data_id, data[1:]) != data[0]:
            return None
        values = dict(zip(layout.signal_names, layout.unpack(data), strict=True))
        auth = DecodedCanFrame(t_us, layout.name, frame_id, data[1] & 0x0F, values, 0)
        return self.verify(auth, t_us)


__all__ = [
    "AUTH_FRAME",
    "DEFAULT_PWM_KEY",
    "FRESHNESS_BITS",
    "FV_WINDOW",
    "MAC_BITS",
    "PwmAuthCounters",
    "PwmAuthenticator",
    "PwmVerifier",
    "pwm_mac",
    "rebuild_freshness",
]
