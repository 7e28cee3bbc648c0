"""A pty pair standing for one UART cable between two processes, and its master end.

A pty does not pace bytes (it moves megabytes per second whatever the baud rate):
bandwidth is modelled in virtual time by :mod:`hil_bridge.ports.uart_emulated`, in real
time by :class:`~hil_bridge.ports.metered_serial.MeteredSerial`, or by a sender that paces
itself; here a pty is only a pipe. Real-time path only.
"""

from __future__ import annotations

import errno
import os
import termios
import tty

import serial

from firmware_py.stm32.hal import SerialPort
from hil_bridge.closing import ClosesOnExit
from hil_bridge.errors import LinkError, PeerClosedError
from hil_bridge.ports._common import DEFAULT_WRITE_TIMEOUT_S, check_max_bytes
from hil_bridge.ports.serial_device import PySerialPort, fd_write_all, fd_write_nonblocking

__all__ = ["PtyMasterPort", "PtySerialPair"]


class PtyMasterPort(SerialPort):
    """The master side of a pty as a HAL serial port (raw mode, non-blocking).

    ``read`` raises :class:`PeerClosedError` once every slave descriptor is closed (the
    kernel reports EIO); ``write`` takes what the ~16-19 KB pty buffer has room for and
    drops (counts) the rest.
    """

    def __init__(self, fd: int) -> None:
        os.set_blocking(fd, False)
        self._fd = fd
        self.bytes_written = 0  # [B] accepted by the OS
        self.bytes_dropped = 0  # [B] did not fit the pty buffer
        self.bytes_read = 0  # [B]

    def fileno(self) -> int:
        """The master file descriptor."""
        return self._fd

    def write(self, data: bytes) -> int:
        """Write what fits now; return the bytes accepted, count the rest as dropped."""
        data = bytes(data)
        if not data:
            return 0
        n = fd_write_nonblocking(self._fd, data)
        self.bytes_written += n
        self.bytes_dropped += len(data) - n
        return n

    def write_all(self, data: bytes, timeout_s: float = 1.0) -> None:
        """Write every byte, waiting for room up to ``timeout_s`` [s] (a self-paced sender)."""
        data = bytes(data)
        fd_write_all(self._fd, data, timeout_s)
        self.bytes_written += len(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes available now (at most ``max_bytes``); never blocks."""
        if check_max_bytes(max_bytes) == 0:
            return b""
        try:
            data = os.read(self._fd, max_bytes)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:
                raise PeerClosedError("every slave end of the pty is closed (EIO)") from exc
            raise LinkError(f"pty read failed: {exc}") from exc
        self.bytes_read += len(data)
        return data

    def close(self) -> None:
        """Close the master descriptor (idempotent)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class PtySerialPair(ClosesOnExit):
    """A pty pair standing for one UART cable between two programs.

    Both ends are put in raw mode with ``TCSANOW`` (``TCSAFLUSH`` would discard pending
    input; a cooked pty rewrites CR/LF and swallows XON/XOFF, ^D and DEL). ``master``
    is a :class:`PtyMasterPort`; with ``open_slave=True`` the slave is opened here
    through pyserial as ``slave`` (a :class:`PySerialPort`), otherwise give
    ``slave_path`` to the peer process. pyserial flushes the input when it opens a port,
    so the slave must be opened before the master side starts writing.

    While no slave is open the pair keeps the original slave descriptor so the master
    does not see EIO; :meth:`release_slave_hold` drops it once the peer has opened the
    path, after which the peer's exit shows up as :class:`PeerClosedError` on the master.
    """

    def __init__(
        self,
        *,
        open_slave: bool = True,
        write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S,
    ) -> None:
        master_fd, slave_fd = os.openpty()
        try:
            tty.setraw(master_fd, termios.TCSANOW)
            tty.setraw(slave_fd, termios.TCSANOW)
            self.slave_path = os.ttyname(slave_fd)
            self.slave: PySerialPort | None = None
            if open_slave:
                self.slave = PySerialPort(
                    serial.Serial(self.slave_path, timeout=0, write_timeout=write_timeout_s)
                )
        except BaseException:
            os.close(master_fd)
            os.close(slave_fd)
            raise
        self._hold_fd = slave_fd
        if open_slave:
            self.release_slave_hold()
        self.master = PtyMasterPort(master_fd)

    def release_slave_hold(self) -> None:
        """Close the pair's own slave descriptor (idempotent)."""
        if self._hold_fd >= 0:
            os.close(self._hold_fd)
            self._hold_fd = -1

    def close(self) -> None:
        """Close both ends (idempotent)."""
        if self.slave is not None:
            self.slave.close()
        self.release_slave_hold()
        self.master.close()
