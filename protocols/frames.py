"""The CAN frame record shared by codecs, HAL and bus emulation."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class CanFrame:
    """One classic CAN 2.0A data frame (11-bit identifier, 0-8 data bytes)."""

    timestamp_us: int  # [µs] time the frame was received (end of frame on the bus)
    arbitration_id: int  # 11-bit identifier, 0..0x7FF
    data: bytes  # payload, len = DLC (0..8)

    @property
    def dlc(self) -> int:
        """Data length code (number of payload bytes)."""
        return len(self.data)
