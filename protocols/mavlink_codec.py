"""MAVLink 2 codec of the Jetson ↔ STM32 UART: signed encoder and a counting receiver.

No I/O: :class:`MavlinkEncoder` turns typed records (:mod:`protocols.mavlink_messages`)
into frame bytes with :func:`pack_frame`, from pymavlink's struct layouts but without its
per-frame objects (byte for byte pymavlink's own frames, checked for every message of the
dialect in ``tests/protocols/test_mavlink_pack.py``);
:class:`MavlinkReceiver` takes byte chunks (``feed(bytes) -> list[Received]``) and returns
the frames that passed every check, dropping and counting the others by kind.

Why an own framer in front of pymavlink: pymavlink's parser consumes the whole span a
corrupted header claims, so a valid frame inside a truncated one is lost; and its signing
check (2.4.50) stores a frame's timestamp before verifying the signature, so one forged
frame with a far-future timestamp locks the genuine sender out. This receiver finds frame
starts itself (resyncing one byte after a failed candidate), checks the CRC with the
message's CRC_EXTRA, verifies the signature FIRST and only then updates the per-stream
timestamp, and decodes the verified payload with the message's pymavlink layout (struct
format, field order, array lengths) into pymavlink's message object.

Signing (MAVLink 2): signature = first 6 bytes of SHA-256(key ‖ frame[0 : end of
timestamp]), i.e. over the secret key, the whole frame from the 0xFD magic through the
CRC, the link id byte and the 6-byte little-endian timestamp. Timestamps are real time,
10 µs since 2015-01-01T00:00:00Z, from the node's :class:`~protocols.signing_time.
SigningClock` (persisted, so never reused), and must strictly increase per (link id,
system id, component id). The receiver refuses a signed frame stamped before its own boot
(an earlier session, or before a reset), more than ``future_window`` ahead of its clock, or
not newer than its stream's last; a new stream may start at most 60 s behind.

No frame hides another: a dropped frame is rescanned from its second byte (a verified one
from its signature block), and after an accepted frame the receiver goes on at the first
place inside it where a signed frame may start (for a verified frame, inside its signature
block only), so a forged unsigned header whose CRC matches over the genuine frame's first
bytes cannot swallow that frame: both are delivered and the overlap is counted.
"""

from __future__ import annotations

import binascii
import hashlib
import operator
import struct
from collections import namedtuple
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from protocols.errors import EncodeError, ProtocolError
from protocols.mavlink_messages import (
    DEFAULT_LIMITS,
    Attitude,
    CommandAck,
    CommandLong,
    DebugVect,
    FieldLimits,
    FieldProblem,
    Heartbeat,
    LocalPositionNed,
    MavMessage,
    PositionTargetLocalNed,
    ServoOutputRaw,
    SysStatus,
    VisionPositionEstimate,
)
from protocols.signing_time import TIMESTAMP_MAX, SigningClock

MAGIC_V2 = 0xFD  # MAVLink 2 start-of-frame
HEADER_LEN = 10  # [B] magic, len, incompat, compat, seq, sysid, compid, msgid (3 B)
CRC_LEN = 2  # [B]
SIGNATURE_LEN = 13  # [B] link id (1) + timestamp (6) + signature (6)
MAX_FRAME_LEN = HEADER_LEN + 255 + CRC_LEN + SIGNATURE_LEN  # [B] 280
IFLAG_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED  # the only incompat flag MAVLink 2 defines
KEY_LEN = 32  # [B] signing secret key

# 2024-01-01T00:00:00Z in signing units (10 µs since 2015-01-01): 3287 days. A fixed start
# keeps runs bit-identical; timestamps then advance with simulated time.
DEFAULT_INITIAL_TIMESTAMP = 3287 * 86_400 * 100_000  # [10 µs]
NEW_STREAM_WINDOW = 6_000_000  # [10 µs] a new stream may start ≤ 60 s behind (as pymavlink)
# [10 µs] how far ahead of the STM32's clock a signed frame may be: the nodes' clocks agree
# to well within it, and a frame accepted this far ahead holds the genuine stream off for
# no longer than this, under the reference's 200 ms failsafe limit
STM32_FUTURE_WINDOW = 10_000  # 100 ms
# [10 µs] the Jetson's window: after a reset of its clock it runs on from its storage (up
# to a minute behind) and must accept, and adopt, the STM32's newer timestamps
JETSON_FUTURE_WINDOW = NEW_STREAM_WINDOW
# A published development key: deterministic runs and tests. Replace it on real hardware.
DEFAULT_SIGNING_KEY = hashlib.sha256(b"tasr-fil development link key").digest()

STM32_SYSTEM_ID = 1  # the vehicle
STM32_COMPONENT_ID = mavlink2.MAV_COMP_ID_AUTOPILOT1  # 1
JETSON_SYSTEM_ID = 1  # same vehicle
JETSON_COMPONENT_ID = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191


