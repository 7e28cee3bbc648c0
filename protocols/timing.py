"""Link timing model: UART serialization, CAN frame length, per-tick budgets.

UART: asynchronous framing of 1 start bit, ``data_bits``, optional parity, ``stop_bits``;
8N1 is 10 bits a byte, so 115200 baud carries 11,520 B/s, 230 B per 0.02 s tick.

CAN 2.0 (classic), bits of one data frame with ``n`` payload bytes:

- standard (11-bit id): 47 + 8n bits unstuffed (SOF, id, RTR, IDE, r0, DLC, data, CRC,
  delimiters, ACK, EOF, plus the 3-bit intermission), of which 34 + 8n bits (SOF through
  CRC) are subject to stuffing: worst case one stuff bit per 4 bits after the first,
  ⌊(34 + 8n − 1)/4⌋.
- extended (29-bit id): 67 + 8n unstuffed, stuffable 54 + 8n, ⌊(54 + 8n − 1)/4⌋.

An 8-byte standard frame is 111 bits unstuffed and 135 bits worst case.
"""

from __future__ import annotations

from protocols.errors import ProtocolError

TICK_US = 20_000  # [µs] control period the budgets are computed for
UART_8N1_BITS_PER_BYTE = 10  # [bit] start + 8 data + stop
CAN_MAX_DLC = 8  # [B] classic CAN payload limit


def uart_bits_per_byte(data_bits: int = 8, parity: bool = False, stop_bits: int = 1) -> int:
    """Bits on the wire for one UART character (start bit included)."""
    if data_bits not in (5, 6, 7, 8, 9) or stop_bits not in (1, 2):
        raise ProtocolError(
            f"UART frame format {data_bits} data / {stop_bits} stop bits is not allowed: "
            "data bits 5..9, stop bits 1 or 2"
        )
    return 1 + data_bits + (1 if parity else 0) + stop_bits


def uart_byte_time_ns(baud: int, bits_per_byte: int = UART_8N1_BITS_PER_BYTE) -> int:
    """Serialization time of one character [ns], rounded up to the next ns."""
    if baud <= 0:
        raise ProtocolError(f"UART baud rate {baud} is not allowed: must be > 0")
    return -(-bits_per_byte * 1_000_000_000 // baud)


def uart_transfer_time_us(n_bytes: int, baud: int, bits_per_byte: int = 10) -> int:
    """Time [µs, rounded up] to serialize ``n_bytes`` back to back."""
    return -(-n_bytes * bits_per_byte * 1_000_000 // baud)


def uart_budget_bytes(baud: int, bits_per_byte: int = 10, period_us: int = TICK_US) -> int:
    """Whole bytes one UART direction carries in one period (115200 8N1 → 230 B)."""
    if baud <= 0:
        raise ProtocolError(f"UART baud rate {baud} is not allowed: must be > 0")
    return baud * period_us // (bits_per_byte * 1_000_000)


def can_frame_bits(dlc: int, extended: bool = False, worst_case_stuffing: bool = True) -> int:
    """Bits of one CAN data frame with ``dlc`` payload bytes, intermission included."""
    if not 0 <= dlc <= CAN_MAX_DLC:
        raise ProtocolError(f"CAN DLC {dlc} is not allowed: classic CAN takes 0..8")
    base = (67 if extended else 47) + 8 * dlc
    if not worst_case_stuffing:
        return base
    stuffable = (54 if extended else 34) + 8 * dlc
    return base + (stuffable - 1) // 4


def can_frame_time_ns(dlc: int, bitrate: int, extended: bool = False) -> int:
    """Worst-case time [ns, rounded up] one frame occupies the bus."""
    if bitrate <= 0:
        raise ProtocolError(f"CAN bit rate {bitrate} is not allowed: must be > 0")
    return -(-can_frame_bits(dlc, extended) * 1_000_000_000 // bitrate)


def can_budget_bits(bitrate: int, period_us: int = TICK_US) -> int:
    """Bit times available on the bus in one period (1 Mbit/s → 20,000 bits per tick)."""
    if bitrate <= 0:
        raise ProtocolError(f"CAN bit rate {bitrate} is not allowed: must be > 0")
    return bitrate * period_us // 1_000_000
