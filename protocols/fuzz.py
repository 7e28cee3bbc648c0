"""Seeded mutation streams for fuzzing the decoders (pure; numpy Generator only).

Each builder returns the bytes or frames to feed plus what a correct receiver must report:
the valid frames it must deliver, in order, and the counts the mutations must produce.
Used by the test suite (10⁵ inputs) and ``benchmarks/bench_fuzz.py`` (10⁶).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from protocols.can_codec import (
    COUNTER_MOD,
    CanDatabase,
    CanTransmitter,
    MessageLayout,
    e2e_crc,
    load_database,
)
from protocols.mavlink_codec import (
    MAGIC_V2,
    MavlinkEncoder,
    jetson_encoder,
)
from protocols.mavlink_messages import CommandLong, Heartbeat
from protocols.mavlink_world import (
    PositionFix,
    ReferenceSetpoint,
    position_target_from_reference,
    vision_position_from_fix,
)

# Structural mutations of one MAVLink frame; each yields bytes that differ from the frame.
MAV_MUTATIONS = ("bit_flip", "truncate", "insert", "overwrite", "length", "msgid", "flags", "magic")
# Authentic frames the receiver must still refuse, by the counter they must land in.
MAV_SEMANTIC = ("non_finite", "out_of_range", "unsigned", "replayed", "wrong_target")
CAN_MUTATIONS = ("bit_flip", "dlc", "unknown_id", "out_of_range", "stale")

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
    be refused by value or signing (:data:`MAV_SEMANTIC`). Valid frames are unsigned
    HEARTBEATs plus, every tenth, a freshly signed reference that must decode too.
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
    hb = [enc.encode(Heartbeat(18, 8, 0, k, 4), 0) for k in range(16)]
    t0 = 48 * 20_000
    chunks: list[bytes] = []
    expected: list[bytes] = []
    by_kind: dict[str, int] = {}
    exact = dict.fromkeys(MAV_SEMANTIC, 0)
    min_drops = 0
    last_signed = b""
    for i in range(n_inputs):
        t = t0 + i * 20_000
        if i % 10 == 0:
            valid = enc.encode(position_target_from_reference(_reference(i, t), 1, 1), t)
            last_signed = valid
        else:
            valid = hb[i % 16]
        chunks.append(valid)
        expected.append(valid)
        r = rand[i]
        if semantic_every and i % semantic_every == semantic_every - 1:
            kind = MAV_SEMANTIC[(i // semantic_every) % len(MAV_SEMANTIC)]
            bad = _semantic(enc, kind, i, t, last_signed)
            exact[kind] += 1
        elif kinds[i] == len(MAV_MUTATIONS):
            kind = "garbage"
            bad = bytes(int(x) & 0xFF for x in r[: 1 + int(r[5]) % 6])
        else:
            kind = MAV_MUTATIONS[kinds[i]]
            bad = mutate_mavlink(pool[int(r[5]) % len(pool)], kind, r)
            min_drops += bad[0] == MAGIC_V2
        by_kind[kind] = by_kind.get(kind, 0) + 1
        chunks.append(bad)
    trailer = 300  # > the longest frame a corrupted header can claim (280 B)
    chunks.append(bytes(trailer))
    return MavFuzzStream(b"".join(chunks), tuple(expected), by_kind, exact, min_drops, trailer)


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
    """CAN frames (id, data) with the valid ones marked and the exact counts expected."""

    frames: tuple[tuple[int, bytes], ...]
    valid: tuple[int, ...]  # indices of frames that must decode
    expected: dict[str, int] = field(default_factory=dict)  # exact totals by counter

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


def can_fuzz_stream(n_inputs: int, seed: int, db: CanDatabase | None = None) -> CanFuzzStream:
    """Valid frames of every DBC message, each preceded or followed by one bad input.

    Bad inputs: 1- or 2-bit flips (CRC-8 detects both at these lengths), a wrong DLC,
    an unknown id, a CRC-valid out-of-range raw value, a repeat of the last frame.
    A flipped or mis-sized frame consumes a counter value, so the next valid frame on
    its id shows a jump of one lost frame.
    """
    database = load_database() if db is None else db
    rng = np.random.default_rng(seed)
    layouts = list(database.messages)
    rand = rng.integers(0, 2**31, size=(n_inputs, _R), dtype=np.int64)
    kinds = rng.integers(0, len(CAN_MUTATIONS), size=n_inputs)
    tx = CanTransmitter(database)
    known = set(database.by_id)
    frames: list[tuple[int, bytes]] = []
    valid: list[int] = []
    exp = dict.fromkeys(
        (
            "frames_ok",
            "crc_error",
            "wrong_dlc",
            "stale_counter",
            "counter_jumps",
            "lost_frames",
            "out_of_range",
            "unknown_id",
        ),
        0,
    )
    ranges = [[(s.raw_min, s.raw_max) for s in m.signals] for m in layouts]
    seen: set[int] = set()
    for i in range(n_inputs):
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
            frames.append((fid, bytes(b)))
            if fid in seen:  # the first frame on an id accepts any counter
                exp["counter_jumps"] += 1
                exp["lost_frames"] += 1
        elif kind == "unknown_id":
            fid = int(r[4]) % 0x800
            while fid in known:
                fid = (fid + 1) % 0x800
            frames.append((fid, bytes(int(x) & 0xFF for x in r[: 1 + int(r[5]) % 8])))
            exp["unknown_id"] += 1
        elif kind == "out_of_range":
            bad = _out_of_range_raw(layout, raw)
            if bad is not None:
                ctr = tx.next_counter(layout.name)
                tx.frame(layout.name, raw)  # keep the transmitter's counter in step
                frames.append((layout.frame_id, pack_unchecked(layout, ctr, bad)))
                exp["out_of_range"] += 1
            else:
                kind = "none"
        valid.append(len(frames))
        frames.append(tx.frame(layout.name, raw))
        seen.add(layout.frame_id)
        exp["frames_ok"] += 1
        if kind == "stale":
            frames.append(frames[-1])
            exp["stale_counter"] += 1
    return CanFuzzStream(tuple(frames), tuple(valid), exp)


__all__ = [
    "CAN_MUTATIONS",
    "MAV_MUTATIONS",
    "MAV_SEMANTIC",
    "CanFuzzStream",
    "MavFuzzStream",
    "can_fuzz_stream",
    "mavlink_fuzz_stream",
    "mutate_mavlink",
    "pack_unchecked",
]