class Direction(StrEnum):
    """Direction of the UART link."""

    JETSON_TO_STM32 = "jetson_to_stm32"
    STM32_TO_JETSON = "stm32_to_jetson"


LINK_MESSAGES: dict[Direction, tuple[type[MavMessage], ...]] = {
    Direction.JETSON_TO_STM32: (
        Heartbeat,
        PositionTargetLocalNed,
        VisionPositionEstimate,
        CommandLong,
    ),
    Direction.STM32_TO_JETSON: (
        Heartbeat,
        Attitude,
        LocalPositionNed,
        ServoOutputRaw,
        SysStatus,
        DebugVect,
        CommandAck,
    ),
}

# Signed by default: every message that changes the receiver's state. The STM32 judges the
# Jetson's liveness by its HEARTBEAT too, so every Jetson → STM32 message is signed (a
# heartbeat replayed from another session must not fake a live Jetson). The STM32 signs its
# 1 Hz HEARTBEAT: a Jetson that restarted with its clock reset adopts its timestamp (the
# signing rules' catch-up) within a second. Telemetry changes nothing: unsigned, 13 B less.
DEFAULT_SIGNED: dict[Direction, frozenset[str]] = {
    Direction.JETSON_TO_STM32: frozenset(
        {"SET_POSITION_TARGET_LOCAL_NED", "VISION_POSITION_ESTIMATE", "COMMAND_LONG", "HEARTBEAT"}
    ),
    Direction.STM32_TO_JETSON: frozenset({"COMMAND_ACK", "HEARTBEAT"}),
}


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes) or len(key) != KEY_LEN:
        raise ProtocolError(
            f"signing key of {len(key) if isinstance(key, bytes) else type(key).__name__} "
            f"is not allowed: exactly {KEY_LEN} bytes"
        )


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """MAVLink 2 signing parameters of one endpoint."""

    key: bytes = DEFAULT_SIGNING_KEY  # 32-byte secret shared by both ends
    link_id: int = 0  # this sender's link id (0..255)
    # [10 µs since 2015-01-01] the node's real-time clock at t = 0 (the session's start)
    initial_timestamp: int = DEFAULT_INITIAL_TIMESTAMP

    def __post_init__(self) -> None:
        _check_key(self.key)
        if not 0 <= self.link_id <= 0xFF:
            raise ProtocolError(f"signing link_id {self.link_id} is not allowed: 0..255")
        if not 0 <= self.initial_timestamp <= TIMESTAMP_MAX:
            raise ProtocolError(
                f"signing initial_timestamp {self.initial_timestamp} is not allowed: "
                f"0..{TIMESTAMP_MAX} (48 bits)"
            )


DEFAULT_SIGNING = SigningConfig()  # development key, link 0, fixed initial timestamp


def frame_signature(key: bytes, signed_span: bytes) -> bytes:
    """The 6-byte signature of ``signed_span`` = frame from magic through the timestamp."""
    return hashlib.sha256(key + signed_span).digest()[:6]


# CRC-16/MCRF4XX (X.25: reflected poly 0x1021, init 0xFFFF) is the bit reverse of
# CRC-16/CCITT (binascii.crc_hqx, poly 0x1021 MSB first) over the bit-reversed bytes, with
# the bit-reversed initial value (0xFFFF again): the C routine does the work.
_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))  # each byte's bits reversed


