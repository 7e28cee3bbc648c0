"""``tasr-fil replay FILE.mcap [--set key=value ...]``: the firmware fed its recorded inputs.

The scenario is rebuilt from the recording's ``scenario`` metadata (``--set`` changes it:
``--set controller=bsc`` replays a changed firmware, ``--set firmware=c`` the whole STM32
app in C: a recording made with ``fixed`` checks the C firmware). A fresh firmware app
(:func:`hil_bridge.assembly.build_firmware`) runs on a :class:`~hil_bridge.ports.taps.
ReplayHal`; for every recorded
``/stm32/io`` tick, in order, the HAL hands the firmware that tick's time, UART bytes and
CAN frames (and the recorded CAN mailbox answers), the firmware ticks, and its outputs —
UART bytes, CAN frames, the committed PWM — are compared with the recorded ones bit for
bit. Exit 0: every tick identical; exit 1: the first differing tick is printed (index,
time, what differs) with the number of ticks that differ.

A truncated recording (killed writer) is replayed up to its last intact chunk.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from hil_bridge import assembly
from hil_bridge.commands._args import add_overrides
from hil_bridge.commands.inspect_scan import (
    IO_TOPIC,
    TICK_TOPIC,
    RecordingScan,
    malformed,
    scenario_from_metadata,
)
from hil_bridge.errors import RecordingError
from hil_bridge.ports.nvstorage import MemoryNvStorage
from hil_bridge.ports.taps import ReplayHal, TickIo
from protocols.can_codec import load_database

MAVLINK2_STX = 0xFD  # MAVLink 2 start-of-frame byte
MAVLINK2_HEADER = 10  # [B] STX … msgid
MAVLINK2_CRC = 2  # [B]
MAVLINK2_SIGNATURE = 13  # [B] link id, timestamp, signature
MAVLINK_IFLAG_SIGNED = 0x01
MAX_LISTED = 4  # differing PWM channels / frames named in one line
STORAGE_METADATA = "stm32_storage"  # the STM32's persistent storage at boot (lockstep runs)


@dataclass(frozen=True, slots=True)
class TickOutputs:
    """What the firmware wrote through the HAL in one replayed tick."""

    uart: bytes
    can: tuple[tuple[int, bytes], ...]  # (id, data) in send order
    pwm: tuple[int, ...]  # committed this tick; () when the tick did not push


@dataclass(frozen=True, slots=True)
class TickMismatch:
    """The first replayed tick whose outputs differ from the recording."""

    index: int  # tick index in the recording (0 = first)
    t_us: int  # [µs] the firmware tick's time
    recorded_state: str | None  # firmware state from /tick (None if not recorded)
    replayed_state: str
    differences: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class ReplayResult:
    """Outcome of one replay."""

    ticks: int  # ticks replayed
    differing_ticks: int
    first: TickMismatch | None
    truncated: bool  # the recording ended before its data section did
    overrides: tuple[str, ...]

    @property
    def identical(self) -> bool:
        """Every replayed tick's outputs equal the recorded ones."""
        return self.first is None and self.ticks > 0


def mavlink_frames(data: bytes) -> list[tuple[str, bytes]]:
    """Split MAVLink 2 bytes into ``(message name, frame)``; an unparsable tail is one item."""
    out: list[tuple[str, bytes]] = []
    i = 0
    while i < len(data):
        if data[i] != MAVLINK2_STX or i + MAVLINK2_HEADER > len(data):
            out.append(("(unframed bytes)", data[i:]))
            break
        length, incompat = data[i + 1], data[i + 2]
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        size = MAVLINK2_HEADER + length + MAVLINK2_CRC
        if incompat & MAVLINK_IFLAG_SIGNED:
            size += MAVLINK2_SIGNATURE
        cls = mavlink2.mavlink_map.get(msgid)
        name = cls.msgname if cls is not None else f"msgid {msgid}"
        out.append((str(name), data[i : i + size]))
        i += size
    return out


def _can_name(frame_id: int) -> str:
    layout = load_database().by_id.get(frame_id)
    return f"0x{frame_id:03X} {layout.name}" if layout is not None else f"0x{frame_id:03X}"


def _uart_difference(got: bytes, rec: bytes) -> str:
    first = next(
        (n for n, (a, b) in enumerate(zip(got, rec, strict=False)) if a != b),
        min(len(got), len(rec)),
    )
    fa, fb = mavlink_frames(got), mavlink_frames(rec)
    names: list[str] = []
    for n in range(max(len(fa), len(fb))):
        a = fa[n] if n < len(fa) else None
        b = fb[n] if n < len(fb) else None
        if a is not None and b is not None and a[1] == b[1]:
            continue
        na, nb = (f[0] if f is not None else "nothing" for f in (a, b))
        names.append(na if na == nb else f"{na} (recorded {nb})")
    listed = ", ".join(names[:MAX_LISTED]) + (" …" if len(names) > MAX_LISTED else "")
    return (
        f"UART: {len(got)} B replayed vs {len(rec)} B recorded, first differing byte {first}; "
        f"frames differing: {listed}"
    )


