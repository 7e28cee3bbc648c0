"""The C firmware app against firmware_py/stm32/app.py, tick for tick, on hostile inputs.

Both apps boot on their own copy of one scripted HAL and are fed the same ticks: the
UART bytes and CAN frames a lockstep spiral recorded at the STM32's HAL, mutated with a
seeded generator into what the links and the fault catalogue can deliver — bit errors,
garbage with frame starts in it, frames split across ticks, replayed and forged signed
frames, unsigned ones of signed messages, NaN and out-of-range values, arm, disarm and
mode commands at any time; CAN frames lost, repeated, corrupted with and without a valid
E2E CRC, of other ids and lengths, stamped ahead; ticks missed, a clock that stretches a
tick, full transmit buffers and mailboxes, a damaged storage record. Every TickReport
(state, ages, measurement, reference, the law's outputs, pulses, detections) and every
UART byte, CAN frame and PWM pulse written must be equal, and so must every counter at
the end.
"""

from __future__ import annotations

import ctypes
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.errors import ParameterError
from firmware_py.stm32 import app as app_spec
from firmware_py.stm32 import c_app
from firmware_py.stm32.app import FirmwareApp, TickReport
from firmware_py.stm32.hal import CanPort, Clock, Hal, PwmOutput, SerialPort
from hil_bridge import assembly, config
from hil_bridge.commands.inspect_scan import IO_TOPIC, RecordingScan
from hil_bridge.config import Config
from hil_bridge.modes import lockstep
from hil_bridge.ports.nvstorage import MemoryNvStorage
from hil_bridge.ports.taps import CapturePwm, TickIo
from protocols.can_codec import e2e_crc, load_database
from protocols.frames import CanFrame
from protocols.mavlink_codec import SigningConfig, jetson_encoder
from protocols.mavlink_messages import CommandLong, PositionTargetLocalNed, VisionPositionEstimate
from protocols.signing_time import SigningClock, encode_stored

RNG_SEED = 7741  # [-]
RECORD_S = 12  # [s] the recorded spiral the mutations start from


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[TickIo]]:
    """The STM32's HAL traffic of short lockstep spirals (ideal and full actuators, BSC)."""
    runs = {
        "ideal": [],
        "full": ["actuators=full"],
        "bsc": ["controller=bsc"],
        "unsigned": ["link.signing=false"],
    }
    out: dict[str, list[TickIo]] = {}
    for name, sets in runs.items():
        d = tmp_path_factory.mktemp(f"rec-{name}")
        cfg = config.load("spiral").with_overrides(
            [f"duration_s={RECORD_S}", "output.figures=false", *sets]
        )
        lockstep.run(cfg, None, d)
        scan = RecordingScan(d / "run.mcap")
        out[name] = [TickIo.from_json(m) for _, _, m in scan.messages((IO_TOPIC,))]
    return out


# --- the scripted HAL ---------------------------------------------------------------------


@dataclasses.dataclass
class Script:
    """What the HAL does in one tick, the same for both apps."""

    t_us: int
    stretch_us: int  # later clock reads in the tick are this much later (an overrun)
    uart_in: bytes
    uart_room: int | None  # bytes the transmit buffer takes (None: all)
    can_in: list[CanFrame]
    can_accept: list[bool]  # the mailboxes' answers, in send order (then True)
    detect: tuple[str, str] | None = None  # a detection reported before the tick


class ScriptClock(Clock):
    """The first read of a tick gives its time, later ones add the tick's stretch."""

    def __init__(self) -> None:
        self.t_us = 0
        self.stretch_us = 0
        self.first = True

    def micros(self) -> int:
        """[µs] the time read."""
        if self.first:
            self.first = False
            return self.t_us
        return self.t_us + self.stretch_us


