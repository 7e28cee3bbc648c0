"""Seeded mutation streams for fuzzing the decoders (pure; numpy Generator only).

Each builder returns the bytes or frames to feed plus what a correct receiver must report:
the valid frames it must deliver, in order, and the counts the mutations must produce.
Used by the test suite (10⁵ inputs) and ``benchmarks/bench_fuzz.py`` (10⁶).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace

import numpy as np
from pymavlink.dialects.v20.common import x25crc

from protocols.can_codec import (
    COUNTER_MOD,
    CanDatabase,
    CanTransmitter,
    MessageLayout,
    e2e_crc,
    load_database,
)
from protocols.mavlink_codec import (
    DEFAULT_INITIAL_TIMESTAMP,
    MAGIC_V2,
    MavlinkEncoder,
    SigningConfig,
    jetson_encoder,
)
from protocols.mavlink_messages import CommandLong, Heartbeat
from protocols.mavlink_world import (
    PositionFix,
    ReferenceSetpoint,
    position_target_from_reference,
    vision_position_from_fix,
)
from protocols.secoc import PwmAuthenticator
from protocols.signing_time import SigningClock

# Structural mutations of one MAVLink frame; each yields bytes that differ from the frame.
MAV_MUTATIONS = ("bit_flip", "truncate", "insert", "overwrite", "length", "msgid", "flags", "magic")
# Authentic frames the receiver must still refuse, and (``overlap``) a forged unsigned
# prefix whose CRC matches over the next signed frame's first bytes: refused as unsigned
# (the STM32 takes signed frames only), it must not take the genuine frame with it.
MAV_SEMANTIC = (
    "non_finite",
    "out_of_range",
    "unsigned",
    "replayed",
    "wrong_target",
    "future",
    "earlier_session",
    "overlap",
)
# the counter each semantic kind must land in
MAV_SEMANTIC_COUNTER = {k: k for k in MAV_SEMANTIC} | {
    "earlier_session": "replayed",
    "overlap": "unsigned",
}
FUTURE_STEP = 360_000_000  # [10 µs] a frame signed an hour ahead of the stream's end
EARLIER_STEP = 8_640_000_000  # [10 µs] a session a day before this one
CAN_MUTATIONS = (
    "bit_flip",
    "dlc",
    "unknown_id",
    "out_of_range",
    "stale",
    "replay",
    "conflict",
)

_R = 6  # random integers drawn per input


def mutate_mavlink(frame: bytes, kind: str, r: np.ndarray) -> bytes:
    """``frame`` mutated by ``kind`` using the random integers ``r`` (≥ 6, in [0, 2³¹))."""
    b = bytearray(frame)
    n = len(b)
    if kind == "bit_flip":
        for k in range(1 + int(r[0]) % 3):
            bit = int(r[1 + k]) % (8 * n)
            b[bit // 8] ^= 1 << (bit % 8)
        if b == frame:  # two flips of the same bit cancel: flip one more
            b[int(r[4]) % n] ^= 0x10
    elif kind == "truncate":
        del b[1 + int(r[0]) % (n - 1) :]
    elif kind == "insert":
        at = 1 + int(r[0]) % (n - 1)
        ins = bytearray(int(x) & 0xFF for x in r[1 : 2 + int(r[5]) % 4])
        out = b[:at] + ins + b[at:]
        k = 0
        while frame in out:  # the frame survived whole, shifted by the insert: not a mutation
            ins[k % len(ins)] = (ins[k % len(ins)] + 1) & 0xFF
            out = b[:at] + ins + b[at:]
            k += 1
        b = out
    elif kind == "overwrite":
        at = 1 + int(r[0]) % (n - 1)
        b[at] = (b[at] + 1 + int(r[1]) % 255) & 0xFF
    elif kind == "length":
        b[1] = (b[1] + 1 + int(r[0]) % 255) & 0xFF
    elif kind == "msgid":
        b[7] = (b[7] + 1 + int(r[0]) % 255) & 0xFF
        b[8] = int(r[1]) & 0xFF
    elif kind == "flags":
        b[2] = (b[2] & 0x01) | (2 << int(r[0]) % 7)
    elif kind == "magic":
        b[0] = 0xFE if r[0] % 2 else (MAGIC_V2 + 1 + int(r[1]) % 255) & 0xFF
    else:
        raise ValueError(f"mutation {kind!r} is not allowed: one of {MAV_MUTATIONS}")
    return bytes(b)


@dataclass(frozen=True, slots=True)
class MavFuzzStream:
    """A MAVLink byte stream of valid frames interleaved with bad inputs."""

    data: bytes
    expected: tuple[bytes, ...]  # frames the receiver must deliver, in order
    by_kind: dict[str, int]  # bad inputs fed, by mutation or semantic kind
    exact: dict[str, int]  # counters that must equal these values
    min_frame_drops: int  # structural drops at least (mutations keeping the 0xFD magic)
    trailer: int  # zero bytes appended so that no frame is left waiting
    # (byte offset, send time [µs]) of each valid frame: a chunk is fed at the time of the
    # newest valid frame it reaches into (:meth:`time_at`; the future check needs one)
    marks: tuple[tuple[int, int], ...] = ()

    def time_at(self, end: int) -> int:
        """[µs] the send time of the newest valid frame starting before byte ``end``."""
        k = bisect.bisect_right(self.marks, (end, -1)) - 1
        return self.marks[k][1] if k >= 0 else 0

    @property
    def inputs(self) -> int:
        """Bad inputs in the stream."""
        return sum(self.by_kind.values())


def _reference(k: int, t_us: int) -> ReferenceSetpoint:
    s = math.sin(0.01 * k)
    return ReferenceSetpoint(
        t_us, 2 * s, -1.5 + s, -0.1 * s, 0.4, 0.1, -0.1, 0.01, 0.02, 0.0, 0.2 * k % 900.0, 0.2
    )


def mavlink_fuzz_stream(n_inputs: int, seed: int, semantic_every: int = 20) -> MavFuzzStream:
    """Valid frames of the Jetson → STM32 link, each followed by one bad input.

    Most bad inputs are structural mutations (:data:`MAV_MUTATIONS`) of frames from a
    pool, or random garbage; every ``semantic_every``-th is an authentic frame that must
    be refused by value or signing (:data:`MAV_SEMANTIC`: signed an hour ahead, or in a
    session a day earlier, among them), or a forged 12-byte unsigned prefix that swallows
    the next signed frame's first bytes. Valid frames are unsigned HEARTBEATs plus, every
    tenth, a reference, all freshly signed. The receiver's clock is a
    :class:`~protocols.signing_time.SigningClock` of the default start, each chunk fed at
    :meth:`MavFuzzStream.time_at` its end.
    """
    rng = np.random.default_rng(seed)
    rand = rng.integers(0, 2**31, size=(n_inputs, _R), dtype=np.int64)
    kinds = rng.integers(0, len(MAV_MUTATIONS) + 1, size=n_inputs)
    enc = jetson_encoder()
    pool: list[bytes] = []
    for k in range(48):
        t = k * 20_000
        rec = (
            Heartbeat(18, 8, 0, k, 4),
            position_target_from_reference(_reference(k, t), 1, 1),
            vision_position_from_fix(PositionFix(t, 0.5 * k, -0.25 * k, -3.0)),
            CommandLong.arm_disarm(bool(k % 2), 1, 1),
        )[k % 4]
        pool.append(enc.encode(rec, t))
    t0 = 48 * 20_000
    chunks: list[bytes] = []
    expected: list[bytes] = []
    by_kind: dict[str, int] = {}
    exact = dict.fromkeys(MAV_SEMANTIC_COUNTER.values(), 0)
    min_drops = 0
    last_signed = b""
    end_us = t0 + n_inputs * 20_000
    future = jetson_encoder(SigningConfig(initial_timestamp=DEFAULT_INITIAL_TIMESTAMP))
    earlier = jetson_encoder(
        SigningConfig(initial_timestamp=DEFAULT_INITIAL_TIMESTAMP - EARLIER_STEP)
    )
    ahead = end_us + FUTURE_STEP * 10  # [µs] the future encoder's time
    upcoming = b""  # the next valid frame, signed early for an overlap attack on it
    marks: list[tuple[int, int]] = []
    offset = 0  # [B] where the next chunk starts in the stream
    for i in range(n_inputs):
        t = t0 + i * 20_000
        if upcoming:
            valid, upcoming = upcoming, b""
            last_signed = valid
        elif i % 10 == 0:
            valid = enc.encode(position_target_from_reference(_reference(i, t), 1, 1), t)
            last_signed = valid
        else:
            valid = enc.encode(Heartbeat(18, 8, 0, i % 16, 4), t)
        marks.append((offset, t))
        chunks.append(valid)
        offset += len(valid)
        expected.append(valid)
        r = rand[i]
        if semantic_every and i % semantic_every == semantic_every - 1:
            kind = MAV_SEMANTIC[(i // semantic_every) % len(MAV_SEMANTIC)]
            if kind == "overlap" and (i + 1) % 10 == 0 and i + 1 < n_inputs:
                tn = t + 20_000
                upcoming = enc.encode(
                    position_target_from_reference(_reference(i + 1, tn), 1, 1), tn
                )
                bad = forge_prefix(upcoming, seq=i & 0xFF)
            elif kind == "future":
                bad = future.encode(position_target_from_reference(_reference(i, t), 1, 1), ahead)
            elif kind == "earlier_session":
                bad = earlier.encode(position_target_from_reference(_reference(i, t), 1, 1), t)
            elif kind == "overlap":
                kind = "replayed"  # no signed frame next: an old one instead
                bad = last_signed
            else:
                bad = _semantic(enc, kind, i, t, last_signed)
            exact[MAV_SEMANTIC_COUNTER[kind]] += 1
        elif kinds[i] == len(MAV_MUTATIONS):
            kind = "garbage"
            bad = bytes(int(x) & 0xFF for x in r[: 1 + int(r[5]) % 6])
        else:
            kind = MAV_MUTATIONS[kinds[i]]
            bad = mutate_mavlink(pool[int(r[5]) % len(pool)], kind, r)
            min_drops += bad[0] == MAGIC_V2
        by_kind[kind] = by_kind.get(kind, 0) + 1
        chunks.append(bad)
        offset += len(bad)
    trailer = 300  # > the longest frame a corrupted header can claim (280 B)
    chunks.append(bytes(trailer))
    return MavFuzzStream(
        b"".join(chunks), tuple(expected), by_kind, exact, min_drops, trailer, tuple(marks)
    )


FORGED_PAYLOAD = 9  # [B] the forged HEARTBEAT's payload: 2 bytes of its own, 7 borrowed


def forge_prefix(genuine: bytes, *, seq: int = 0, sysid: int = 1, compid: int = 191) -> bytes:
    """12 bytes that, sent just before ``genuine``, make with its first 9 bytes an unsigned
    HEARTBEAT whose CRC matches: a MAVLink 2 header claiming a 9-byte payload, and the two
    payload bytes that solve the CRC (CRC-16/MCRF4XX is affine over GF(2) in its input,
    so 16 free bits solve it exactly). A receiver that skips a frame's whole span after
    accepting it loses ``genuine``."""
    hdr = bytes((MAGIC_V2, FORGED_PAYLOAD, 0, 0, seq & 0xFF, sysid, compid, 0, 0, 0))
    borrowed = genuine[: FORGED_PAYLOAD - 2]
    target = genuine[FORGED_PAYLOAD - 2] | (genuine[FORGED_PAYLOAD - 1] << 8)
    extra = bytes((int(Heartbeat.MAV_CLASS.crc_extra),))

    def crc_of(v: int) -> int:
        return int(x25crc(hdr[1:] + v.to_bytes(2, "little") + borrowed + extra).crc)

    base = crc_of(0)
    # columns of the linear part: bit k of the free bytes → its effect on the CRC
    rows = [(crc_of(1 << k) ^ base, 1 << k) for k in range(16)]
    want = target ^ base
    basis: dict[int, tuple[int, int]] = {}  # leading bit → (CRC effect, free bits)
    for row_effect, row_bits in rows:
        eff, bits = row_effect, row_bits
        for lead in sorted(basis, reverse=True):
            if eff >> lead & 1:
                eff ^= basis[lead][0]
                bits ^= basis[lead][1]
        if eff:
            basis[eff.bit_length() - 1] = (eff, bits)
    solution = 0
    for lead in sorted(basis, reverse=True):
        if want >> lead & 1:
            want ^= basis[lead][0]
            solution ^= basis[lead][1]
    if want:
        raise ValueError("the CRC cannot be matched with two free bytes")  # cannot happen
    return hdr + solution.to_bytes(2, "little")


def _semantic(enc: MavlinkEncoder, kind: str, i: int, t: int, last_signed: bytes) -> bytes:
    ref = _reference(i, t)
    if kind == "non_finite":
        msg = position_target_from_reference(ref, 1, 1)
        rec = replace(msg, vx=math.nan if i % 2 else math.inf)
        return enc.encode(rec, t, validate=False)
    if kind == "out_of_range":
        msg = position_target_from_reference(ref, 1, 1)
        rec = replace(msg, x=5000.0)
        return enc.encode(rec, t, validate=False)
    if kind == "unsigned":
        return enc.encode(position_target_from_reference(ref, 1, 1), t, sign=False)
    if kind == "replayed":
        return last_signed
    if kind == "wrong_target":
        return enc.encode(position_target_from_reference(ref, 7, 1), t)
    raise ValueError(f"semantic kind {kind!r} is not allowed: one of {MAV_SEMANTIC}")


# --- CAN ----------------------------------------------------------------------------------


def pack_unchecked(layout: MessageLayout, counter: int, raw: list[int]) -> bytes:
    """Payload with a valid CRC but no range check: raw values may exceed the DBC range."""
    word = (counter % COUNTER_MOD) << 8
    for sig, v in zip(layout.signals, raw, strict=True):
        word |= (v & sig.mask) << sig.start
    body = word.to_bytes(layout.dlc, "little")[1:]
    return bytes((e2e_crc(layout.data_id, body),)) + body


@dataclass(frozen=True, slots=True)
class CanFuzzStream:
    """CAN frames (id, data) with their arrival times, the valid ones marked, and the exact
    counts expected."""

    frames: tuple[tuple[int, bytes], ...]
    valid: tuple[int, ...]  # indices of frames that must decode
    expected: dict[str, int] = field(default_factory=dict)  # exact totals by counter
    times_us: tuple[int, ...] = ()  # [µs] arrival time of each frame

    @property
    def inputs(self) -> int:
        """Bad inputs in the stream."""
        return len(self.frames) - len(self.valid)


def _out_of_range_raw(layout: MessageLayout, raw: list[int]) -> list[int] | None:
    for j, s in enumerate(layout.signals):
        lo_type = -(1 << (s.length - 1)) if s.signed else 0
        hi_type = (1 << (s.length - 1)) - 1 if s.signed else (1 << s.length) - 1
        if s.raw_max < hi_type:
            return [*raw[:j], s.raw_max + 1, *raw[j + 1 :]]
        if s.raw_min > lo_type:
            return [*raw[:j], s.raw_min - 1, *raw[j + 1 :]]
    return None


CAN_STEP_US = 100_000  # [µs] between two valid frames: every DBC cycle fits in one step
HISTORY = 16  # valid frames kept per id for replays


def can_fuzz_stream(n_inputs: int, seed: int, db: CanDatabase | None = None) -> CanFuzzStream:
    """Valid frames of every DBC message, each preceded or followed by one bad input.

    Bad inputs: 1- or 2-bit flips (CRC-8 detects both at these lengths), a wrong DLC,
    an unknown id, a CRC-valid out-of-range raw value carrying the id's NEXT counter (the
    valid frame after it, with that counter, must still be taken), a repeat of the last
    frame, a replay of an older frame of the id (counter 2 to 15 behind), and a second
    sender's frame with the last frame's counter and other values. A flipped or mis-sized
    frame consumes a counter value, so the next valid frame on its id shows a jump of one
    lost frame. Valid frames are ``CAN_STEP_US`` apart; the bad input after a valid frame
    arrives 1 µs after it.
    """
    database = load_database() if db is None else db
    rng = np.random.default_rng(seed)
    layouts = list(database.messages)
    rand = rng.integers(0, 2**31, size=(n_inputs, _R), dtype=np.int64)
    kinds = rng.integers(0, len(CAN_MUTATIONS), size=n_inputs)
    tx = CanTransmitter(database)
    known = set(database.by_id)
    frames: list[tuple[int, bytes]] = []
    times: list[int] = []
    valid: list[int] = []
    exp = dict.fromkeys(
        (
            "frames_ok",
            "crc_error",
            "wrong_dlc",
            "stale_counter",
            "counter_conflict",
            "replayed",
            "counter_jumps",
            "lost_frames",
            "out_of_range",
            "unknown_id",
        ),
        0,
    )
    ranges = [[(s.raw_min, s.raw_max) for s in m.signals] for m in layouts]
    seen: set[int] = set()
    history: dict[int, list[bytes]] = {}  # per id, its valid frames' payloads, newest last

    def add(fid: int, data: bytes, t_us: int) -> None:
        frames.append((fid, data))
        times.append(t_us)

    for i in range(n_inputs):
        t = i * CAN_STEP_US
        r = rand[i]
        li = int(r[0]) % len(layouts)
        layout = layouts[li]
        raw = [lo + int(x) % (hi - lo + 1) for (lo, hi), x in zip(ranges[li], r[1:], strict=False)]
        raw += [lo for lo, _ in ranges[li][len(raw) :]]
        kind = CAN_MUTATIONS[kinds[i]]
        if kind in ("bit_flip", "dlc"):
            fid, data = tx.frame(layout.name, raw)  # consumes a counter value
            b = bytearray(data)
            if kind == "bit_flip":
                for k in range(1 + int(r[4]) % 2):
                    bit = (int(r[5]) >> (8 * k)) % (8 * len(b))
                    b[bit // 8] ^= 1 << (bit % 8)
                if b == data:
                    b[0] ^= 0x01
                exp["crc_error"] += 1
            else:
                b = b[:-1] if r[4] % 2 and len(b) > 1 else b + bytes((int(r[5]) & 0xFF,))
                exp["wrong_dlc"] += 1
            add(fid, bytes(b), t)
            if fid in seen:  # the first frame on an id accepts any counter
                exp["counter_jumps"] += 1
                exp["lost_frames"] += 1
        elif kind == "unknown_id":
            fid = int(r[4]) % 0x800
            while fid in known:
                fid = (fid + 1) % 0x800
            add(fid, bytes(int(x) & 0xFF for x in r[: 1 + int(r[5]) % 8]), t)
            exp["unknown_id"] += 1
        elif kind == "out_of_range":
            bad = _out_of_range_raw(layout, raw)
            if bad is not None:  # the next counter, not consumed: the valid frame reuses it
                add(layout.frame_id, pack_unchecked(layout, tx.next_counter(layout.name), bad), t)
                exp["out_of_range"] += 1
            else:
                kind = "none"
        valid.append(len(frames))
        fid, data = tx.frame(layout.name, raw)
        add(fid, data, t)
        seen.add(fid)
        past = history.setdefault(fid, [])
        exp["frames_ok"] += 1
        after = t + 1  # [µs] the bad input after a valid frame
        if kind == "stale":
            add(fid, data, after)
            exp["stale_counter"] += 1
        elif kind == "replay" and past:
            old = past[-1 - int(r[4]) % len(past)]
            behind = ((data[1] & 0x0F) - (old[1] & 0x0F)) % COUNTER_MOD
            if 1 <= behind <= COUNTER_MOD - 2:  # 2..15 ahead of the last: never that soon
                add(fid, old, after)
                exp["replayed"] += 1
        elif kind == "conflict":
            span = zip(ranges[li], r[2:], strict=False)
            other = [lo + int(x) % (hi - lo + 1) for (lo, hi), x in span]
            other += [hi for _, hi in ranges[li][len(other) :]]
            spoof = layout.pack(data[1] & 0x0F, other) if layout.signals else b""
            if spoof and spoof != data:
                add(fid, spoof, after)
                exp["counter_conflict"] += 1
        past.append(data)
        del past[:-HISTORY]
    return CanFuzzStream(tuple(frames), tuple(valid), exp, tuple(times))


__all__ = [
    "CAN_MUTATIONS",
    "MAV_MUTATIONS",
    "MAV_SEMANTIC",
    "PWM_ATTACKS",
    "CanFuzzStream",
    "MavFuzzStream",
    "PwmFuzzStream",
    "can_fuzz_stream",
    "forge_prefix",
    "mavlink_fuzz_stream",
    "mutate_mavlink",
    "pack_unchecked",
    "pwm_fuzz_stream",
]


# --- authenticated PWM commands ------------------------------------------------------------

PWM_ATTACKS = ("spoof_early", "spoof_late", "replay_frame", "replay_set", "forge_auth", "garbage")


@dataclass(frozen=True, slots=True)
class PwmFuzzStream:
    """The actuator node's frames: each tick's genuine commands and PWM_AUTH, and attacks."""

    frames: tuple[tuple[int, int, bytes], ...]  # (arrival [µs], id, payload)
    genuine: tuple[tuple[tuple[int, bytes], ...], ...]  # each tick's commands (id, payload)
    by_kind: dict[str, int]  # attack frames fed, by kind
    start: int  # [10 µs] the session's start (the verifier's clock)

    @property
    def inputs(self) -> int:
        """Attack frames in the stream."""
        return sum(self.by_kind.values())


def pwm_fuzz_stream(n_ticks: int, seed: int, attacks_per_tick: int = 2) -> PwmFuzzStream:
    """``n_ticks`` of the STM32's authenticated commands (PWM_CMD_0..4, TAU_ACHIEVED,
    PWM_AUTH) with ``attacks_per_tick`` attack frames each, at random places among them:
    a spoofed command with the next counter before the genuine one, or with its counter
    after it; an old command frame or a whole old set replayed; a PWM_AUTH with a forged
    MAC; garbage on a command id. Commands 1 ms apart, ticks 20 ms."""
    rng = np.random.default_rng(seed)
    db = load_database()
    start = DEFAULT_INITIAL_TIMESTAMP
    stm32 = PwmAuthenticator(SigningClock(start), db=db)
    tx = CanTransmitter(db)
    names = [m.name for m in db.authenticated_by("PWM_AUTH")]
    layouts = [db.message(n) for n in names]
    auth = db.message("PWM_AUTH")
    rand = rng.integers(0, 2**31, size=(n_ticks, attacks_per_tick, _R), dtype=np.int64)
    kinds = rng.integers(0, len(PWM_ATTACKS), size=(n_ticks, attacks_per_tick))
    frames: list[tuple[int, int, bytes]] = []
    genuine: list[tuple[tuple[int, bytes], ...]] = []
    by_kind: dict[str, int] = {}
    history: list[list[tuple[int, bytes]]] = []
    for k in range(n_ticks):
        t = 1_000_000 + k * 20_000
        cmds = [tx.frame(m.name, _random_raw(m, rng.integers(0, 2**31, size=4))) for m in layouts]
        raw_auth = stm32.auth_raw(cmds, t)
        genuine_auth = tx.frame("PWM_AUTH", raw_auth)
        tick = [(t + 100 * j, fid, data) for j, (fid, data) in enumerate(cmds)]
        tick.append((t + 100 * len(cmds), *genuine_auth))
        for a in range(attacks_per_tick):
            r = rand[k, a]
            kind = PWM_ATTACKS[kinds[k, a]]
            j = int(r[0]) % len(layouts)
            layout = layouts[j]
            fid, data = cmds[j]
            at = t + 100 * j + (-50 if kind == "spoof_early" else 50)
            if kind in ("spoof_early", "spoof_late"):
                bad = layout.pack(data[1] & 0x0F, _random_raw(layout, r[1:]))
                if bad == data:
                    continue
                tick.append((at, fid, bad))
            elif kind == "replay_frame" and history:
                old = history[-1 - int(r[1]) % len(history)]
                tick.append((at, *old[j]))
            elif kind == "replay_set" and history:
                old = history[-1 - int(r[1]) % len(history)]
                tick += [(t + 900 + 10 * i, fid2, d2) for i, (fid2, d2) in enumerate(old)]
            elif kind == "forge_auth":
                forged = auth.pack(
                    int(r[1]) & 0x0F, [raw_auth["Freshness"], int(r[2]) & 0xFFFFFFFF]
                )
                tick.append((t + 100 * len(cmds) - 50, auth.frame_id, forged))
            elif kind == "garbage":
                tick.append((at, fid, bytes(int(x) & 0xFF for x in r[: len(data)])))
            else:
                continue
            by_kind[kind] = by_kind.get(kind, 0) + 1
        tick.sort(key=lambda f: f[0])
        frames += tick
        genuine.append(tuple(cmds))
        history.append([*cmds, genuine_auth])
        del history[:-16]
    return PwmFuzzStream(tuple(frames), tuple(genuine), by_kind, start)


def _random_raw(layout: MessageLayout, r: np.ndarray) -> list[int]:
    """Raw values in each signal's DBC range from the random integers ``r``."""
    raw = [
        s.raw_min + int(x) % (s.raw_max - s.raw_min + 1)
        for s, x in zip(layout.signals, r, strict=False)
    ]
    return raw + [s.raw_min for s in layout.signals[len(raw) :]]