def _can_difference(got: Sequence[tuple[int, bytes]], rec: Sequence[tuple[int, bytes]]) -> str:
    parts: list[str] = []
    if len(got) != len(rec):
        parts.append(f"{len(got)} frames replayed vs {len(rec)} recorded")
    differing = [
        n
        for n in range(max(len(got), len(rec)))
        if n >= len(got) or n >= len(rec) or got[n] != rec[n]
    ]
    for n in differing[:MAX_LISTED]:
        a = f"{_can_name(got[n][0])} {got[n][1].hex()}" if n < len(got) else "nothing"
        b = f"{_can_name(rec[n][0])} {rec[n][1].hex()}" if n < len(rec) else "nothing"
        parts.append(f"frame {n}: {a} vs recorded {b}")
    if len(differing) > MAX_LISTED:
        parts.append(f"… {len(differing) - MAX_LISTED} more")
    return "CAN: " + "; ".join(parts)


def _pwm_difference(got: Sequence[int], rec: Sequence[int]) -> str:
    if len(got) != len(rec):
        return f"PWM: {len(got)} channels committed vs {len(rec)} recorded"
    chans = [c for c, (a, b) in enumerate(zip(got, rec, strict=True)) if a != b]
    listed = ", ".join(f"ch {c} {got[c]} vs {rec[c]} µs" for c in chans[:MAX_LISTED])
    more = f", … {len(chans) - MAX_LISTED} more" if len(chans) > MAX_LISTED else ""
    return f"PWM: {len(chans)} channels differ ({listed}{more})"


def tick_differences(out: TickOutputs, io: TickIo) -> list[str]:
    """Every way the replayed outputs differ from the recorded tick (empty: identical)."""
    diffs: list[str] = []
    if out.uart != bytes(io.uart_out):
        diffs.append(_uart_difference(out.uart, bytes(io.uart_out)))
    recorded_can = [(i, d) for i, d, _ in io.can_out]
    if list(out.can) != recorded_can:
        diffs.append(_can_difference(out.can, recorded_can))
    if list(out.pwm) != io.pwm:
        diffs.append(_pwm_difference(out.pwm, io.pwm))
    return diffs


def replay(path: Path, overrides: Sequence[str] = ()) -> ReplayResult:
    """Replay every recorded ``/stm32/io`` tick of ``path`` through a fresh firmware."""
    scan = RecordingScan(path)
    metadata = scan.metadata()
    scn = scenario_from_metadata(metadata).with_overrides(overrides)
    hal = ReplayHal()
    # the STM32 boots from the persistent storage it booted from in the run
    stored = metadata.get(STORAGE_METADATA, {})
    hal.hal.nv = MemoryNvStorage({k: bytes.fromhex(v) for k, v in stored.items()})
    app = assembly.build_firmware(scn, hal.hal)
    ticks = differing = 0
    first: TickMismatch | None = None
    recorded_state: str | None = None
    for topic, t_ns, msg in scan.messages((TICK_TOPIC, IO_TOPIC)):
        try:
            if topic == TICK_TOPIC:
                recorded_state = str(msg["state"])  # written just before the tick's /stm32/io
                continue
            io = TickIo.from_json(msg)
        except (KeyError, TypeError, ValueError, AssertionError) as exc:
            raise malformed(path, topic, t_ns, exc) from exc
        hal.load(io)
        pushes = hal.pwm.pushes
        report = app.tick()
        out = TickOutputs(
            bytes(hal.uart.out),
            tuple(hal.can.out),
            tuple(hal.pwm.committed) if hal.pwm.pushes != pushes else (),
        )
        diffs = tick_differences(out, io)
        if diffs:
            differing += 1
            if first is None:
                first = TickMismatch(
                    ticks, io.t_us, recorded_state, report.state.name, tuple(diffs)
                )
        ticks += 1
        recorded_state = None
    if ticks == 0:
        raise RecordingError(
            f"recording {str(path)!r} has no {IO_TOPIC} ticks to replay (it must come from a "
            "run with output.mcap = true in lockstep or real-time mode, where the firmware "
            "runs behind the HAL taps)"
        )
    truncated = not (scan.finished and scan.data_complete)
    return ReplayResult(ticks, differing, first, truncated, tuple(overrides))


def format_result(res: ReplayResult) -> str:
    """The lines ``tasr-fil replay`` prints."""
    lines: list[str] = []
    if res.truncated:
        lines.append("recording truncated (writer killed?): replayed its complete chunks")
    changed = f" with {', '.join(res.overrides)}" if res.overrides else ""
    if res.first is None:
        lines.append(f"{res.ticks} ticks replayed{changed}, identical")
        return "\n".join(lines)
    m = res.first
    state = (
        f"recorded {m.recorded_state}, replayed {m.replayed_state}"
        if m.recorded_state is not None
        else f"replayed {m.replayed_state}"
    )
    lines.append(
        f"{res.ticks} ticks replayed{changed}: {res.differing_ticks} differ; first at tick "
        f"{m.index} (t = {m.t_us} µs = {m.t_us * 1e-6:.3f} s; {state})"
    )
    lines += [f"  {d}" for d in m.differences]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """FILE and --set overrides."""
    parser.add_argument("file", type=Path, help="a lockstep run's MCAP recording (run.mcap)")
    add_overrides(
        parser, "change one scenario parameter for the replay (repeatable), e.g. controller=bsc"
    )


def run(args: argparse.Namespace) -> int:
    """Replay; 0 when identical, 1 when a tick differs."""
    res = replay(args.file, args.overrides)
    print(format_result(res))
    return 0 if res.identical else 1


__all__ = [
    "ReplayResult",
    "TickMismatch",
    "TickOutputs",
    "format_result",
    "mavlink_frames",
    "replay",
    "tick_differences",
]