class ScriptSerial(SerialPort):
    """The tick's bytes in read chunks; a transmit buffer with limited room."""

    def __init__(self) -> None:
        self.pending = b""
        self.room: int | None = None
        self.out = bytearray()

    def write(self, data: bytes) -> int:
        """Accept what fits; keep it."""
        n = len(data) if self.room is None else min(self.room, len(data))
        self.out += data
        return n

    def read(self, max_bytes: int = 4096) -> bytes:
        """Up to ``max_bytes`` of the tick's bytes."""
        data, self.pending = self.pending[:max_bytes], self.pending[max_bytes:]
        return data


class ScriptCan(CanPort):
    """The tick's frames; mailboxes that answer as scripted."""

    def __init__(self) -> None:
        self.pending: list[CanFrame] = []
        self.accept: list[bool] = []
        self.out: list[tuple[int, bytes]] = []
        self.filters: list[tuple[tuple[int, int], ...]] = []

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Keep the frame; the scripted answer."""
        self.out.append((arbitration_id, bytes(data)))
        return self.accept.pop(0) if self.accept else True

    def recv(self) -> CanFrame | None:
        """The next frame of the tick."""
        return self.pending.pop(0) if self.pending else None

    def set_filters(self, filters: object) -> None:
        """Keep the filters the firmware configured."""
        self.filters.append(tuple(filters))  # type: ignore[arg-type]


class ScriptHal:
    """One app's HAL: the script's tick loaded, the outputs collected."""

    def __init__(self, storage: dict[str, bytes]) -> None:
        self.clock = ScriptClock()
        self.uart = ScriptSerial()
        self.can = ScriptCan()
        self.pwm = CapturePwm()
        self.nv = MemoryNvStorage(storage)
        self.hal = Hal(self.clock, self.uart, self.can, self.pwm, self.nv)

    def load(self, s: Script) -> None:
        """The tick's inputs; the outputs emptied."""
        self.clock.t_us, self.clock.stretch_us, self.clock.first = s.t_us, s.stretch_us, True
        self.uart.pending, self.uart.room, self.uart.out = s.uart_in, s.uart_room, bytearray()
        self.can.pending, self.can.accept, self.can.out = list(s.can_in), list(s.can_accept), []


# --- the mutations --------------------------------------------------------------------------


def _crc_extra(msgid: int) -> int:
    return int(mavlink2.mavlink_map[msgid].crc_extra)


def _reframe(frame: bytes, *, unsign: bool = False) -> bytes:
    """A frame with its CRC recomputed (``unsign``: its signature and flag taken off)."""
    f = bytearray(frame)
    if unsign and f[2] & 1:
        f[2] &= ~1
        del f[-13:]
    n = 10 + f[1]
    msgid = f[7] | f[8] << 8 | f[9] << 16
    crc = mavlink2.x25crc(bytes(f[1:n]) + bytes((_crc_extra(msgid),))).crc
    f[n], f[n + 1] = crc & 0xFF, crc >> 8
    return bytes(f)


def frames_by_tick(ticks: list[TickIo]) -> list[list[bytes]]:
    """The recorded byte stream cut into its frames, each given to the tick its last byte
    arrived in (the UART delivers a frame over two ticks now and then)."""
    stream = bytearray()
    ends: list[int] = []  # stream length at the end of each tick
    for io in ticks:
        stream += io.uart_in
        ends.append(len(stream))
    out: list[list[bytes]] = [[] for _ in ticks]
    i, k = 0, 0
    while i + 10 <= len(stream):
        if stream[i] != 0xFD:
            i += 1  # not the link's (the recording holds only frames)
            continue
        size = 12 + stream[i + 1] + (13 if stream[i + 2] & 1 else 0)
        while k < len(ends) and ends[k] < i + size:
            k += 1
        if k == len(ends):
            break
        out[k].append(bytes(stream[i : i + size]))
        i += size
    return out


# detections other code reports between ticks (FirmwareApp.detect)
DETECTIONS = (
    ("auth", "jetson"), ("lost", "fix"), ("overrun", "stm32"), ("heartbeat", "act"),
    ("lost", "velocity"),
)  # fmt: skip


