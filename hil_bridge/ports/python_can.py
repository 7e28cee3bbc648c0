"""The CAN HAL over any python-can bus: socketcand, socketcan, virtual, ...

The same class talks to the :class:`~hil_bridge.ports.socketcand_hub.SocketcandHub` of a
real-time run and to ``interface="socketcan", channel="can0"`` on a bench.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import can

from firmware_py.stm32.hal import CanPort, Clock
from hil_bridge.closing import ClosesOnExit
from hil_bridge.errors import FrameError, LinkError, PeerClosedError
from hil_bridge.ports._common import CAN_MAX_STD_ID
from protocols.frames import CanFrame
from protocols.timing import CAN_MAX_DLC

__all__ = ["PythonCanPort"]


def _check_frame_args(arbitration_id: int, data: bytes) -> bytes:
    if (
        isinstance(arbitration_id, bool)
        or not isinstance(arbitration_id, int)
        or not 0 <= arbitration_id <= CAN_MAX_STD_ID
    ):
        raise FrameError(
            f"CAN identifier {arbitration_id!r} is not allowed: 11-bit identifiers 0..0x7FF"
        )
    if not isinstance(data, bytes | bytearray | memoryview):
        raise FrameError(f"CAN payload must be bytes, not {type(data).__name__}")
    if len(data) > CAN_MAX_DLC:
        raise FrameError(f"CAN payload of {len(data)} bytes is not allowed: classic CAN takes 0..8")
    return bytes(data)


class PythonCanPort(CanPort, ClosesOnExit):
    """The HAL over any python-can bus (socketcand, socketcan, virtual, …).

    ``send`` returns False (counted in ``tx_full``) when the interface reports its
    transmit buffer full. ``recv`` polls with ``timeout=0`` and skips (counts in
    ``rx_skipped``) frames a classic 11-bit CAN 2.0A controller would not hand to the
    firmware: extended, remote, error and CAN FD frames. Timestamps: the message's own
    (converted to µs), or ``clock.micros()`` at reception when a clock is given.
    """

    def __init__(self, bus: can.BusABC, *, clock: Clock | None = None) -> None:
        self.bus = bus
        self._clock = clock
        self.tx_frames = 0
        self.tx_full = 0
        self.rx_frames = 0
        self.rx_skipped = 0

    @classmethod
    def open(
        cls, interface: str, channel: str, *, clock: Clock | None = None, **options: Any
    ) -> PythonCanPort:
        """Open ``can.Bus(interface=..., channel=..., **options)`` and wrap it."""
        try:
            bus = can.Bus(interface=interface, channel=channel, **options)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise LinkError(
                f"cannot open python-can interface {interface!r} channel {channel!r}: {exc}"
            ) from exc
        return cls(bus, clock=clock)

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Queue one frame; False (counted) when the interface buffer is full."""
        payload = _check_frame_args(arbitration_id, data)
        msg = can.Message(arbitration_id=arbitration_id, data=payload, is_extended_id=False)
        try:
            self.bus.send(msg, timeout=0)
        except can.CanOperationError:
            self.tx_full += 1
            return False
        except can.CanError as exc:
            raise LinkError(f"CAN send failed on {self.bus.channel_info}: {exc}") from exc
        except OSError as exc:
            raise PeerClosedError(f"CAN peer closed on {self.bus.channel_info}: {exc}") from exc
        self.tx_frames += 1
        return True

    def recv(self) -> CanFrame | None:
        """Oldest received classic frame, or None. Never blocks."""
        while True:
            try:
                msg = self.bus.recv(timeout=0)
            except can.CanError as exc:
                raise LinkError(f"CAN receive failed on {self.bus.channel_info}: {exc}") from exc
            if msg is None:
                return None
            if (
                msg.is_extended_id
                or msg.is_remote_frame
                or msg.is_error_frame
                or msg.is_fd
                or len(msg.data) > CAN_MAX_DLC
            ):
                self.rx_skipped += 1
                continue
            t_us = self._clock.micros() if self._clock is not None else round(msg.timestamp * 1e6)
            self.rx_frames += 1
            return CanFrame(t_us, msg.arbitration_id, bytes(msg.data))

    def set_filters(self, filters: Sequence[tuple[int, int]]) -> None:
        """The firmware's acceptance filters, as python-can's (11-bit ids): in the kernel
        on SocketCAN, in software on the other interfaces."""
        self.bus.set_filters(
            [{"can_id": fid, "can_mask": mask, "extended": False} for fid, mask in filters]
        )

    def close(self) -> None:
        """Shut the python-can bus down."""
        self.bus.shutdown()
