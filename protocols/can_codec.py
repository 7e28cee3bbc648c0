"""CAN codec of the STM32 ↔ plant bus, compiled from the one DBC file ``protocols/tasr.dbc``.

The DBC is loaded with ``cantools.database.load_file(..., strict=True)``; from its Signal
objects (start bit, length, signedness, scale, min/max) this module builds fixed bit-layout
pack/unpack functions that work on RAW integers (cantools' own encode/decode costs tens of
µs and, when scaling, rounds half-to-even; firmware frames are never scaled by it). Tests
check the fast path is bit-identical to cantools ``scaling=False``.

E2E protection of every frame (AUTOSAR profile 1 style)::

    byte 0        byte 1                bytes 2 .. DLC−1
    [ CRC-8 ]  [ ctr 3..0 | sig bits ]  [ signals, little-endian bit numbering ]

CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF, not reflected) over the 16-bit
``E2EDataID`` of the message (DBC attribute; low byte first) then bytes 1..DLC−1. The 4-bit
counter (bits 8..11) increments by one per frame sent on the id, wrapping 15 → 0.

Receiver rules per id, in order: wrong DLC, CRC mismatch → dropped. A raw value outside
the DBC's [min, max] → dropped (cantools never checks ranges on decode). Then the counter,
against the last ACCEPTED frame of the id (a refused frame changes nothing, so it cannot
get the genuine frame after it dropped): a frame must be new, not merely different —

- counter equal to the last: the same bytes are a repeat (``stale_counter``), other bytes
  a second sender on the id (``counter_conflict``, what an early-counter spoofer causes);
- counter ahead by delta ≥ 1: accepted when the sender can have sent delta frames in the
  time since, delta ≤ ⌊(Δt + cycle/2) / cycle⌋ + 1 (DBC cycle time; half a cycle of jitter,
  one frame of slack), with delta − 1 frames counted lost; otherwise an old frame replayed
  (its counter is behind the last: ``replayed``).

A replay of a frame 1 to 13 frames old is always refused while its sender is alive; 14 old,
within half a cycle of the genuine frame. A 4-bit counter cannot tell a replay 15 frames old
from the next frame: the genuine frame that follows it then shows as a conflict. After a
silence of 16 cycles any counter is accepted again (as the first frame after start is).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from importlib.resources import as_file, files
from typing import Any

import cantools
from cantools.database.errors import UnsupportedDatabaseFormatError

from protocols.errors import DatabaseError, EncodeError
from protocols.frames import CanFrame

DBC_NAME = "tasr.dbc"  # package resource of protocols
CRC_SIGNAL = "E2E_CRC"
COUNTER_SIGNAL = "E2E_Counter"
DATA_ID_ATTRIBUTE = "E2EDataID"
AUTHENTICATOR_ATTRIBUTE = "SecOCAuthenticator"  # on an authenticated frame: its MAC's frame id
SECOC_DATA_ID_ATTRIBUTE = "SecOCDataID"  # on an authenticator frame: the MAC's data id
SECOC_KEY_ID_ATTRIBUTE = "SecOCKeyId"  # on an authenticator frame: the key's id
COUNTER_MOD = 16  # 4-bit rolling counter
MAX_STD_ID = 0x7FF  # 11-bit identifiers
PWM_CHANNELS = 18  # pulse signals Pulse00..Pulse17 over the PWM_CMD_* frames
PWM_PREFIX = "PWM_CMD_"
_PULSE_RE = re.compile(r"^Pulse(\d{2})$")

CHECKED_PAYLOADS = 1024  # payloads whose check result each message layout keeps
_INT_ONLY = frozenset({int})
CRC8_POLY = 0x1D  # SAE J1850
CRC8_INIT = 0xFF
CRC8_XOR_OUT = 0xFF


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table(CRC8_POLY)


def crc8_sae_j1850(data: bytes | bytearray | memoryview) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, xor-out 0xFF, MSB first.

    Check value: ``crc8_sae_j1850(b"123456789") == 0x4B``.
    """
    crc = CRC8_INIT
    table = _CRC8_TABLE
    for b in data:
        crc = table[crc ^ b]
    return crc ^ CRC8_XOR_OUT