class Mutator:
    """Hostile versions of recorded ticks, seeded."""

    def __init__(self, rng: np.random.Generator, cfg: Config, intensity: float) -> None:
        self.rng = rng
        self.p = intensity
        app_cfg = assembly.app_config(cfg)
        self.db = load_database()
        signing = app_cfg.signing
        # a second sender with the link's key: its frames are genuine but for the stream
        self.enc = jetson_encoder(
            signing,
            signed_messages=() if signing is None else None,
            clock=SigningClock(app_cfg.session_start) if signing is not None else None,
        )
        if signing is not None:
            self.future = jetson_encoder(
                SigningConfig(signing.key), clock=SigningClock(app_cfg.session_start + 200_000)
            )
        else:
            self.future = self.enc
        self.sensor_ids = {self.db.message(n).frame_id for n in app_spec.SENSOR_FRAMES}
        self.seen_frames: list[bytes] = []
        self.seen_can: list[CanFrame] = []
        self.carry = b""

    def chance(self, scale: float = 1.0) -> bool:
        return bool(self.rng.random() < self.p * scale)

    def _injected(self, t_us: int) -> list[bytes]:
        out: list[bytes] = []
        rng = self.rng
        if self.chance(0.3):  # arm, disarm, a mode change (some forced)
            cmd = [
                CommandLong.arm_disarm(True, 1, 1),
                CommandLong.arm_disarm(False, 1, 1),
                CommandLong.set_mode(int(rng.integers(0, 3)), 1, 1),
                CommandLong.arm_disarm(True, 1, 0, force=True),
                CommandLong(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1.0, 2.5),  # not integral
                CommandLong(1, 1, mavlink2.MAV_CMD_NAV_LAND, 0, 0.0, 0.0),  # unsupported
                CommandLong(2, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0, 0.0),  # not us
            ][int(rng.integers(0, 7))]
            out.append(self.enc.encode(cmd, t_us, validate=False))
        if self.chance(0.2):  # a reference or a fix with a bad value
            bad = float(rng.choice([np.nan, np.inf, 2000.0, -1e6]))
            if rng.random() < 0.5:
                rec = PositionTargetLocalNed(t_us // 1000, bad, 0.0, 0.5, 0.1, 0.0, 0.0,
                                             0.0, 0.0, 0.0, 0.3, 0.1, 1, 1)  # fmt: skip
            else:
                rec = VisionPositionEstimate(t_us, 1.0, bad, -0.5)  # type: ignore[assignment]
            out.append(self.enc.encode(rec, t_us, validate=False))
        if self.chance(0.05):  # stamped far ahead: refused; it must not lock the stream out
            out.append(self.future.encode(VisionPositionEstimate(t_us, 0.5, 0.5, -0.2), t_us))
        return out

    def uart(self, frames: list[bytes], t_us: int) -> bytes:
        rng = self.rng
        chunks: list[bytes] = []
        for frame in frames:
            self.seen_frames.append(frame)
            f = frame
            if self.chance(0.2):
                f = bytes(f[: int(rng.integers(1, len(f)))])  # cut short
            elif self.chance(0.15):
                b = bytearray(f)
                b[int(rng.integers(0, len(b)))] ^= 1 << int(rng.integers(0, 8))  # a bit error
                f = bytes(b)
            elif self.chance(0.1):
                b = bytearray(f)
                b[12] ^= 0x40  # the payload forged, the CRC made to match: bad signature
                f = _reframe(bytes(b))
            elif self.chance(0.1):
                f = _reframe(f, unsign=True)  # a signed message sent unsigned
            chunks.append(f)
            if self.chance(0.1) and len(self.seen_frames) > 20:  # an old frame replayed
                chunks.append(self.seen_frames[int(rng.integers(0, len(self.seen_frames) - 10))])
        if self.chance(0.2):  # garbage with frame starts in it
            junk = rng.integers(0, 256, size=int(rng.integers(1, 40)), dtype=np.uint8)
            junk[rng.random(junk.size) < 0.2] = 0xFD
            chunks.insert(int(rng.integers(0, len(chunks) + 1)), junk.tobytes())
        for inj in self._injected(t_us):
            chunks.insert(int(rng.integers(0, len(chunks) + 1)), inj)
        stream = self.carry + b"".join(chunks)
        self.carry = b""
        if self.chance(0.3) and len(stream) > 4:  # the rest arrives with the next tick
            cut = int(rng.integers(1, len(stream)))
            stream, self.carry = stream[:cut], stream[cut:]
        return stream

    def can(self, frames: list[CanFrame], t_us: int) -> list[CanFrame]:
        rng = self.rng
        out: list[CanFrame] = []
        for f in frames:
            self.seen_can.append(f)
            if self.chance(0.1):
                continue  # lost
            data = bytearray(f.data)
            fid = f.arbitration_id
            ts = f.timestamp_us
            if self.chance(0.1) and len(data) > 2:
                data[int(rng.integers(1, len(data)))] ^= 1 << int(rng.integers(0, 8))
                layout = self.db.by_id.get(fid)
                if layout is not None and rng.random() < 0.6:  # with a valid E2E CRC
                    data[0] = e2e_crc(layout.data_id, bytes(data[1:]))
            elif self.chance(0.05) and fid in self.sensor_ids and len(data) >= 4:
                data[2], data[3] = (0xFF, 0x7F) if rng.random() < 0.5 else (0x00, 0x80)
                layout = self.db.by_id[fid]  # a marker or beyond the range, a valid CRC
                data[0] = e2e_crc(layout.data_id, bytes(data[1:]))
            elif self.chance(0.05):
                data = data[:-1]  # wrong DLC
            elif self.chance(0.05):
                ts += int(rng.integers(20_000, 200_000))  # stamped ahead
            out.append(CanFrame(ts, fid, bytes(data)))
            if self.chance(0.1):
                out.append(CanFrame(ts, fid, bytes(data)))  # repeated
        if self.chance(0.1) and len(self.seen_can) > 30:  # old frames replayed
            old = self.seen_can[int(rng.integers(0, len(self.seen_can) - 20))]
            out.insert(
                int(rng.integers(0, len(out) + 1)), CanFrame(t_us, old.arbitration_id, old.data)
            )
        if self.chance(0.05):  # an id not in the DBC, and one the STM32 does not take
            out.append(CanFrame(t_us, 0x7F0, b"\x01\x02"))
            out.append(CanFrame(t_us, self.db.message("PWM_CMD_0").frame_id, bytes(8)))
        return out

    def script(self, ticks: list[TickIo]) -> list[Script]:
        out: list[Script] = []
        rng = self.rng
        frames = frames_by_tick(ticks)
        for k, io in enumerate(ticks):
            if k > 5 and self.chance(0.03):
                continue  # a tick missed
            stretch = int(rng.integers(5_000, 30_000)) if self.chance(0.05) else 0
            room = int(rng.integers(0, 120)) if self.chance(0.05) else None
            accept = [bool(rng.random() > 0.2) for _ in range(8)] if self.chance(0.05) else []
            can_in = [CanFrame(t, i, d) for t, i, d in io.can_in]
            detect = (
                DETECTIONS[int(rng.integers(0, len(DETECTIONS)))] if self.chance(0.02) else None
            )
            uart_in = self.uart(frames[k], io.t_us)
            out.append(
                Script(io.t_us, stretch, uart_in, room, self.can(can_in, io.t_us), accept, detect)
            )
        return out


