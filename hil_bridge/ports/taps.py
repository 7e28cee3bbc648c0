"""HAL taps and replay: record what crosses the STM32's boundary, and play it back.

A tap wraps a HAL implementation and keeps, per tick, every byte read and written on the
UART, every CAN frame received and sent, and the PWM committed. The recording stores that
as the ``/stm32/io`` channel; :class:`ReplayHal` turns one recorded tick back into HAL
objects so the firmware can be fed its recorded inputs and its outputs compared bit for
bit (``tasr-fil replay``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from firmware_py.stm32.hal import CanPort, Clock, Hal, PwmOutput, SerialPort
from protocols.frames import CanFrame

__all__ = [
    "IO_SCHEMA",
    "CapturePwm",
    "FixedClock",
    "ReplayCan",
    "ReplayHal",
    "ReplaySerial",
    "TapCan",
    "TapSerial",
    "TickIo",
]


@dataclass
class TickIo:
    """Everything that crossed the HAL in one tick."""

    t_us: int = 0
    uart_in: bytearray = field(default_factory=bytearray)
    uart_out: bytearray = field(default_factory=bytearray)
    can_in: list[tuple[int, int, bytes]] = field(default_factory=list)  # (t_us, id, data)
    can_out: list[tuple[int, bytes, bool]] = field(default_factory=list)  # (id, data, accepted)
    pwm: list[int] = field(default_factory=list)

    def to_json(self) -> dict[str, object]:
        """JSON form (hex strings for bytes: exact and greppable)."""
        return {
            "t_us": self.t_us,
            "uart_in": self.uart_in.hex(),
            "uart_out": self.uart_out.hex(),
            "can_in": [[t, i, d.hex()] for t, i, d in self.can_in],
            "can_out": [[i, d.hex(), ok] for i, d, ok in self.can_out],
            "pwm": list(self.pwm),
        }

    @classmethod
    def from_json(cls, msg: dict[str, object]) -> TickIo:
        """Inverse of :meth:`to_json`."""
        can_in = msg["can_in"]
        can_out = msg["can_out"]
        pwm = msg["pwm"]
        assert isinstance(can_in, list) and isinstance(can_out, list) and isinstance(pwm, list)
        return cls(
            t_us=int(str(msg["t_us"])),
            uart_in=bytearray.fromhex(str(msg["uart_in"])),
            uart_out=bytearray.fromhex(str(msg["uart_out"])),
            can_in=[(int(t), int(i), bytes.fromhex(d)) for t, i, d in can_in],
            can_out=[(int(i), bytes.fromhex(d), bool(ok)) for i, d, ok in can_out],
            pwm=[int(p) for p in pwm],
        )


IO_SCHEMA = {
    "title": "tasr.Stm32TickIo",
    "type": "object",
    "description": "Everything that crossed the STM32's HAL in one tick (hex bytes)",
    "properties": {
        "t_us": {"type": "integer"},
        "uart_in": {"type": "string", "description": "bytes read from the UART (hex)"},
        "uart_out": {"type": "string", "description": "bytes written to the UART (hex)"},
        "can_in": {"type": "array", "description": "[t_us, id, data hex] received"},
        "can_out": {"type": "array", "description": "[id, data hex, accepted] sent"},
        "pwm": {"type": "array", "items": {"type": "integer"}},
    },
}


class TapSerial(SerialPort):
    """Records a SerialPort's traffic into the current tick."""

    def __init__(self, inner: SerialPort, io: TickIo) -> None:
        self.inner = inner
        self.io = io

    def write(self, data: bytes) -> int:
        """Write through; record what was offered."""
        self.io.uart_out += data
        return self.inner.write(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Read through; record what came."""
        data = self.inner.read(max_bytes)
        self.io.uart_in += data
        return data


class TapCan(CanPort):
    """Records a CanPort's traffic into the current tick."""

    def __init__(self, inner: CanPort, io: TickIo) -> None:
        self.inner = inner
        self.io = io

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Send through; record the frame and whether it was accepted."""
        ok = self.inner.send(arbitration_id, data)
        self.io.can_out.append((arbitration_id, bytes(data), ok))
        return ok

    def recv(self) -> CanFrame | None:
        """Receive through; record the frame."""
        frame = self.inner.recv()
        if frame is not None:
            self.io.can_in.append((frame.timestamp_us, frame.arbitration_id, bytes(frame.data)))
        return frame

    def set_filters(self, filters: Sequence[tuple[int, int]]) -> None:
        """Configure the inner port's acceptance filters."""
        self.inner.set_filters(filters)


class CapturePwm(PwmOutput):
    """The timer compare registers: staged writes, committed together by ``push``."""

    def __init__(self, io: TickIo | None = None, channels: int = 18) -> None:
        self.staged = [0] * channels
        self.committed: tuple[int, ...] = (0,) * channels
        self.io = io
        self.pushes = 0

    def write(self, channel: int, pulse_us: int) -> None:
        """Stage one channel (an out-of-range channel is a firmware bug: refuse it)."""
        if not 0 <= channel < len(self.staged):
            raise IndexError(f"PWM channel {channel} is not allowed: 0..{len(self.staged) - 1}")
        self.staged[channel] = pulse_us

    def write_all(self, pulses_us: Sequence[int]) -> None:
        """Stage channels 0.. ``len(pulses_us)`` − 1 at once (refused as ``write`` would)."""
        n = len(pulses_us)
        if n > len(self.staged):
            self.write(len(self.staged), 0)  # raises for the first channel that is not there
        self.staged[:n] = pulses_us

    def push(self) -> None:
        """Commit every staged channel at once."""
        self.committed = tuple(self.staged)
        self.pushes += 1
        if self.io is not None:
            self.io.pwm = list(self.committed)


class FixedClock(Clock):
    """A clock that reads whatever time it was last set to (the tick's time in replay)."""

    def __init__(self, t_us: int = 0) -> None:
        self.t_us = t_us

    def micros(self) -> int:
        """The set time [µs]."""
        return self.t_us


class ReplaySerial(SerialPort):
    """Gives back one tick's recorded UART input; collects the output."""

    def __init__(self) -> None:
        self.pending = b""
        self.out = bytearray()

    def write(self, data: bytes) -> int:
        """Collect (everything is accepted: acceptance is the link's, not the firmware's)."""
        self.out += data
        return len(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """The recorded bytes of this tick, in the chunk sizes the firmware asked for."""
        data, self.pending = self.pending[:max_bytes], self.pending[max_bytes:]
        return data


class ReplayCan(CanPort):
    """Gives back one tick's recorded CAN frames; collects the sent ones."""

    def __init__(self) -> None:
        self.pending: list[CanFrame] = []
        self.out: list[tuple[int, bytes]] = []
        self.accept: list[bool] = []

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Collect; answer as the recorded run's mailbox did."""
        self.out.append((arbitration_id, bytes(data)))
        return self.accept.pop(0) if self.accept else True

    def recv(self) -> CanFrame | None:
        """The next recorded frame of this tick."""
        return self.pending.pop(0) if self.pending else None


class ReplayHal:
    """A HAL bundle for replay: load a recorded tick, run the firmware, compare."""

    def __init__(self) -> None:
        self.clock = FixedClock()
        self.uart = ReplaySerial()
        self.can = ReplayCan()
        self.pwm = CapturePwm()
        self.hal = Hal(self.clock, self.uart, self.can, self.pwm)

    def load(self, io: TickIo) -> None:
        """Prepare the inputs of one recorded tick."""
        self.clock.t_us = io.t_us
        self.uart.pending = bytes(io.uart_in)
        self.uart.out = bytearray()
        self.can.pending = [CanFrame(t, i, d) for t, i, d in io.can_in]
        self.can.out = []
        self.can.accept = [ok for _, _, ok in io.can_out]

    def mismatch(self, io: TickIo) -> str | None:
        """None when the outputs equal the recorded ones, else what differs first."""
        if bytes(self.uart.out) != bytes(io.uart_out):
            return f"UART output differs ({len(self.uart.out)} B vs {len(io.uart_out)} B recorded)"
        recorded = [(i, d) for i, d, _ in io.can_out]
        if self.can.out != recorded:
            for n, (a, b) in enumerate(zip(self.can.out, recorded, strict=False)):
                if a != b:
                    return (
                        f"CAN frame {n} differs: id 0x{a[0]:X} {a[1].hex()} vs recorded "
                        f"0x{b[0]:X} {b[1].hex()}"
                    )
            return f"CAN frame count differs: {len(self.can.out)} vs {len(recorded)} recorded"
        if list(self.pwm.committed) != io.pwm:
            return f"PWM differs: {list(self.pwm.committed)} vs {io.pwm} recorded"
        return None
