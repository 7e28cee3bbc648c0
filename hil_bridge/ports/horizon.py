"""A CAN port that holds frames stamped after the current tick instant (real-time mode)."""

from __future__ import annotations

from collections.abc import Sequence

from firmware_py.stm32.hal import CanPort
from protocols.frames import CanFrame


class HorizonCanPort(CanPort):
    """A CAN port that hands out only frames stamped at or before ``horizon_us``.

    The world's tick at ``t_k`` must not apply a PWM frame that arrived after ``t_k``
    (while the tick itself was running late): such a frame is held for the next tick, so
    the plant's deadline check counts it as late, as the lockstep run would.

    ``offset_us`` is subtracted from every stamp first: a real SocketCAN interface stamps
    frames on the kernel's CLOCK_REALTIME, which this rebases to the run's common start.
    """

    def __init__(self, inner: CanPort, offset_us: int = 0) -> None:
        self.inner = inner
        self.horizon_us = 0  # [µs]
        self.offset_us = offset_us  # [µs] subtracted from the inner port's stamps
        self._held: list[CanFrame] = []

    def _next(self) -> CanFrame | None:
        frame = self.inner.recv()
        if frame is None or self.offset_us == 0:
            return frame
        return CanFrame(frame.timestamp_us - self.offset_us, frame.arbitration_id, frame.data)

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Send through."""
        return self.inner.send(arbitration_id, data)

    def set_filters(self, filters: Sequence[tuple[int, int]]) -> None:
        """Configure the inner port's acceptance filters."""
        self.inner.set_filters(filters)

    def recv(self) -> CanFrame | None:
        """The oldest frame stamped ≤ ``horizon_us``, or None."""
        if not self._held:
            frame = self._next()
            if frame is None:
                return None
            self._held.append(frame)
        if self._held[0].timestamp_us > self.horizon_us:
            # read the rest now: later frames must not overtake the held one
            while (frame := self._next()) is not None:
                self._held.append(frame)
            return None
        return self._held.pop(0)