# --- running both apps --------------------------------------------------------------------


@dataclasses.dataclass
class Trace:
    """What an app did, tick by tick, and its counters at the end."""

    reports: list[TickReport]
    outputs: list[tuple[bytes, list[tuple[int, bytes]], tuple[int, ...]]]
    final: dict[str, object]


def _run(make: Callable[[Hal], object], script: list[Script], storage: dict[str, bytes]) -> Trace:
    hal = ScriptHal(storage)
    app = make(hal.hal)
    trace = Trace([], [], {})
    for s in script:
        hal.load(s)
        if s.detect is not None:
            app.detect(*s.detect)  # type: ignore[attr-defined]
        hal.load(s)  # a detection read the clock: the tick starts afresh
        trace.reports.append(app.tick())  # type: ignore[attr-defined]
        trace.outputs.append((bytes(hal.uart.out), list(hal.can.out), hal.pwm.committed))
    app.shutdown()  # type: ignore[attr-defined]
    trace.final = {
        "counters": app.counters,  # type: ignore[attr-defined]
        "detections": app.detections,  # type: ignore[attr-defined]
        "state": app.state,  # type: ignore[attr-defined]
        "mavlink_rx": app.rx.counters,  # type: ignore[attr-defined]
        "can_totals": app.can_rx.totals(),  # type: ignore[attr-defined]
        "can_other": (app.can_rx.unknown_id, app.can_rx.filtered),  # type: ignore[attr-defined]
        "can_ids": [app.can_rx.counters(n) for n in app_spec.CAN_RX_MESSAGES],  # type: ignore[attr-defined]
        "storage": hal.nv.snapshot(),
        "filters": hal.can.filters,
    }
    return trace


