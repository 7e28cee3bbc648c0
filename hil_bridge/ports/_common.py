"""Constants and argument checks shared by the ports (no third-party imports: the
registry's defaults come from here, so importing it stays cheap)."""

from __future__ import annotations

from collections.abc import Sequence

from hil_bridge.errors import FrameError, LinkConfigError

NS_PER_US = 1_000  # [ns/µs]
CAN_MAX_DLC = 8  # [B] classic CAN payload
CAN_MAX_STD_ID = 0x7FF  # largest 11-bit identifier
CAN_MAX_EXT_ID = 0x1FFF_FFFF  # largest 29-bit identifier
DEFAULT_UART_TX_BUFFER = 1024  # [B] transmit ring buffer (an MCU DMA ring of 1 KiB)
DEFAULT_CAN_RX_FIFO = 16  # [frames] ISR-fed software queue; the bare bxCAN FIFO holds 3
BXCAN_TX_MAILBOXES = 3  # [frames] transmit mailboxes of an STM32 bxCAN
DEFAULT_WRITE_TIMEOUT_S = 0.01  # [s] pyserial write_timeout: small and positive, never 0


def int_param(name: str, value: object, minimum: int, maximum: int | None = None) -> int:
    """``value`` if it is an integer in minimum..maximum, else :class:`LinkConfigError`."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum  # type: ignore[operator]
    if not ok:
        rng = f"{minimum}..{maximum}" if maximum is not None else f"≥ {minimum}"
        raise LinkConfigError(f"{name} = {value!r} is not allowed: expected an integer {rng}")
    return value  # type: ignore[return-value]


def ceil_div(a: int, b: int) -> int:
    """⌈a / b⌉ in integers."""
    return -(-a // b)


def check_max_bytes(max_bytes: int) -> int:
    """``max_bytes`` of a real port's ``read`` if it is an integer ≥ 0."""
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 0:
        raise LinkConfigError(f"max_bytes = {max_bytes!r} is not allowed: expected an integer ≥ 0")
    return max_bytes


def check_frame(arbitration_id: int, data: bytes | bytearray | Sequence[int]) -> bytes:
    """The payload as bytes if the identifier is 11-bit and the payload 0..8 bytes; raises
    FrameError."""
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
    payload = bytes(data)
    if len(payload) > CAN_MAX_DLC:
        raise FrameError(
            f"CAN payload of {len(payload)} bytes is not allowed: classic CAN takes 0..8"
        )
    return payload