def e2e_crc(data_id: int, body: bytes | bytearray) -> int:
    """E2E CRC of a frame: CRC-8 over the data id (low byte, high byte) then ``body``
    (the payload without its CRC byte, i.e. bytes 1..DLC−1)."""
    return _e2e_crc_body(_e2e_seed(data_id), body)


def _e2e_seed(data_id: int) -> int:
    """CRC-8 state after the data id's two bytes (a constant of each message)."""
    crc = _CRC8_TABLE[CRC8_INIT ^ (data_id & 0xFF)]
    return _CRC8_TABLE[crc ^ ((data_id >> 8) & 0xFF)]


def _e2e_crc_body(seed: int, body: bytes | bytearray) -> int:
    """The E2E CRC from the data id's CRC state ``seed`` and the frame body."""
    crc = seed
    table = _CRC8_TABLE
    for b in body:
        crc = table[crc ^ b]
    return crc ^ CRC8_XOR_OUT


def round_half_away(x: float) -> int:
    """Round to the nearest integer, halves away from zero (C ``lround``)."""
    return math.floor(abs(x) + 0.5) * (1 if x >= 0 else -1)


@dataclass(frozen=True, slots=True)
class SignalLayout:
    """Bit layout and raw range of one DBC signal (little-endian)."""

    name: str
    start: int  # [bit] little-endian start bit (LSB)
    length: int  # [bit]
    signed: bool
    scale: float  # physical = raw · scale + offset
    offset: float
    minimum: float  # physical, from the DBC
    maximum: float
    raw_min: int
    raw_max: int
    unit: str
    comment: str
    # all ones over the signal's length (derived from ``length`` once: packing uses it)
    mask: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mask", (1 << self.length) - 1)

    def from_raw(self, raw: int) -> float:
        """Physical value of a raw integer."""
        return raw * self.scale + self.offset

    def to_raw(self, value: float, saturate: bool = True) -> int:
        """Raw integer of a physical value: round half away from zero, then saturate to
        [raw_min, raw_max] (as a sensor node does) or raise EncodeError when outside."""
        if not math.isfinite(value):
            raise EncodeError(f"{self.name} = {value!r} is not allowed: a finite value")
        raw = round_half_away((value - self.offset) / self.scale)
        if raw < self.raw_min or raw > self.raw_max:
            if not saturate:
                raise EncodeError(
                    f"{self.name} = {value!r} {self.unit} is not allowed: "
                    f"[{self.minimum:g}, {self.maximum:g}] {self.unit}"
                )
            raw = min(max(raw, self.raw_min), self.raw_max)
        return raw


