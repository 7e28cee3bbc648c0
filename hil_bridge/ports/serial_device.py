"""The serial HAL over pyserial: a device, a pty path or a URL such as ``loop://``.

Real time: writes never block (what the OS buffer does not take is dropped and counted,
as the MCU's DMA ring would) and ``write_all`` times out on the monotonic wall clock.
The same class runs against ``/dev/ttyUSB0`` on a bench.
"""

from __future__ import annotations

import errno
import os
import queue
import select
import time
from typing import Any

import serial

from firmware_py.stm32.hal import SerialPort
from hil_bridge.errors import LinkConfigError, LinkError, PeerClosedError
from hil_bridge.ports._common import DEFAULT_WRITE_TIMEOUT_S, check_max_bytes

__all__ = ["DEFAULT_WRITE_TIMEOUT_S", "PySerialPort", "fd_write_all", "fd_write_nonblocking"]


def fd_write_nonblocking(fd: int, data: bytes) -> int:
    """One non-blocking write; bytes that do not fit the OS buffer are not written."""
    try:
        return os.write(fd, data)
    except BlockingIOError:
        return 0
    except OSError as exc:
        if exc.errno == errno.EIO:
            raise PeerClosedError("the other end of the serial link is closed (EIO)") from exc
        raise LinkError(f"serial write failed: {exc}") from exc


def fd_write_all(fd: int, data: bytes, timeout_s: float) -> None:
    """Write every byte of ``data`` to ``fd``, waiting for room up to ``timeout_s`` [s]."""
    deadline = time.monotonic() + timeout_s
    view = memoryview(data)
    while view:
        n = fd_write_nonblocking(fd, bytes(view))
        view = view[n:]
        if not view:
            return
        left = deadline - time.monotonic()
        if left <= 0:
            raise LinkError(
                f"serial write_all timed out after {timeout_s} s with {len(view)} bytes unsent"
            )
        select.select([], [fd], [], left)


class PySerialPort(SerialPort):
    """The HAL over a pyserial port: a device, a pty path or a URL such as ``loop://``.

    Opened with ``timeout=0`` (non-blocking reads) and a small positive write timeout
    (``write_timeout=0`` makes pyserial spin when the buffer is full). ``write`` never
    blocks on a file-descriptor port: it writes what the OS buffer takes and counts the
    rest in ``bytes_dropped``, as the MCU's DMA ring would. On ports without a descriptor
    (``loop://``, ``socket://``) it falls back to pyserial's write, limited to the free
    queue space where pyserial exposes it.
    """

    def __init__(
        self,
        port: str | serial.SerialBase,
        *,
        baudrate: int = 115200,
        write_timeout_s: float | None = DEFAULT_WRITE_TIMEOUT_S,
        **serial_options: Any,
    ) -> None:
        if write_timeout_s is not None and write_timeout_s <= 0:
            raise LinkConfigError(
                f"write_timeout_s = {write_timeout_s!r} is not allowed: a small positive "
                "number of seconds or None (0 spins the CPU when the buffer is full)"
            )
        if isinstance(port, str):
            try:
                self._port = serial.serial_for_url(
                    port,
                    baudrate=baudrate,
                    timeout=0,
                    write_timeout=write_timeout_s,
                    **serial_options,
                )
            except (serial.SerialException, ValueError, OSError) as exc:
                raise LinkError(f"cannot open serial port {port!r}: {exc}") from exc
        else:
            self._port = port
            self._port.timeout = 0
        self.name = str(getattr(self._port, "portstr", None) or port)
        try:
            self._fd: int | None = self._port.fileno()
        except (AttributeError, OSError):
            self._fd = None
        self.bytes_written = 0  # [B]
        self.bytes_dropped = 0  # [B]
        self.bytes_read = 0  # [B]

    @property
    def serial(self) -> serial.SerialBase:
        """The underlying pyserial object."""
        return self._port

    def write(self, data: bytes) -> int:
        """Write what fits now; return the bytes accepted, count the rest as dropped."""
        data = bytes(data)
        if not data:
            return 0
        if self._fd is not None:
            n = fd_write_nonblocking(self._fd, data)
        else:
            n = self._write_fallback(data)
        self.bytes_written += n
        self.bytes_dropped += len(data) - n
        return n

    def _write_fallback(self, data: bytes) -> int:
        capacity = getattr(self._port, "buffer_size", None)
        if isinstance(capacity, int):
            # loop:// keeps one byte per queue slot; writing past it would block.
            data = data[: max(capacity - int(self._port.out_waiting), 0)]
            if not data:
                return 0
        try:
            written = self._port.write(data)
        except (serial.SerialTimeoutException, queue.Full):
            return 0  # pyserial does not say how much went out: count it all as dropped
        except serial.SerialException as exc:
            raise PeerClosedError(f"serial port {self.name} failed: {exc}") from exc
        return len(data) if written is None else int(written)

    def write_all(self, data: bytes, timeout_s: float = 1.0) -> None:
        """Write every byte, waiting for room up to ``timeout_s`` [s]."""
        data = bytes(data)
        if self._fd is not None:
            fd_write_all(self._fd, data, timeout_s)
        else:
            deadline = time.monotonic() + timeout_s
            sent = 0
            while sent < len(data):
                sent += self._write_fallback(data[sent:])
                if sent < len(data):
                    if time.monotonic() > deadline:
                        raise LinkError(
                            f"serial write_all timed out after {timeout_s} s with "
                            f"{len(data) - sent} bytes unsent"
                        )
                    time.sleep(0.001)
        self.bytes_written += len(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes available now (at most ``max_bytes``); never blocks."""
        if check_max_bytes(max_bytes) == 0:
            return b""
        try:
            data = bytes(self._port.read(max_bytes))
        except serial.SerialException as exc:
            raise PeerClosedError(f"serial port {self.name} failed: {exc}") from exc
        self.bytes_read += len(data)
        return data

    def close(self) -> None:
        """Close the port (idempotent)."""
        self._port.close()