def crc16_mcrf4xx(data: bytes | bytearray, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of ``data`` from state ``crc`` (MAVLink's X.25 checksum)."""
    rev = _REV8
    r = binascii.crc_hqx(data.translate(rev), (rev[crc & 0xFF] << 8) | rev[crc >> 8])
    return (rev[r & 0xFF] << 8) | rev[r >> 8]


_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id
_CRC = struct.Struct("<H")
_LINK_TS = struct.Struct("<BQ")  # link id, then the 48-bit timestamp in the low 6 bytes


@dataclass(frozen=True, slots=True)
class WireLayout:
    """How pymavlink packs one message class: the struct of its payload and, per wire
    field (size order), where its struct items come from."""

    msg_id: int
    crc_extra: bytes  # CRC_EXTRA as the byte the checksum runs over last
    payload: struct.Struct
    # per wire field: (attribute, items): items 0 a scalar, n > 0 an array of n items, -1
    # a char array (pymavlink packs its raw bytes, ``_<name>_raw``)
    fields: tuple[tuple[str, int], ...]
    # every struct item at once, for a message with no array (None: walk ``fields``)
    scalars: Callable[[object], tuple[object, ...]] | None = None

    @classmethod
    def of(cls, mav_class: type[mavlink2.MAVLink_message]) -> WireLayout:
        """The layout of ``mav_class`` (cached)."""
        layout = _LAYOUTS.get(mav_class)
        if layout is None:
            types = dict(zip(mav_class.fieldnames, mav_class.fieldtypes, strict=True))
            fields = []
            for name, n in zip(mav_class.ordered_fieldnames, mav_class.array_lengths, strict=True):
                if n and types[name] == "char":
                    fields.append((f"_{name}_raw", -1))
                else:
                    fields.append((name, n))
            names = [name for name, n in fields if n <= 0]
            scalars = None
            if len(names) == len(fields):  # no array: one attrgetter gets every item
                get = operator.attrgetter(*names)
                scalars = get if len(names) > 1 else (lambda m, g=get: (g(m),))
            layout = cls(
                int(mav_class.id),
                bytes((int(mav_class.crc_extra),)),
                mav_class.unpacker,
                tuple(fields),
                scalars,
            )
            _LAYOUTS[mav_class] = layout
        return layout

    def payload_of(self, msg: mavlink2.MAVLink_message) -> bytes:
        """The full (untrimmed) payload of ``msg``, as its ``pack`` builds it."""
        if self.scalars is not None:
            return self.payload.pack(*self.scalars(msg))
        values: list[object] = []
        for name, n in self.fields:
            v = getattr(msg, name)
            if n > 0:
                for i in range(n):
                    values.append(v[i])
            else:
                values.append(v)
        return self.payload.pack(*values)


_LAYOUTS: dict[type[mavlink2.MAVLink_message], WireLayout] = {}


def pack_frame(
    msg: mavlink2.MAVLink_message,
    seq: int,
    system_id: int,
    component_id: int,
    signature: tuple[bytes, int, int] | None = None,
) -> bytes:
    """The MAVLink 2 frame of ``msg``, byte for byte what pymavlink's ``MAVLink.send``
    writes: payload trailing zeros trimmed (at least one byte kept), X.25 checksum with
    CRC_EXTRA, and with ``signature`` = (key, link id, timestamp [10 µs]) the signature
    block. No pymavlink objects are built on the way."""
    layout = WireLayout.of(type(msg))
    full = layout.payload_of(msg)
    payload = full.rstrip(b"\x00") or full[:1]
    msg_id = layout.msg_id
    header = _HEADER.pack(
        MAGIC_V2,
        len(payload),
        IFLAG_SIGNED if signature is not None else 0,
        0,
        seq,
        system_id,
        component_id,
        msg_id & 0xFFFF,
        msg_id >> 16,
    )
    body = header + payload
    frame = body + _CRC.pack(crc16_mcrf4xx(body[1:] + layout.crc_extra))
    if signature is None:
        return frame
    key, link_id, timestamp = signature
    frame += _LINK_TS.pack(link_id, timestamp)[:7]
    return frame + hashlib.sha256(key + frame).digest()[:6]


class MavlinkEncoder:
    """Encodes records into MAVLink 2 frames of one (system, component) sender.

    Owns the sequence number; the signing timestamp comes from the node's ``clock``
    (:class:`~protocols.signing_time.SigningClock`, by default a fresh one whose RTC reads
    ``signing.initial_timestamp`` at t = 0): ``max(previous + 1, clock at t_us)`` for the
    simulated time given to :meth:`encode`.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        signing: SigningConfig | None = None,
        signed_messages: Iterable[str] = (),
        limits: FieldLimits = DEFAULT_LIMITS,
        *,
        clock: SigningClock | None = None,
        saturate: bool = False,
    ) -> None:
        for name, value in (("system_id", system_id), ("component_id", component_id)):
            if not 0 <= value <= 0xFF:
                raise ProtocolError(f"MAVLink {name} {value} is not allowed: 0..255")
        self._signed = frozenset(signed_messages)
        if self._signed and signing is None:
            raise ProtocolError(
                f"signed messages {sorted(self._signed)} need a SigningConfig: none given"
            )
        self._signing = signing
        self._limits = limits
        # saturate: a float field beyond its limit is sent at the limit (NaN as 0) and
        # counted per message, instead of raising (a firmware's telemetry never crashes it)
        self._saturate = saturate
        self.saturated: dict[str, int] = {}
        self._system_id, self._component_id = system_id, component_id
        self._seq = 0  # of the next frame
        self._clock: SigningClock | None = None
        if signing is not None:
            self._clock = SigningClock(signing.initial_timestamp) if clock is None else clock

    @property
    def seq(self) -> int:
        """Sequence number the next frame will carry."""
        return self._seq

    @property
    def clock(self) -> SigningClock | None:
        """The signing clock (None without signing)."""
        return self._clock

    @property
    def signing_timestamp(self) -> int:
        """Lowest signing timestamp the next signed frame may carry [10 µs]."""
        return 0 if self._clock is None else self._clock.last + 1

    def is_signed(self, record: MavMessage) -> bool:
        """Whether this encoder signs ``record``'s message type by default."""
        return record.msg_name() in self._signed

    def encode(
        self, record: MavMessage, t_us: int, *, validate: bool = True, sign: bool | None = None
    ) -> bytes:
        """One MAVLink 2 frame carrying ``record`` sent at simulated time ``t_us``.

        ``validate`` applies the receiver's field checks first (EncodeError names the field);
        pass False only to inject bad values. ``sign`` overrides the signing policy.
        """
        if t_us < 0:
            raise EncodeError(f"t_us = {t_us} is not allowed: time must be ≥ 0 µs")
        mav_msg = record.to_mavlink()
        record.check_representable(mav_msg)
        if validate:
            problem = record.check(self._limits)
            if problem is not None and self._saturate:
                record = self._saturated(record, problem)
                mav_msg = record.to_mavlink()
            elif problem is not None:
                raise EncodeError(str(problem))
        do_sign = self.is_signed(record) if sign is None else sign
        signature: tuple[bytes, int, int] | None = None
        if do_sign:
            if self._clock is None or self._signing is None:
                raise EncodeError(f"{record.msg_name()} must be signed: no SigningConfig given")
            try:
                timestamp = self._clock.next(t_us)
            except ProtocolError as err:
                raise EncodeError(str(err)) from err
            signature = (self._signing.key, self._signing.link_id, timestamp)
        frame = pack_frame(mav_msg, self._seq, self._system_id, self._component_id, signature)
        self._seq = (self._seq + 1) % 256
        return frame

    def _saturated(self, record: MavMessage, problem: FieldProblem) -> MavMessage:
        """``record`` with every float field beyond its limit set to the limit (NaN to 0),
        counted once in :attr:`saturated`; a problem that is not a float's raises."""
        name = record.msg_name()
        for _ in range(len(fields(record))):  # type: ignore[arg-type]
            v = problem.value
            if problem.limit is None or not isinstance(v, float):
                raise EncodeError(str(problem))
            value = problem.limit if v > 0 else (-problem.limit if v < 0 else 0.0)  # NaN: 0
            try:
                record = replace(record, **{problem.field: value})  # type: ignore[type-var]
            except TypeError as err:
                raise EncodeError(str(problem)) from err
            next_problem = record.check(self._limits)
            if next_problem is None:
                self.saturated[name] = self.saturated.get(name, 0) + 1
                return record
            problem = next_problem
        raise EncodeError(str(problem))


@dataclass(frozen=True, slots=True)
class Received:
    """A frame that passed every check, decoded."""

    message: MavMessage  # typed record (NED, MAVLink units)
    system_id: int
    component_id: int
    seq: int
    signed: bool  # True when the signature was verified
    link_id: int | None  # signing link id (signed frames only)
    signing_timestamp: int | None  # [10 µs] (signed frames only)
    frame: bytes  # the raw frame


MavlinkListener = Callable[[Received], None]  # called with each accepted frame
# called with (counter kind, message name or "") of each counted drop
MavlinkDropListener = Callable[[str, str], None]


@dataclass(slots=True)
class MavlinkRxCounters:
    """What the receiver saw; every dropped frame is counted under exactly one kind.

    A corrupted frame that contains 0xFD bytes is still counted once: failed candidates
    starting inside the span a failed candidate claimed are not counted again.
    """

    frames_ok: int = 0  # delivered
    bytes_skipped: int = 0  # bytes discarded while hunting for frame starts
    crc_error: int = 0  # checksum (with CRC_EXTRA) mismatch
    unknown_id: int = 0  # message id not expected on this link direction
    bad_length: int = 0  # payload length 0 or longer than the message's
    bad_flags: int = 0  # incompat flags other than SIGNED
    unsigned: int = 0  # unsigned frame of a message that must be signed
    bad_signature: int = 0  # signature does not verify with the key
    replayed: int = 0  # signed before this boot, not newer than its stream's last, or too old
    future: int = 0  # signing timestamp too far ahead of the receiver's clock
    # an authentic frame started inside the frame accepted before it (a forged header whose
    # CRC matched over the genuine frame's first bytes): both delivered, this counted
    overlap: int = 0
    non_finite: int = 0  # NaN/Inf in a checked float field
    out_of_range: int = 0  # checked field outside its limits or enum
    wrong_target: int = 0  # addressed to another system/component
    seq_lost: int = 0  # sequence numbers never received as authentic frames

    @property
    def dropped(self) -> int:
        """Frames dropped, all kinds (seq_lost, bytes_skipped and overlap excluded)."""
        return (
            self.crc_error
            + self.unknown_id
            + self.bad_length
            + self.bad_flags
            + self.unsigned
            + self.bad_signature
            + self.replayed
            + self.future
            + self.non_finite
            + self.out_of_range
            + self.wrong_target
        )

    def as_dict(self) -> dict[str, int]:
        """Counters by name (for recording)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _crc16(data: bytes) -> int:
    """CRC-16/MCRF4XX (X.25) of MAVLink (pymavlink's ``x25crc(data).crc``)."""
    return crc16_mcrf4xx(data)


@dataclass(frozen=True, slots=True)
class _Spec:
    """What the receiver needs of one accepted message type (constants of its class)."""

    record: type[MavMessage]
    crc_extra: int
    max_len: int  # [B] full payload length (the struct size; MAVLink 2 trims trailing 0s)
    mav_class: type[mavlink2.MAVLink_message]
    extra_byte: bytes = field(init=False)  # CRC_EXTRA as the byte the CRC runs over
    # (index in the unpacked wire tuple, element count) of each constructor argument
    args: tuple[tuple[int, int], ...] = field(init=False)

    # the fields as attributes (what ``record.from_mavlink`` reads) without pymavlink's
    # message object, for a message with no char field (None: decode() builds the object)
    attrs: Any = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "extra_byte", bytes((self.crc_extra,)))
        # pymavlink's layout: the wire carries fields sorted by size (``orders`` maps an
        # argument to its wire field), arrays take ``lengths`` consecutive struct items
        lengths = self.mav_class.lengths
        args = []
        for order in self.mav_class.orders:
            args.append((sum(lengths[:order]), lengths[order]))
        object.__setattr__(self, "args", tuple(args))
        cls = self.mav_class
        plain = "char" not in cls.fieldtypes
        attrs = namedtuple(f"{cls.msgname}_fields", cls.fieldnames) if plain else None
        object.__setattr__(self, "attrs", attrs)

    def decode_fields(self, payload: bytes) -> object:
        """The decoded fields of a checked payload as attributes named as pymavlink's
        message object's, with the same values (:meth:`decode`'s object for a message with
        a char field)."""
        if self.attrs is None:
            return self.decode(payload)
        if len(payload) < self.max_len:
            payload += bytes(self.max_len - len(payload))
        t = self.mav_class.unpacker.unpack(payload)
        values: list[object] = []
        for tip, n in self.args:
            values.append(list(t[tip : tip + n]) if n > 1 else t[tip])
        return self.attrs._make(values)

    def decode(self, payload: bytes) -> mavlink2.MAVLink_message:
        """The pymavlink message of a checked payload, as pymavlink's ``decode`` builds it
        (zero-extended to the full length, arrays as lists, strings without trailing 0s);
        the framing, CRC and signature are checked before, so not again here."""
        if len(payload) < self.max_len:
            payload += bytes(self.max_len - len(payload))
        t = self.mav_class.unpacker.unpack(payload)
        values: list[object] = []
        for tip, n in self.args:
            v = t[tip]
            if isinstance(v, bytes):
                v = v.rstrip(b"\x00")
            elif n > 1:
                v = list(t[tip : tip + n])
            values.append(v)
        return self.mav_class(*values)


class MavlinkReceiver:
    """Streaming MAVLink 2 receiver of one link direction; pure (no I/O, no clock of its own).

    ``accepted`` are the record types expected on the link; frames of any other id are
    dropped as ``unknown_id``. With a ``key``, signed frames are verified (and messages in
    ``require_signed`` must be signed); without one, signatures are not checked and
    ``require_signed`` must be empty. Addressed messages must target (``system_id``,
    ``component_id``); a target component of 0 (all components) is accepted.
    MAVLink 1 frames (0xFE) are not part of the link and are skipped as bytes.

    Signing time: ``clock`` is the receiving node's :class:`~protocols.signing_time.
    SigningClock` (shared with its encoder: a verified newer timestamp is adopted). A signed
    frame stamped before the node's boot (``clock.boot_timestamp``, else
    ``initial_timestamp``) is refused as replayed; when :meth:`feed` is given the time, one
    stamped more than ``future_window`` ahead of the node's clock is refused as ``future``.

    Listeners (:meth:`add_listener`, python-can's ``Listener`` idea) are called with each
    frame that passed every check, in order, instead of wrapping :meth:`feed`; drop
    listeners (:meth:`add_drop_listener`) with the kind of each counted drop.
    """

    def __init__(
        self,
        accepted: Iterable[type[MavMessage]],
        system_id: int,
        component_id: int,
        *,
        key: bytes | None = DEFAULT_SIGNING_KEY,
        require_signed: Iterable[str] = (),
        initial_timestamp: int = DEFAULT_INITIAL_TIMESTAMP,
        limits: FieldLimits = DEFAULT_LIMITS,
        clock: SigningClock | None = None,
        future_window: int | None = None,
    ) -> None:
        self._specs: dict[int, _Spec] = {}
        for rec in accepted:
            cls = rec.MAV_CLASS
            self._specs[int(cls.id)] = _Spec(rec, int(cls.crc_extra), int(cls.unpacker.size), cls)
        self._require = frozenset(require_signed)
        unknown = self._require - {s.record.msg_name() for s in self._specs.values()}
        if unknown:
            raise ProtocolError(
                f"require_signed names {sorted(unknown)} not accepted on this link: allowed "
                f"{sorted(s.record.msg_name() for s in self._specs.values())}"
            )
        if key is not None:
            _check_key(key)
        elif self._require:
            raise ProtocolError("require_signed needs a signing key: none given")
        if future_window is not None and future_window < 0:
            raise ProtocolError(f"future_window {future_window} is not allowed: ≥ 0 (10 µs)")
        self._key = key
        self._system_id = system_id
        self._component_id = component_id
        self._limits = limits
        self._clock = clock
        self._future_window = future_window
        # [10 µs] signed before this is signed before this node booted
        self._boot = clock.boot_timestamp if clock is not None else initial_timestamp
        self._now = self._boot  # [10 µs] newest verified timestamp (or the boot's)
        self._clock_now: int | None = None  # [10 µs] the node's clock during a feed
        self._stream_ts: dict[tuple[int, int, int], int] = {}
        self._last_seq: dict[tuple[int, int], int] = {}
        self._buf = bytearray()
        self._bad_until = 0  # buffer index before which failed candidates are not recounted
        self._inside_until = 0  # buffer index before which a frame was already accepted
        self._overlap_counted = False  # the accepted frame's overlap is counted (once)
        self._c = MavlinkRxCounters()
        self._verified = False  # set by _accept: the candidate's signature verified
        self.last_drop = ""  # why the most recent frame was dropped (diagnostics)
        self._listeners: tuple[MavlinkListener, ...] = ()
        self._drop_listeners: tuple[MavlinkDropListener, ...] = ()

    def add_listener(self, listener: MavlinkListener) -> None:
        """Call ``listener(received)`` with every frame that passed every check.

        Called at the end of :meth:`feed`, once the chunk is consumed, with the frames it
        returns, in order (a listener that raises leaves the receiver consistent);
        dropped frames are not passed. Listeners are called in the order they were added.
        """
        self._listeners = (*self._listeners, listener)

    def remove_listener(self, listener: MavlinkListener) -> None:
        """Stop calling ``listener`` (ValueError when it was not added)."""
        listeners = list(self._listeners)
        listeners.remove(listener)
        self._listeners = tuple(listeners)

    def add_drop_listener(self, listener: MavlinkDropListener) -> None:
        """Call ``listener(kind, message name)`` with every drop as it is counted (kind is
        the counter's name; the name is "" when the header did not say). A listener must
        not feed this receiver."""
        self._drop_listeners = (*self._drop_listeners, listener)

    @property
    def counters(self) -> MavlinkRxCounters:
        """A snapshot of the counters."""
        return replace(self._c)

    @property
    def pending_bytes(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def _count(self, kind: str, name: str, why: str) -> None:
        setattr(self._c, kind, getattr(self._c, kind) + 1)
        self.last_drop = why
        for listener in self._drop_listeners:
            listener(kind, name)

    def _fail(self, start: int, span: int, kind: str, why: str, name: str = "") -> None:
        """Count a failed candidate once per corrupted region."""
        if start >= self._bad_until:
            self._count(kind, name, why)
        self._bad_until = max(self._bad_until, start + span)

    def _drop(self, kind: str, why: str, name: str) -> None:
        self._count(kind, name, why)

    def _may_be_signed(self, buf: bytearray, j: int, n: int) -> bool:
        """Whether the bytes at ``j`` (a 0xFD) may start a signed frame of this link, from
        as much of the header as has arrived."""
        if j + 2 < n and buf[j + 2] != IFLAG_SIGNED:
            return False
        if j + 9 < n:
            spec = self._specs.get(buf[j + 7] | (buf[j + 8] << 8) | (buf[j + 9] << 16))
            return spec is not None and 0 < buf[j + 1] <= spec.max_len
        return True

    def _rescan_from(self, buf: bytearray, start: int, end: int, n: int) -> int:
        """Where to go on after a frame accepted over [.., end): the first place in
        [start, end) where a signed frame may start (a frame that borrowed the next frame's
        first bytes, or a forged unsigned frame over a genuine one), else ``end``."""
        j = buf.find(MAGIC_V2, start, end)
        while j >= 0:
            if self._may_be_signed(buf, j, n):
                return j
            j = buf.find(MAGIC_V2, j + 1, end)
        return end

    def _skipped(self, start: int, end: int) -> None:
        """Count the bytes [start, end) as skipped, but not those of a frame accepted."""
        self._c.bytes_skipped += max(0, end - max(start, self._inside_until))

    def feed(self, data: bytes, t_us: int | None = None) -> list[Received]:
        """Take the next chunk of bytes (received by ``t_us``, when given: the future check
        then applies); return the frames completed by it that passed."""
        clock = self._clock
        self._clock_now = clock.now(t_us) if clock is not None and t_us is not None else None
        buf = self._buf
        buf += data
        out: list[Received] = []
        pos = 0
        n = len(buf)
        while True:
            i = buf.find(MAGIC_V2, pos)
            if i < 0:
                self._skipped(pos, n)
                pos = n
                break
            self._skipped(pos, i)
            pos = i
            if n - pos < HEADER_LEN:
                break
            mlen = buf[pos + 1]
            iflags = buf[pos + 2]
            signed = bool(iflags & IFLAG_SIGNED)
            total = HEADER_LEN + mlen + CRC_LEN + (SIGNATURE_LEN if signed else 0)
            if iflags & ~IFLAG_SIGNED:
                self._fail(pos, total, "bad_flags", f"incompat flags 0x{iflags:02x}")
                self._skipped(pos, pos + 1)
                pos += 1
                continue
            msgid = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
            spec = self._specs.get(msgid)
            if spec is None:
                self._fail(pos, total, "unknown_id", f"message id {msgid} not on this link")
                self._skipped(pos, pos + 1)
                pos += 1
                continue
            name = spec.record.msg_name()
            if mlen == 0 or mlen > spec.max_len:
                self._fail(
                    pos, total, "bad_length", f"{name} payload {mlen} B: allowed 1..{spec.max_len}",
                    name,
                )  # fmt: skip
                self._skipped(pos, pos + 1)
                pos += 1
                continue
            inside = pos < self._inside_until  # starts inside a frame already accepted
            if inside and not (signed and self._key is not None):
                self._skipped(pos, pos + 1)  # only a signed frame may overlap an accepted one
                pos += 1
                continue
            if n - pos < total:
                break  # wait for the rest
            end_crc = pos + HEADER_LEN + mlen
            crc = _crc16(bytes(buf[pos + 1 : end_crc]) + spec.extra_byte)
            if crc != buf[end_crc] | (buf[end_crc + 1] << 8):
                self._fail(pos, total, "crc_error", f"{name} CRC mismatch", name)
                self._skipped(pos, pos + 1)
                pos += 1
                continue
            frame = bytes(buf[pos : pos + total])
            got = self._accept(frame, spec, signed)
            sig_start = end_crc + CRC_LEN
            if got is None:
                # A dropped frame hides nothing: resync one byte on (a verified frame's bytes
                # up to its signature are its own: rescan from its signature block). Failed
                # candidates inside are not counted again.
                self._bad_until = max(self._bad_until, pos + total)
                skip = sig_start - pos if self._verified else 1
                self._skipped(pos, pos + skip)
                pos += skip
                continue
            if inside and not self._overlap_counted:
                # an authentic frame started inside the one accepted before it: that one was
                # forged over it (its CRC matched), or borrowed its first bytes
                self._overlap_counted = True
                self._count("overlap", name, f"{name} started inside the frame before it")
            end = pos + total
            # Go on where a signed frame may start inside this one (a forged unsigned
            # header with a matching CRC cannot swallow the genuine frame behind it; a
            # verified frame's own bytes end at its signature block): rare, and nothing
            # unsigned is taken from inside it.
            start = sig_start if self._verified else pos + 1
            nxt = self._rescan_from(buf, start, end, n) if self._key is not None else end
            if nxt < end:
                self._inside_until = end
                self._overlap_counted = False
            self._bad_until = end  # a valid frame ends any corrupted region
            pos = nxt
            out.append(got)
        del buf[:pos]
        self._bad_until = max(0, self._bad_until - pos)
        self._inside_until = max(0, self._inside_until - pos)
        if self._listeners:  # one test when nobody listens: the hot path stays as it was
            for got in out:
                for listener in self._listeners:
                    listener(got)
        return out

    def _accept(self, frame: bytes, spec: _Spec, signed: bool) -> Received | None:
        """Checks after the CRC: signing, sequence, decoding, targets, field values."""
        name = spec.record.msg_name()
        sysid, compid, seq = frame[5], frame[6], frame[4]
        link_id: int | None = None
        stamp: int | None = None
        verified = False
        self._verified = False
        if signed and self._key is not None:
            link_id = frame[-13]
            stamp = int.from_bytes(frame[-12:-6], "little")
            # Signature first: a forged frame must not touch the stream's timestamp.
            if frame_signature(self._key, frame[:-6]) != frame[-6:]:
                self._drop("bad_signature", f"{name} signature does not verify", name)
                return None
            self._verified = True
            if stamp < self._boot:
                self._drop("replayed", f"{name} signed at {stamp}, before this boot", name)
                return None
            now = self._clock_now
            window = self._future_window
            if now is not None and window is not None and stamp > now + window:
                self._drop("future", f"{name} signed at {stamp}, ahead of {now}", name)
                return None
            key = (link_id, sysid, compid)
            last = self._stream_ts.get(key)
            current = self._now if now is None else max(self._now, now)
            if (last is not None and stamp <= last) or (
                last is None and stamp + NEW_STREAM_WINDOW < current
            ):
                self._drop("replayed", f"{name} signing timestamp {stamp} not newer", name)
                return None
            self._stream_ts[key] = stamp
            self._now = max(self._now, stamp)
            if self._clock is not None:
                self._clock.observe(stamp)
            verified = True
        elif not signed and name in self._require:
            self._drop("unsigned", f"{name} must be signed", name)
            return None
        # Authentic from here: its sequence number counts as received.
        skey = (sysid, compid)
        prev = self._last_seq.get(skey)
        if prev is not None:
            self._c.seq_lost += (seq - prev - 1) & 0xFF
        self._last_seq[skey] = seq
        try:
            decoded: Any = spec.decode_fields(frame[HEADER_LEN : HEADER_LEN + frame[1]])
        except (struct.error, TypeError, ValueError):
            self._drop("out_of_range", f"{name} payload did not decode", name)  # cannot happen
            return None
        try:
            record = spec.record.from_mavlink(decoded)
        except (EncodeError, ValueError, TypeError) as err:
            self._drop("out_of_range", f"{name}: {err}", name)
            return None
        problem = record.check(self._limits)
        if problem is not None:
            self._drop(problem.kind, str(problem), name)
            return None
        targets = record.targets()
        if targets is not None and (
            targets[0] != self._system_id or targets[1] not in (self._component_id, 0)
        ):
            self._drop(
                "wrong_target",
                f"{name} for {targets[0]}/{targets[1]}: this is "
                f"{self._system_id}/{self._component_id}",
                name,
            )
            return None
        self._c.frames_ok += 1
        return Received(record, sysid, compid, seq, verified, link_id, stamp, frame)


# --- The project's two endpoints ---------------------------------------------------------


def jetson_encoder(
    signing: SigningConfig | None = DEFAULT_SIGNING,
    signed_messages: Iterable[str] | None = None,
    limits: FieldLimits = DEFAULT_LIMITS,
    *,
    clock: SigningClock | None = None,
) -> MavlinkEncoder:
    """Encoder of the Jetson (system 1, component 191), signing the default set."""
    signed = (
        DEFAULT_SIGNED[Direction.JETSON_TO_STM32] if signed_messages is None else signed_messages
    )
    return MavlinkEncoder(
        JETSON_SYSTEM_ID, JETSON_COMPONENT_ID, signing, signed, limits, clock=clock
    )


def stm32_encoder(
    signing: SigningConfig | None = DEFAULT_SIGNING,
    signed_messages: Iterable[str] | None = None,
    limits: FieldLimits = DEFAULT_LIMITS,
    *,
    clock: SigningClock | None = None,
    saturate: bool = False,
) -> MavlinkEncoder:
    """Encoder of the STM32 (system 1, component 1), signing the default set (``saturate``:
    see :class:`MavlinkEncoder`)."""
    signed = (
        DEFAULT_SIGNED[Direction.STM32_TO_JETSON] if signed_messages is None else signed_messages
    )
    return MavlinkEncoder(
        STM32_SYSTEM_ID, STM32_COMPONENT_ID, signing, signed, limits, clock=clock, saturate=saturate
    )


def stm32_receiver(
    key: bytes | None = DEFAULT_SIGNING_KEY,
    require_signed: Iterable[str] | None = None,
    initial_timestamp: int = DEFAULT_INITIAL_TIMESTAMP,
    limits: FieldLimits = DEFAULT_LIMITS,
    *,
    clock: SigningClock | None = None,
    future_window: int | None = STM32_FUTURE_WINDOW,
) -> MavlinkReceiver:
    """The STM32's receiver of the Jetson → STM32 direction (``clock``: the STM32's)."""
    d = Direction.JETSON_TO_STM32
    req = (
        (DEFAULT_SIGNED[d] if key is not None else ()) if require_signed is None else require_signed
    )
    return MavlinkReceiver(
        LINK_MESSAGES[d],
        STM32_SYSTEM_ID,
        STM32_COMPONENT_ID,
        key=key,
        require_signed=req,
        initial_timestamp=initial_timestamp,
        limits=limits,
        clock=clock,
        future_window=future_window,
    )


def jetson_receiver(
    key: bytes | None = DEFAULT_SIGNING_KEY,
    require_signed: Iterable[str] | None = None,
    initial_timestamp: int = DEFAULT_INITIAL_TIMESTAMP,
    limits: FieldLimits = DEFAULT_LIMITS,
    *,
    clock: SigningClock | None = None,
    future_window: int | None = JETSON_FUTURE_WINDOW,
) -> MavlinkReceiver:
    """The Jetson's receiver of the STM32 → Jetson direction (``clock``: the Jetson's)."""
    d = Direction.STM32_TO_JETSON
    req = (
        (DEFAULT_SIGNED[d] if key is not None else ()) if require_signed is None else require_signed
    )
    return MavlinkReceiver(
        LINK_MESSAGES[d],
        JETSON_SYSTEM_ID,
        JETSON_COMPONENT_ID,
        key=key,
        require_signed=req,
        initial_timestamp=initial_timestamp,
        limits=limits,
        clock=clock,
        future_window=future_window,
    )