@dataclass(frozen=True, slots=True)
class MessageLayout:
    """One DBC message compiled to fixed bit-layout pack/unpack on raw integers."""

    name: str
    frame_id: int
    dlc: int
    data_id: int  # E2E data id (DBC attribute E2EDataID)
    cycle_time_ms: int  # DBC GenMsgCycleTime
    senders: tuple[str, ...]
    receivers: tuple[str, ...]
    signals: tuple[SignalLayout, ...]  # payload signals, DBC order, CRC and counter excluded
    comment: str
    authenticator: int = 0  # id of the frame carrying this frame's MAC (0: not authenticated)
    secoc_data_id: int = 0  # data id the MAC of an authenticator frame covers (0: none)
    secoc_key_id: int = 0  # which key an authenticator frame's MAC uses
    # Derived once from the fields above (every frame packed or checked uses them):
    # payload signal names in DBC order, and the E2E CRC state after the data id.
    signal_names: tuple[str, ...] = field(init=False, repr=False, compare=False)
    e2e_seed: int = field(init=False, repr=False, compare=False)
    # per signal (start bit, mask, sign bit or 0, 2^length or 0, raw min, raw max): what
    # packing, unpacking and the range check read, without an attribute lookup each
    bits: tuple[tuple[int, int, int, int, int, int], ...] = field(
        init=False, repr=False, compare=False
    )

    # payloads whose CRC and ranges passed → their raw values: a pure function of the
    # bytes, and a bus brings the same payloads again and again (counter × values)
    checked: dict[bytes, tuple[int, ...]] = field(init=False, repr=False, compare=False, hash=False)

    # (counter, raw values) → the payload pack made of them (a pure function as well)
    packed: dict[tuple[int, ...], bytes] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "signal_names", tuple(s.name for s in self.signals))
        object.__setattr__(self, "e2e_seed", _e2e_seed(self.data_id))
        object.__setattr__(self, "checked", {})
        object.__setattr__(self, "packed", {})
        object.__setattr__(
            self,
            "bits",
            tuple(
                (
                    s.start,
                    s.mask,
                    (1 << (s.length - 1)) if s.signed else 0,
                    (1 << s.length) if s.signed else 0,
                    s.raw_min,
                    s.raw_max,
                )
                for s in self.signals
            ),
        )

    def remember_checked(self, data: bytes, raw: tuple[int, ...]) -> None:
        """Keep ``data``'s checked raw values (bounded: the oldest half goes when full)."""
        cache = self.checked
        if len(cache) >= CHECKED_PAYLOADS:
            for key in list(cache)[: CHECKED_PAYLOADS // 2]:
                del cache[key]
        cache[data] = raw

    def signal(self, name: str) -> SignalLayout:
        """The payload signal called ``name``."""
        for s in self.signals:
            if s.name == name:
                return s
        raise EncodeError(
            f"signal {name!r} is not in {self.name}: allowed {[s.name for s in self.signals]}"
        )

    def pack(self, counter: int, raw: Sequence[int]) -> bytes:
        """Frame payload from the counter and raw values (DBC order); CRC filled in.

        Raises EncodeError naming the signal when a value is outside its DBC range.
        """
        key = (counter, *raw)
        if {type(v) for v in raw} <= _INT_ONLY:  # exact ints: the cache may answer
            data = self.packed.get(key)
            if data is not None:
                return data
        else:
            key = ()
        bits = self.bits
        if len(raw) != len(bits):
            raise EncodeError(
                f"{self.name} takes {len(self.signals)} raw values {list(self.signal_names)}: "
                f"{len(raw)} given"
            )
        if not 0 <= counter < COUNTER_MOD:
            raise EncodeError(f"{self.name} counter {counter} is not allowed: 0..15")
        word = counter << 8
        for i, (start, mask, _sign, _span, lo, hi) in enumerate(bits):
            value = raw[i]
            if not (isinstance(value, int) and lo <= value <= hi):
                sig = self.signals[i]
                raise EncodeError(
                    f"{self.name}.{sig.name} raw {value!r} is not allowed: "
                    f"an integer in [{sig.raw_min}, {sig.raw_max}] "
                    f"([{sig.minimum:g}, {sig.maximum:g}] {sig.unit})"
                )
            word |= (value & mask) << start
        body = word.to_bytes(self.dlc, "little")[1:]
        crc = self.e2e_seed
        table = _CRC8_TABLE
        for b in body:
            crc = table[crc ^ b]
        data = bytes((crc ^ CRC8_XOR_OUT,)) + body
        if key:
            cache = self.packed
            if len(cache) >= CHECKED_PAYLOADS:
                for old in list(cache)[: CHECKED_PAYLOADS // 2]:
                    del cache[old]
            cache[key] = data
        return data

    def unpack(self, data: bytes) -> tuple[int, ...]:
        """Raw values (DBC order, sign-extended) of a payload of this message's DLC."""
        word = int.from_bytes(data, "little")
        out = []
        for start, mask, sign, span, _lo, _hi in self.bits:
            v = (word >> start) & mask
            if v & sign:  # sign is 0 for an unsigned signal
                v -= span
            out.append(v)
        return tuple(out)

    def encode(self, counter: int, values: Mapping[str, int]) -> bytes:
        """Frame payload from raw values by signal name (every signal required)."""
        names = self.signal_names
        if len(values) == len(names):
            try:
                return self.pack(counter, [values[n] for n in names])
            except KeyError:
                pass  # a name is wrong: say which below
        missing = set(names) - set(values)
        extra = set(values) - set(names)
        if missing or extra:
            raise EncodeError(
                f"{self.name} raw values: missing {sorted(missing)}, unknown {sorted(extra)}; "
                f"signals are {list(self.signal_names)}"
            )
        return self.pack(counter, [values[n] for n in self.signal_names])


def _attr(msg: Any, name: str, default: int | None = None) -> int:
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    if name not in attrs:
        if default is not None:
            return default
        raise DatabaseError(f"message {msg.name} has no {name} attribute in {DBC_NAME}")
    return int(attrs[name].value)


def _raw_bound(sig: Any, physical: float, which: str) -> int:
    raw = (float(physical) - float(sig.offset)) / float(sig.scale)
    r = round(raw)
    if abs(raw - r) > 1e-6:
        raise DatabaseError(
            f"signal {sig.name}: {which} {physical} is not a whole number of steps of "
            f"{sig.scale}: the DBC must give raw-exact bounds"
        )
    return r


def _compile_signal(sig: Any) -> SignalLayout:
    if sig.byte_order != "little_endian":
        raise DatabaseError(f"signal {sig.name} is {sig.byte_order}: only little-endian allowed")
    if sig.minimum is None or sig.maximum is None:
        raise DatabaseError(f"signal {sig.name} has no [min|max] range in {DBC_NAME}")
    lo, hi = _raw_bound(sig, sig.minimum, "min"), _raw_bound(sig, sig.maximum, "max")
    type_lo = -(1 << (sig.length - 1)) if sig.is_signed else 0
    type_hi = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
    if not type_lo <= lo <= hi <= type_hi:
        raise DatabaseError(
            f"signal {sig.name}: raw range [{lo}, {hi}] does not fit {sig.length} bits"
        )
    return SignalLayout(
        name=sig.name,
        start=sig.start,
        length=sig.length,
        signed=bool(sig.is_signed),
        scale=float(sig.scale),
        offset=float(sig.offset),
        minimum=float(sig.minimum),
        maximum=float(sig.maximum),
        raw_min=lo,
        raw_max=hi,
        unit=sig.unit or "",
        comment=sig.comment or "",
    )


def _compile_message(msg: Any) -> MessageLayout:
    if msg.is_extended_frame or not 0 <= msg.frame_id <= MAX_STD_ID:
        raise DatabaseError(f"message {msg.name}: only 11-bit standard ids are allowed")
    if msg.is_multiplexed():
        raise DatabaseError(f"message {msg.name}: multiplexing is not supported")
    by_name = {s.name: s for s in msg.signals}
    crc, ctr = by_name.get(CRC_SIGNAL), by_name.get(COUNTER_SIGNAL)
    if crc is None or (crc.start, crc.length, crc.is_signed) != (0, 8, False):
        raise DatabaseError(f"message {msg.name}: {CRC_SIGNAL} must be 0|8@1+ (byte 0)")
    if ctr is None or (ctr.start, ctr.length, ctr.is_signed) != (8, 4, False):
        raise DatabaseError(f"message {msg.name}: {COUNTER_SIGNAL} must be 8|4@1+")
    signals = tuple(
        _compile_signal(s) for s in msg.signals if s.name not in (CRC_SIGNAL, COUNTER_SIGNAL)
    )
    for s in signals:
        if s.start + s.length > 8 * msg.length:
            raise DatabaseError(f"signal {s.name} does not fit {msg.name}'s {msg.length} B")
    cycle = msg.cycle_time
    if not cycle:
        raise DatabaseError(f"message {msg.name} has no GenMsgCycleTime in {DBC_NAME}")
    receivers = sorted({r for s in msg.signals for r in s.receivers})
    return MessageLayout(
        name=msg.name,
        frame_id=msg.frame_id,
        dlc=msg.length,
        data_id=_attr(msg, DATA_ID_ATTRIBUTE),
        cycle_time_ms=int(cycle),
        senders=tuple(msg.senders),
        receivers=tuple(receivers),
        signals=signals,
        comment=msg.comment or "",
        authenticator=_attr(msg, AUTHENTICATOR_ATTRIBUTE, 0),
        secoc_data_id=_attr(msg, SECOC_DATA_ID_ATTRIBUTE, 0),
        secoc_key_id=_attr(msg, SECOC_KEY_ID_ATTRIBUTE, 0),
    )


@dataclass(frozen=True)  # no slots: the cached properties need __dict__
class CanDatabase:
    """The compiled DBC: message layouts by name and by frame id."""

    messages: tuple[MessageLayout, ...]  # sorted by frame id

    def __post_init__(self) -> None:
        ids = [m.frame_id for m in self.messages]
        data_ids = [m.data_id for m in self.messages]
        if len(set(ids)) != len(ids) or len(set(data_ids)) != len(data_ids):
            raise DatabaseError(f"{DBC_NAME}: frame ids and E2E data ids must be unique")
        for m in self.messages:
            if m.authenticator and m.authenticator not in ids:
                raise DatabaseError(
                    f"{m.name}: SecOCAuthenticator 0x{m.authenticator:X} is not a frame of "
                    f"{DBC_NAME}"
                )

    @functools.cached_property
    def by_name(self) -> dict[str, MessageLayout]:
        """Layouts by message name."""
        return {m.name: m for m in self.messages}

    @functools.cached_property
    def by_id(self) -> dict[int, MessageLayout]:
        """Layouts by frame id."""
        return {m.frame_id: m for m in self.messages}

    def message(self, name: str) -> MessageLayout:
        """The layout of message ``name``."""
        try:
            return self.by_name[name]
        except KeyError:
            raise EncodeError(
                f"CAN message {name!r} is not in {DBC_NAME}: allowed {sorted(self.by_name)}"
            ) from None

    def authenticated_by(self, authenticator: str) -> tuple[MessageLayout, ...]:
        """The frames whose MAC the frame ``authenticator`` carries, in frame-id order."""
        fid = self.message(authenticator).frame_id
        return tuple(m for m in self.messages if m.authenticator == fid)

    @functools.cached_property
    def pwm_messages(self) -> tuple[tuple[MessageLayout, tuple[int, ...]], ...]:
        """The PWM_CMD_* layouts with the channel index of each of their signals."""
        out = []
        seen: list[int] = []
        for m in self.messages:
            if m.name.startswith(PWM_PREFIX):
                chans = []
                for s in m.signals:
                    match = _PULSE_RE.match(s.name)
                    if match is None:
                        raise DatabaseError(f"{m.name}.{s.name}: PWM signals are PulseNN")
                    chans.append(int(match.group(1)))
                seen += chans
                out.append((m, tuple(chans)))
        if sorted(seen) != list(range(PWM_CHANNELS)):
            raise DatabaseError(
                f"{DBC_NAME}: PWM frames must carry Pulse00..Pulse{PWM_CHANNELS - 1:02d} once"
            )
        return tuple(out)

    @functools.cached_property
    def pwm_channels(self) -> dict[str, tuple[tuple[str, int], ...]]:
        """Per PWM_CMD_* message: (signal name, channel index) of each of its signals."""
        return {
            layout.name: tuple(zip(layout.signal_names, chans, strict=True))
            for layout, chans in self.pwm_messages
        }


def load_cantools_database() -> Any:
    """The packaged DBC loaded by cantools with ``strict=True``."""
    with as_file(files("protocols").joinpath(DBC_NAME)) as path:
        try:
            return cantools.database.load_file(str(path), strict=True)
        except (OSError, UnsupportedDatabaseFormatError) as err:
            raise DatabaseError(f"cannot load {DBC_NAME}: {err}") from err


def compile_database(db: Any) -> CanDatabase:
    """Compile a cantools database to fast layouts; DatabaseError names what the codec
    cannot represent (big-endian or unbounded signals, missing E2E fields or attributes)."""
    layouts = tuple(sorted((_compile_message(m) for m in db.messages), key=lambda m: m.frame_id))
    return CanDatabase(layouts)


@functools.cache
def load_database() -> CanDatabase:
    """The packaged DBC compiled to fast layouts (loaded once; the result is immutable)."""
    return compile_database(load_cantools_database())


class CanTransmitter:
    """Builds E2E-protected frames; owns one rolling counter per frame id (pure state)."""

    def __init__(self, db: CanDatabase | None = None) -> None:
        self._db = load_database() if db is None else db
        self._by_name = self._db.by_name
        self._counters: dict[int, int] = {}

    @property
    def database(self) -> CanDatabase:
        """The compiled DBC this transmitter uses."""
        return self._db

    def next_counter(self, name: str) -> int:
        """The counter the next frame of ``name`` will carry."""
        return self._counters.get(self._db.message(name).frame_id, 0)

    def frame(self, name: str, raw: Sequence[int] | Mapping[str, int]) -> tuple[int, bytes]:
        """(arbitration id, payload) of the next frame of ``name`` with these raw values."""
        layout = self._by_name.get(name)
        if layout is None:
            layout = self._db.message(name)  # raises with the allowed names
        fid = layout.frame_id
        ctr = self._counters.get(fid, 0)
        if isinstance(raw, list | tuple) or not isinstance(raw, Mapping):
            data = layout.pack(ctr, raw)
        else:
            data = layout.encode(ctr, raw)
        self._counters[fid] = (ctr + 1) % COUNTER_MOD
        return fid, data

    def pwm_frames(self, pulses_us: Sequence[int]) -> list[tuple[int, bytes]]:
        """The PWM_CMD_* frames of one tick from the 18 pulse widths [µs] (channel order)."""
        if len(pulses_us) != PWM_CHANNELS:
            raise EncodeError(
                f"{len(pulses_us)} pulse widths given: exactly {PWM_CHANNELS} are allowed"
            )
        frame = self.frame
        return [
            frame(layout.name, [pulses_us[c] for c in chans])
            for layout, chans in self._db.pwm_messages
        ]


@dataclass(frozen=True, slots=True)
class DecodedCanFrame:
    """A frame that passed every check: raw values by signal name."""

    timestamp_us: int  # [µs]
    name: str
    frame_id: int
    counter: int
    raw: dict[str, int]
    lost_before: int  # frames lost on this id just before this one (counter jump)


@dataclass(slots=True)
class CanRxCounters:
    """Per-id receive counters (and their sum over all ids)."""

    frames_ok: int = 0
    wrong_dlc: int = 0
    crc_error: int = 0
    stale_counter: int = 0  # counter and bytes repeated: dropped
    counter_conflict: int = 0  # counter repeated with other bytes (two senders): dropped
    replayed: int = 0  # counter further ahead than the time since allows (old): dropped
    counter_jumps: int = 0  # counter skipped ahead: accepted, counted
    lost_frames: int = 0  # sum of (delta − 1) over the jumps
    out_of_range: int = 0  # raw value outside the DBC [min, max]

    @property
    def dropped(self) -> int:
        """Frames dropped on this id."""
        return (
            self.wrong_dlc
            + self.crc_error
            + self.stale_counter
            + self.counter_conflict
            + self.replayed
            + self.out_of_range
        )

    def as_dict(self) -> dict[str, int]:
        """Counters by name (for recording)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


_RX_COUNTER_NAMES = tuple(f.name for f in fields(CanRxCounters))  # in field order

CanListener = Callable[[DecodedCanFrame], None]  # called with each accepted frame
# called with (counter kind, message name or "", timestamp [µs]) of each refused frame
CanDropListener = Callable[[str, str, int], None]
US_PER_MS = 1000  # [µs/ms]


def receiving_messages(node: str, db: CanDatabase | None = None) -> tuple[str, ...]:
    """The DBC messages ``node`` receives (its receive list), in frame-id order."""
    database = load_database() if db is None else db
    return tuple(m.name for m in database.messages if node in m.receivers)


def acceptance_filters(
    names: Iterable[str], db: CanDatabase | None = None
) -> tuple[tuple[int, int], ...]:
    """Exact-match acceptance filters ``(id, mask 0x7FF)`` for the messages ``names``, in
    frame-id order: what a node configures in its CAN controller's filter banks."""
    database = load_database() if db is None else db
    ids = sorted({database.message(n).frame_id for n in names})
    return tuple((fid, MAX_STD_ID) for fid in ids)


class CanReceiver:
    """Per-id E2E receiver of one node; pure (no I/O).

    ``accept`` lists the message names this node listens to (its acceptance filter):
    frames of other DBC messages are ignored and counted in ``filtered``; ids not in the
    DBC are counted in ``unknown_id``. With ``accept=None`` every DBC message is accepted.

    Listeners (:meth:`add_listener`, python-can's ``Listener`` idea) are called with each
    frame that passed every check, in order, instead of wrapping :meth:`feed`.
    """

    def __init__(self, accept: Iterable[str] | None = None, db: CanDatabase | None = None) -> None:
        self._db = load_database() if db is None else db
        names = set(self._db.by_name) if accept is None else set(accept)
        for n in names:
            self._db.message(n)  # raises with the allowed names
        self._accept = {self._db.by_name[n].frame_id: self._db.by_name[n] for n in names}
        # per id, the last accepted frame: (counter, arrival [µs], payload)
        self._last: dict[int, tuple[int, int, bytes]] = {}
        self._cycle_us = {fid: m.cycle_time_ms * US_PER_MS for fid, m in self._accept.items()}
        self._c: dict[int, CanRxCounters] = {fid: CanRxCounters() for fid in self._accept}
        self.unknown_id = 0
        self.filtered = 0
        self.last_drop = ""
        self._listeners: tuple[CanListener, ...] = ()
        self._drop_listeners: tuple[CanDropListener, ...] = ()

    def add_listener(self, listener: CanListener) -> None:
        """Call ``listener(decoded)`` with every accepted frame, after the counters are
        updated and before :meth:`feed` returns it; dropped and filtered frames are not
        passed. Listeners are called in the order they were added."""
        self._listeners = (*self._listeners, listener)

    def remove_listener(self, listener: CanListener) -> None:
        """Stop calling ``listener`` (ValueError when it was not added)."""
        listeners = list(self._listeners)
        listeners.remove(listener)
        self._listeners = tuple(listeners)

    def add_drop_listener(self, listener: CanDropListener) -> None:
        """Call ``listener(kind, message name, timestamp_us)`` with every refused frame as
        it is counted: the counter's name (``unknown_id`` and ``filtered`` included; the
        name is "" for an unknown id)."""
        self._drop_listeners = (*self._drop_listeners, listener)

    def _refuse(self, kind: str, name: str, t_us: int, why: str) -> None:
        self.last_drop = why
        for listener in self._drop_listeners:
            listener(kind, name, t_us)

    def counters(self, name: str) -> CanRxCounters:
        """A snapshot of the counters of message ``name``."""
        layout = self._db.message(name)
        if layout.frame_id not in self._c:
            raise EncodeError(f"{name} is not accepted by this receiver")
        return replace(self._c[layout.frame_id])

    def totals(self) -> CanRxCounters:
        """Counters summed over every accepted id (unknown_id / filtered are separate)."""
        return CanRxCounters(
            *(sum(getattr(c, name) for c in self._c.values()) for name in _RX_COUNTER_NAMES)
        )

    def feed(self, frame: CanFrame) -> DecodedCanFrame | None:
        """Check one received frame; the decoded frame, or None when dropped/filtered."""
        return self.feed_raw(frame.arbitration_id, frame.data, frame.timestamp_us)

    def feed_raw(
        self, arbitration_id: int, data: bytes, timestamp_us: int = 0
    ) -> DecodedCanFrame | None:
        """As :meth:`feed`, from the id, the payload and its arrival time [µs]."""
        layout = self._accept.get(arbitration_id)
        if layout is None:
            if arbitration_id in self._db.by_id:
                self.filtered += 1
                name = self._db.by_id[arbitration_id].name
                if self._drop_listeners:
                    self._refuse("filtered", name, timestamp_us, f"{name} not for this node")
            else:
                self.unknown_id += 1
                self._refuse(
                    "unknown_id", "", timestamp_us, f"id 0x{arbitration_id:X} not in {DBC_NAME}"
                )
            return None
        c = self._c[arbitration_id]
        name = layout.name
        if len(data) != layout.dlc:
            c.wrong_dlc += 1
            self._refuse(
                "wrong_dlc", name, timestamp_us, f"{name} DLC {len(data)}: {layout.dlc} expected"
            )
            return None
        # the same payload again: its CRC and ranges passed before
        raw = layout.checked.get(data) if type(data) is bytes else None
        if raw is None:
            crc = layout.e2e_seed
            table = _CRC8_TABLE
            for b in data[1:]:
                crc = table[crc ^ b]
            if crc ^ CRC8_XOR_OUT != data[0]:
                c.crc_error += 1
                self._refuse("crc_error", name, timestamp_us, f"{name} E2E CRC mismatch")
                return None
            word = int.from_bytes(data, "little")
            values_in_order = []
            for i, (start, mask, sign, span, lo, hi) in enumerate(layout.bits):
                v = (word >> start) & mask
                if v & sign:  # sign is 0 for an unsigned signal
                    v -= span
                if not lo <= v <= hi:
                    sig = layout.signals[i]
                    c.out_of_range += 1
                    self._refuse(
                        "out_of_range",
                        name,
                        timestamp_us,
                        f"{name}.{sig.name} raw {v}: allowed [{sig.raw_min}, {sig.raw_max}]",
                    )
                    return None
                values_in_order.append(v)
            raw = tuple(values_in_order)
            if type(data) is bytes:
                layout.remember_checked(data, raw)
        ctr = data[1] & 0x0F
        last = self._last.get(arbitration_id)
        lost = 0
        if last is not None:
            last_ctr, last_us, last_data = last
            delta = (ctr - last_ctr) % COUNTER_MOD
            if delta == 0:
                if bytes(data) == last_data:
                    c.stale_counter += 1
                    self._refuse("stale_counter", name, timestamp_us, f"{name} repeated")
                else:
                    c.counter_conflict += 1
                    self._refuse(
                        "counter_conflict",
                        name,
                        timestamp_us,
                        f"{name} counter {ctr} again with other bytes: a second sender",
                    )
                return None
            cycle = self._cycle_us[arbitration_id]
            # frames the sender can have sent since the last one: half a cycle of jitter,
            # one of slack (a late last frame)
            can_have_sent = (timestamp_us - last_us + cycle // 2) // cycle + 1
            if delta > can_have_sent:
                c.replayed += 1
                self._refuse(
                    "replayed",
                    name,
                    timestamp_us,
                    f"{name} counter {ctr} is {delta} ahead of {last_ctr} after "
                    f"{timestamp_us - last_us} µs: an old frame",
                )
                return None
            if delta > 1:
                lost = delta - 1
                c.counter_jumps += 1
                c.lost_frames += lost
        self._last[arbitration_id] = (ctr, timestamp_us, bytes(data))
        c.frames_ok += 1
        values = dict(zip(layout.signal_names, raw, strict=True))
        decoded = DecodedCanFrame(timestamp_us, name, arbitration_id, ctr, values, lost)
        if self._listeners:  # one test when nobody listens: the hot path stays as it was
            for listener in self._listeners:
                listener(decoded)
        return decoded


def merge_pwm(
    previous: Sequence[int], frame: DecodedCanFrame, db: CanDatabase | None = None
) -> tuple[int, ...]:
    """The 18 pulse widths after applying a decoded PWM_CMD_* frame (a new tuple)."""
    database = load_database() if db is None else db
    if len(previous) != PWM_CHANNELS:
        raise EncodeError(f"{len(previous)} pulse widths given: exactly {PWM_CHANNELS} allowed")
    entry = database.pwm_channels.get(frame.name)
    if entry is None:
        raise EncodeError(f"{frame.name} is not a PWM frame: expected one of PWM_CMD_0..4")
    out = list(previous)
    raw = frame.raw
    for name, ch in entry:
        out[ch] = raw[name]
    return tuple(out)
