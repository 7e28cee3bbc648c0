"""Hardware abstraction layer of the STM32 firmware: one small interface per boundary.

The firmware app talks to the world only through these. ``hil_bridge`` provides an
emulated (virtual-time) and a real (pyserial / python-can, a file) implementation of each,
in the manner of ArduPilot's ``AP_HAL`` and python-can's ``BusABC``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

from protocols.frames import CanFrame


class Clock(ABC):
    """Monotonic time source. In lockstep it returns the scheduler's stopped clock."""

    @abstractmethod
    def micros(self) -> int:
        """Current time [µs]."""


class SerialPort(ABC):
    """A UART: a byte stream in each direction."""

    @abstractmethod
    def write(self, data: bytes) -> int:
        """Queue ``data`` for transmission; return the number of bytes accepted.

        Bytes that do not fit the transmit buffer are dropped (and counted by the
        implementation), as a DMA ring buffer on the MCU would do.
        """

    @abstractmethod
    def read(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes received so far (at most ``max_bytes``), never blocking."""


class CanPort(ABC):
    """A CAN controller with a receive FIFO."""

    @abstractmethod
    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Queue one frame; return False (and count it) if the transmit mailbox is full."""

    @abstractmethod
    def recv(self) -> CanFrame | None:
        """Return the oldest received frame, or None when the FIFO is empty. Never blocks."""

    def set_filters(self, filters: Sequence[tuple[int, int]]) -> None:  # noqa: B027
        """Configure the controller's acceptance filters: a frame is received when
        ``id & mask == filter_id & mask`` for one ``(filter_id, mask)``; other frames never
        reach the receive FIFO (bxCAN's filter banks). A port without hardware filters
        receives everything; the firmware's receivers refuse what is not theirs."""


class NvStorage(ABC):
    """Persistent storage: small records by key that survive resets and power cycles
    (flash EEPROM emulation, or the backup SRAM). Written rarely: at least once a minute
    and at shutdown for the signing time."""

    @abstractmethod
    def read(self, key: str) -> bytes | None:
        """The record stored under ``key``, or None when there is none."""

    @abstractmethod
    def write(self, key: str, value: bytes) -> None:
        """Store ``value`` under ``key`` (replacing the old record)."""


class PwmOutput(ABC):
    """Timer compare outputs: ``write`` stages one channel, ``push`` commits the tick.

    As ArduPilot's ``RCOutput`` ``cork()``/``push()``: the channels written during one
    tick reach the pins together.
    """

    @abstractmethod
    def write(self, channel: int, pulse_us: int) -> None:
        """Stage the pulse width [µs] of ``channel`` (0-based)."""

    @abstractmethod
    def push(self) -> None:
        """Commit every staged channel at once."""

    def write_all(self, pulses_us: Sequence[int]) -> None:
        """Stage channels 0.. ``len(pulses_us)`` − 1 in order (as ``write`` each)."""
        for channel, pulse_us in enumerate(pulses_us):
            self.write(channel, pulse_us)


class Hal:
    """The boundaries of the STM32, handed to the firmware app as one bundle (``nv``: its
    persistent storage, None when it has none)."""

    __slots__ = ("can", "clock", "nv", "pwm", "uart")

    def __init__(
        self,
        clock: Clock,
        uart: SerialPort,
        can: CanPort,
        pwm: PwmOutput,
        nv: NvStorage | None = None,
    ) -> None:
        self.clock = clock
        self.uart = uart
        self.can = can
        self.pwm = pwm
        self.nv = nv