def _apps(cfg: Config) -> tuple[Callable[[Hal], object], Callable[[Hal], object]]:
    fixed = cfg.with_overrides(["firmware=fixed"])
    c = cfg.with_overrides(["firmware=c"])
    return (
        lambda hal: FirmwareApp(hal, lambda: assembly.make_control_law(fixed),
                                assembly.app_config(fixed)),
        lambda hal: c_app.CFirmwareApp(hal, lambda: assembly.make_control_law(c),
                                       assembly.app_config(c)),
    )  # fmt: skip


def _compare(a: Trace, b: Trace) -> None:
    for k, (ra, rb) in enumerate(zip(a.reports, b.reports, strict=True)):
        assert ra == rb, f"tick {k}: reports differ\n{ra}\n{rb}"
        assert a.outputs[k] == b.outputs[k], f"tick {k}: outputs differ"
    for key, value in a.final.items():
        assert value == b.final[key], key


CASES = {
    # name: (recording, overrides, intensity, storage)
    "clean-ideal": ("ideal", [], 0.0, "none"),
    "clean-full": ("full", ["actuators=full"], 0.0, "none"),
    "hostile-ideal": ("ideal", [], 0.5, "stored"),
    "hostile-full": ("full", ["actuators=full"], 0.6, "stored"),
    "hostile-bsc": ("bsc", ["controller=bsc"], 0.5, "damaged"),
    "hostile-unsigned": ("unsigned", ["link.signing=false"], 0.5, "none"),
    "storm": ("ideal", ["link.telemetry=full"], 1.0, "stored"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_c_app_is_the_python_app_tick_for_tick(
    clib: ctypes.CDLL, recorded: dict[str, list[TickIo]], case: str
) -> None:
    rec, sets, intensity, storage_kind = CASES[case]
    cfg = config.load("spiral").with_overrides(sets)
    rng = np.random.default_rng([RNG_SEED, sorted(CASES).index(case)])
    script = Mutator(rng, cfg, intensity).script(recorded[rec])
    storage: dict[str, bytes] = {}
    if storage_kind == "stored":  # a signing time stored ahead of the session's start
        storage["signing_time"] = encode_stored(assembly.app_config(cfg).session_start + 12_345)
    elif storage_kind == "damaged":
        storage["signing_time"] = b"\x01\x02\x03\x04\x05\x06\x07\x08"
    make_py, make_c = _apps(cfg)
    py, c = _run(make_py, script, storage), _run(make_c, script, storage)
    _compare(py, c)
    counters = py.final["counters"]
    assert counters.ticks == len(script)  # type: ignore[attr-defined]
    if intensity > 0:  # the mutations reached the checks they aim at
        rx = py.final["mavlink_rx"]
        can = py.final["can_totals"]
        assert rx.crc_error and rx.non_finite and rx.out_of_range  # type: ignore[attr-defined]
        assert can.crc_error and can.out_of_range and can.stale_counter  # type: ignore[attr-defined]
        assert counters.commands > 0 and counters.detections > 5  # type: ignore[attr-defined]
        if "link.signing=false" not in sets:  # the signing rules
            assert rx.bad_signature and rx.replayed and rx.unsigned and rx.future  # type: ignore[attr-defined]


def test_the_spec_check_names_what_changed(
    clib: ctypes.CDLL, monkeypatch: pytest.MonkeyPatch
) -> None:
    c_app.check_spec()  # app.py, health.py and the DBC are what the C app implements
    monkeypatch.setattr(app_spec, "CAN_RX_MESSAGES", (*app_spec.CAN_RX_MESSAGES, "PWM_AUTH"))
    with pytest.raises(c_app.CFirmwareError, match=r"app\.CAN_RX_MESSAGES .* port the change"):
        c_app.check_spec()


def test_a_law_that_is_not_c_is_refused(clib: ctypes.CDLL) -> None:
    cfg = config.load("spiral")  # firmware = fixed: its laws are Python's
    with pytest.raises(ParameterError, match="a factory of C laws"):
        c_app.CFirmwareApp(
            ScriptHal({}).hal, lambda: assembly.make_control_law(cfg), assembly.app_config(cfg)
        )
    float_cfg = cfg.with_overrides(["firmware=float"])
    with pytest.raises(ParameterError, match="a factory of fixed-point or C laws"):
        c_app.app_config_c(assembly.app_config(cfg), assembly.make_control_law(float_cfg))


def test_a_port_that_raises_inside_the_c_tick_raises_after_it(clib: ctypes.CDLL) -> None:
    cfg = config.load("spiral").with_overrides(["firmware=c"])
    hal = ScriptHal({})
    app = c_app.CFirmwareApp(
        hal.hal, lambda: assembly.make_control_law(cfg), assembly.app_config(cfg)
    )

    class BrokenError(RuntimeError):
        pass

    def fail(_: int, __: bytes) -> bool:
        raise BrokenError("mailbox gone")

    hal.can.send = fail  # type: ignore[assignment,method-assign]
    hal.load(Script(20_000, 0, b"", None, [], []))
    with pytest.raises(BrokenError, match="mailbox gone"):
        app.tick()
    hal.can.send = ScriptCan.send.__get__(hal.can)  # type: ignore[method-assign]
    hal.load(Script(40_000, 0, b"", None, [], []))
    assert app.tick().t_us == 40_000  # the app runs on


def test_recordings_see_the_c_apps_frames(clib: ctypes.CDLL, tmp_path: Path) -> None:
    # the recording's /mavlink/decoded and /can/decoded come from the receivers' listeners
    out: dict[str, object] = {}
    for fw in ("fixed", "c"):
        d = tmp_path / fw
        d.mkdir()
        cfg = config.load("spiral").with_overrides(
            ["duration_s=2", "output.figures=false", f"firmware={fw}"]
        )
        lockstep.run(cfg, None, d)
        scan = RecordingScan(d / "run.mcap")
        out[fw] = [m for _, _, m in scan.messages(("/mavlink/decoded", "/can/decoded"))]
        out[fw + "-tlog"] = (d / "run.tlog").read_bytes()
    assert out["fixed"] and out["fixed"] == out["c"]
    assert out["fixed-tlog"] == out["c-tlog"]


def test_the_c_app_is_small_enough_for_the_part(clib: ctypes.CDLL) -> None:
    # the app's RAM (static on the board): well inside the STM32F405's 128 KiB SRAM
    size = c_app.load_app_library().tasr_sizeof_app()
    assert size < 96 * 1024, size


_ = PwmOutput  # the HAL interface CapturePwm implements
