"""Real-time and real-hardware HAL implementations, and the backend registry.

Serial: :class:`PtySerialPair` (an ``os.openpty()`` pair in raw mode, the slave opened
through pyserial) and :class:`PySerialPort` (the HAL over any pyserial URL or device:
``/dev/ttyUSB0``, a pty path, ``loop://``). A pty does not pace bytes (it moves
megabytes per second whatever the baud rate): bandwidth is modelled in virtual time by
:mod:`hil_bridge.links`, or by a sender that paces itself; here a pty is only a pipe.

CAN without the vcan kernel module: :class:`SocketcandHub` speaks the socketcand
protocol on 127.0.0.1 and is the bus (it orders pending frames by identifier, stamps
time, counts frames and bytes, logs); python-can's stock ``socketcand`` client connects
to it, and :class:`PythonCanPort` is the HAL over any python-can bus, the same code that
runs against ``interface="socketcan", channel="can0"`` on a bench.

This is the real-time path: the hub runs one thread and timeouts use the monotonic wall
clock. Nothing in the lockstep path imports or uses it.
"""

from __future__ import annotations

import contextlib
import errno
import inspect
import os
import queue
import select
import selectors
import socket
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType, TracebackType
from typing import Any, Self

import can
import serial

from firmware_py.stm32.hal import CanPort, Clock, SerialPort
from hil_bridge.closing import ClosesOnExit
from hil_bridge.errors import (
    BackendError,
    FrameError,
    LinkConfigError,
    LinkError,
    PeerClosedError,
)
from hil_bridge.links import (
    BXCAN_TX_MAILBOXES,
    CAN_MAX_STD_ID,
    DEFAULT_CAN_RX_FIFO,
    CanFilter,
    EmulatedCanBus,
    UartPair,
)
from protocols.frames import CanFrame
from protocols.timing import CAN_MAX_DLC, can_frame_bits, can_frame_time_ns

__all__ = [
    "CAN_BACKENDS",
    "SERIAL_BACKENDS",
    "HubFrame",
    "HubStats",
    "PtyMasterPort",
    "PtySerialPair",
    "PySerialPort",
    "PythonCanPort",
    "SocketcandHub",
    "open_can",
    "open_serial",
]

DEFAULT_WRITE_TIMEOUT_S = 0.01  # [s] pyserial write_timeout: small and positive, never 0
CAN_MAX_EXT_ID = 0x1FFF_FFFF  # largest 29-bit identifier
_TCP_QUICKACK: int | None = getattr(socket, "TCP_QUICKACK", None)  # Linux only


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


def _check_max_bytes(max_bytes: int) -> int:
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 0:
        raise LinkConfigError(f"max_bytes = {max_bytes!r} is not allowed: expected an integer ≥ 0")
    return max_bytes


# ---------------------------------------------------------------------------------------
# Serial
# ---------------------------------------------------------------------------------------


def _fd_write_nonblocking(fd: int, data: bytes) -> int:
    """One non-blocking write; bytes that do not fit the OS buffer are not written."""
    try:
        return os.write(fd, data)
    except BlockingIOError:
        return 0
    except OSError as exc:
        if exc.errno == errno.EIO:
            raise PeerClosedError("the other end of the serial link is closed (EIO)") from exc
        raise LinkError(f"serial write failed: {exc}") from exc


def _fd_write_all(fd: int, data: bytes, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    view = memoryview(data)
    while view:
        n = _fd_write_nonblocking(fd, bytes(view))
        view = view[n:]
        if not view:
            return
        left = deadline - time.monotonic()
        if left <= 0:
            raise LinkError(
                f"serial write_all timed out after {timeout_s} s with {len(view)} bytes unsent"
            )
        select.select([], [fd], [], left)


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
        n = _fd_write_nonblocking(self._fd, data)
        self.bytes_written += n
        self.bytes_dropped += len(data) - n
        return n

    def write_all(self, data: bytes, timeout_s: float = 1.0) -> None:
        """Write every byte, waiting for room up to ``timeout_s`` [s] (a self-paced sender)."""
        data = bytes(data)
        _fd_write_all(self._fd, data, timeout_s)
        self.bytes_written += len(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Return the bytes available now (at most ``max_bytes``); never blocks."""
        if _check_max_bytes(max_bytes) == 0:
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
            n = _fd_write_nonblocking(self._fd, data)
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
            _fd_write_all(self._fd, data, timeout_s)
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
        if _check_max_bytes(max_bytes) == 0:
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


# ---------------------------------------------------------------------------------------
# CAN: python-can HAL
# ---------------------------------------------------------------------------------------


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

    def close(self) -> None:
        """Shut the python-can bus down."""
        self.bus.shutdown()


# ---------------------------------------------------------------------------------------
# CAN: socketcand hub
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class HubFrame:
    """One frame relayed by the hub."""

    t_us: int  # [µs] hub time stamped on the frame (end of frame when paced)
    channel: str
    sender: str  # client "host:port"
    arbitration_id: int
    extended: bool
    data: bytes
    receivers: int  # clients it was queued to


@dataclass(frozen=True, slots=True)
class HubStats:
    """Counters of a :class:`SocketcandHub`."""

    frames: int  # frames relayed
    payload_bytes: int  # [B] data bytes relayed
    bits: int  # [bit] worst-case bus bits of the relayed frames
    clients: int  # clients connected now
    bad_commands: int  # malformed or unknown commands received
    dropped_slow_client: int  # frame copies dropped because a client did not read
    per_client_frames: dict[str, int] = field(default_factory=dict)  # frames sent by each


@dataclass(eq=False)
class _HubClient:
    sock: socket.socket
    name: str
    state: str = "hello"  # hello → opened → raw
    channel: str = ""
    inbuf: str = ""
    outbuf: bytearray = field(default_factory=bytearray)
    raw_since: float = 0.0  # [s] monotonic time rawmode was acknowledged
    held: list[bytes] = field(default_factory=list)  # frames held during the grace period
    sent_frames: int = 0


@dataclass(slots=True)
class _HubPending:
    seq: int
    client: _HubClient
    arbitration_id: int
    extended: bool
    data: bytes


@dataclass(slots=True)
class _ChannelBus:
    pending: list[_HubPending] = field(default_factory=list)
    on_bus: _HubPending | None = None
    busy_until_ns: int = 0  # [ns] monotonic end of the frame on the bus


class SocketcandHub:
    """A socketcand-protocol server on 127.0.0.1 that is itself the CAN bus.

    Protocol (socketcand "rawmode", as python-can's client speaks it): the hub greets
    ``< hi >``; ``< open CHANNEL >`` → ``< ok >`` (or ``< error … >`` for a channel it
    does not serve); ``< rawmode >`` → ``< ok >``; then ``< send ID DLC B0 … >`` puts a
    frame on the bus and every other raw client of the channel receives
    ``< frame ID SECS.USECS DATAHEX >``. ``< echo >`` is answered with ``< echo >``.

    Bus behaviour: the frames read in one pass are relayed lowest identifier first;
    with ``bitrate`` set, frames are also paced in real time (one frame on the bus at a
    time, each for its worst-case length, lowest pending identifier next). The stamp is
    ``clock.micros()`` at relay if a clock is given, else µs since the hub started
    (monotonic): the frame's end of frame when paced, the relay time when not.

    python-can's client compares its handshake replies byte for byte, so a frame must
    not follow ``< ok >`` into the same read: frames for a client that just entered
    raw mode are held for ``raw_grace_s`` and then sent. A client that stops reading
    gets frames dropped (counted) past ``max_backlog_bytes``. One thread per hub.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        channels: Iterable[str] = ("can0",),
        bitrate: int | None = None,
        clock: Clock | None = None,
        raw_grace_s: float = 0.05,
        max_backlog_bytes: int = 256 * 1024,
        log_frames: bool = True,
        on_frame: Callable[[HubFrame], None] | None = None,
    ) -> None:
        self.channels = frozenset(channels)
        if not self.channels or not all(isinstance(c, str) and c for c in self.channels):
            raise LinkConfigError(f"channels = {channels!r} is not allowed: non-empty names")
        if bitrate is not None and (isinstance(bitrate, bool) or bitrate <= 0):
            raise LinkConfigError(f"bitrate = {bitrate!r} is not allowed: None or > 0")
        self.bitrate = bitrate
        self._clock = clock
        self._grace = raw_grace_s
        self._max_backlog = max_backlog_bytes
        self._log_frames = log_frames
        self._on_frame = on_frame
        self._listener = socket.create_server((host, port))
        self._listener.setblocking(False)
        self.address: tuple[str, int] = self._listener.getsockname()[:2]
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._sel = selectors.DefaultSelector()
        self._clients: dict[socket.socket, _HubClient] = {}
        self._buses = {c: _ChannelBus() for c in self.channels}
        self._lock = threading.Lock()
        self._log: deque[HubFrame] = deque()
        self._frames = 0
        self._payload = 0
        self._bits = 0
        self._bad = 0
        self._dropped_slow = 0
        self._per_client: dict[str, int] = {}
        self._seq = 0
        self._t0_ns = time.monotonic_ns()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None

    # -- lifecycle ----------------------------------------------------------------------
    @property
    def host(self) -> str:
        """Address the hub listens on."""
        return self.address[0]

    @property
    def port(self) -> int:
        """TCP port the hub listens on (ephemeral unless given)."""
        return self.address[1]

    def start(self) -> Self:
        """Start the hub thread."""
        if self._thread is not None:
            raise LinkError("socketcand hub already started")
        self._sel.register(self._listener, selectors.EVENT_READ, "listen")
        self._sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        self._thread = threading.Thread(target=self._run, name="socketcand-hub", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close every connection (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            self._stop.set()
            with contextlib.suppress(OSError):
                self._wake_w.send(b"x")
            self._thread.join(timeout=5.0)
        for client in list(self._clients.values()):
            self._drop_client(client)
        for s in (self._listener, self._wake_r, self._wake_w):
            s.close()
        self._sel.close()
        if self._error is not None:
            raise LinkError(f"socketcand hub thread failed: {self._error}") from self._error

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # -- observation --------------------------------------------------------------------
    def stats(self) -> HubStats:
        """Snapshot of the counters (thread-safe)."""
        with self._lock:
            return HubStats(
                self._frames,
                self._payload,
                self._bits,
                len(self._clients),
                self._bad,
                self._dropped_slow,
                dict(self._per_client),
            )

    def drain_log(self) -> list[HubFrame]:
        """Frames relayed since the last call (thread-safe)."""
        with self._lock:
            out = list(self._log)
            self._log.clear()
        return out

    def raw_clients(self, channel: str = "can0") -> int:
        """Clients in raw mode on ``channel`` (to wait for peers before sending)."""
        with self._lock:
            return sum(
                1 for c in self._clients.values() if c.state == "raw" and c.channel == channel
            )

    # -- thread -------------------------------------------------------------------------
    def _now_us(self) -> int:
        if self._clock is not None:
            return self._clock.micros()
        return (time.monotonic_ns() - self._t0_ns) // 1000

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                for key, events in self._sel.select(self._timeout()):
                    if key.data == "listen":
                        self._accept()
                    elif key.data == "wake":
                        with contextlib.suppress(BlockingIOError):
                            self._wake_r.recv(64)
                    else:
                        client: _HubClient = key.data
                        if events & selectors.EVENT_READ:
                            self._on_readable(client)
                        if events & selectors.EVENT_WRITE and client.sock in self._clients:
                            self._flush(client)
                self._run_buses()
                self._release_held()
        except BaseException as exc:  # surfaced by stop(), never lost
            self._error = exc

    def _timeout(self) -> float | None:
        now = time.monotonic()
        deadlines = [c.raw_since + self._grace for c in self._clients.values() if c.held]
        for bus in self._buses.values():
            if bus.on_bus is not None:
                deadlines.append(bus.busy_until_ns * 1e-9)
            elif bus.pending:
                deadlines.append(now)
        if not deadlines:
            return None
        return max(min(deadlines) - now, 0.0)

    def _accept(self) -> None:
        try:
            sock, addr = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = _HubClient(sock, f"{addr[0]}:{addr[1]}")
        with self._lock:
            self._clients[sock] = client
        self._sel.register(sock, selectors.EVENT_READ, client)
        self._queue(client, b"< hi >")

    def _drop_client(self, client: _HubClient) -> None:
        with self._lock:
            self._clients.pop(client.sock, None)
        with contextlib.suppress(KeyError, ValueError):
            self._sel.unregister(client.sock)
        client.sock.close()

    def _on_readable(self, client: _HubClient) -> None:
        try:
            data = client.sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            self._drop_client(client)
            return
        if not data:
            self._drop_client(client)
            return
        if _TCP_QUICKACK is not None:  # ACK at once: a client without TCP_NODELAY waits for it
            with contextlib.suppress(OSError):
                client.sock.setsockopt(socket.IPPROTO_TCP, _TCP_QUICKACK, 1)
        client.inbuf += data.decode("ascii", errors="replace")
        while True:
            start = client.inbuf.find("<")
            if start < 0:
                client.inbuf = ""
                break
            end = client.inbuf.find(">", start)
            if end < 0:
                client.inbuf = client.inbuf[start:]
                if len(client.inbuf) > 1024:  # no command is this long: resynchronize
                    self._bad += 1
                    client.inbuf = ""
                break
            self._command(client, client.inbuf[start + 1 : end].split())
            client.inbuf = client.inbuf[end + 1 :]

    def _command(self, client: _HubClient, tokens: list[str]) -> None:
        if not tokens:
            self._bad += 1
            return
        verb = tokens[0]
        if verb == "echo":
            self._queue(client, b"< echo >")
        elif verb == "open" and client.state == "hello" and len(tokens) == 2:
            if tokens[1] in self.channels:
                client.channel = tokens[1]
                client.state = "opened"
                self._queue(client, b"< ok >")
            else:
                self._queue(client, b"< error could not open bus >")
        elif verb == "rawmode" and client.state == "opened":
            client.state = "raw"
            client.raw_since = time.monotonic()
            self._queue(client, b"< ok >")
        elif verb == "send" and client.state == "raw":
            self._on_send(client, tokens[1:])
        else:
            self._bad += 1

    def _on_send(self, client: _HubClient, args: list[str]) -> None:
        try:
            can_id = int(args[0], 16)
            dlc = int(args[1], 16)
            data = bytes(int(b, 16) for b in args[2:])
        except (IndexError, ValueError):
            self._bad += 1
            return
        extended = len(args[0]) > 3
        limit = CAN_MAX_EXT_ID if extended else CAN_MAX_STD_ID
        if not 0 <= can_id <= limit or not 0 <= dlc <= CAN_MAX_DLC or len(data) != dlc:
            self._bad += 1
            return
        bus = self._buses[client.channel]
        bus.pending.append(_HubPending(self._seq, client, can_id, extended, data))
        self._seq += 1

    def _run_buses(self) -> None:
        now_ns = time.monotonic_ns()
        for channel, bus in self._buses.items():
            if self.bitrate is None:
                bus.pending.sort(key=lambda p: (p.arbitration_id, p.seq))
                for p in bus.pending:
                    self._relay(channel, p)
                bus.pending.clear()
                continue
            while True:
                if bus.on_bus is not None:
                    if now_ns < bus.busy_until_ns:
                        break
                    # Stamped with its end of frame, not with when this thread woke up.
                    self._relay(channel, bus.on_bus, bus.busy_until_ns)
                    bus.on_bus = None
                if not bus.pending:
                    break
                win = min(bus.pending, key=lambda p: (p.arbitration_id, p.seq))
                bus.pending.remove(win)
                start_ns = max(now_ns, bus.busy_until_ns)
                bus.on_bus = win
                bus.busy_until_ns = start_ns + can_frame_time_ns(
                    len(win.data), self.bitrate, win.extended
                )

    def _relay(self, channel: str, p: _HubPending, end_ns: int | None = None) -> None:
        if end_ns is not None and self._clock is None:
            t_us = (end_ns - self._t0_ns) // 1000
        else:
            t_us = self._now_us()
        id_text = f"{p.arbitration_id:08X}" if p.extended else f"{p.arbitration_id:03X}"
        stamp = f"{t_us // 1_000_000}.{t_us % 1_000_000:06d}"  # SECS.USECS
        # Data as one hex run, and an empty field for DLC 0: python-can splits on spaces.
        payload = f"< frame {id_text} {stamp} {p.data.hex().upper()} >".encode("ascii")
        now = time.monotonic()
        receivers = 0
        for client in list(self._clients.values()):
            if client is p.client or client.state != "raw" or client.channel != channel:
                continue
            receivers += 1
            if client.held or now < client.raw_since + self._grace:
                client.held.append(payload)
            else:
                self._queue(client, payload)
        record = HubFrame(
            t_us, channel, p.client.name, p.arbitration_id, p.extended, p.data, receivers
        )
        with self._lock:
            self._frames += 1
            self._payload += len(p.data)
            self._bits += can_frame_bits(len(p.data), p.extended)
            self._per_client[p.client.name] = self._per_client.get(p.client.name, 0) + 1
            if self._log_frames:
                self._log.append(record)
        p.client.sent_frames += 1
        if self._on_frame is not None:
            self._on_frame(record)

    def _release_held(self) -> None:
        now = time.monotonic()
        for client in list(self._clients.values()):
            if client.held and now >= client.raw_since + self._grace:
                held, client.held = client.held, []
                for payload in held:
                    self._queue(client, payload)

    def _queue(self, client: _HubClient, payload: bytes) -> None:
        if len(client.outbuf) + len(payload) > self._max_backlog:
            with self._lock:
                self._dropped_slow += 1
            return
        client.outbuf += payload
        self._flush(client)

    def _flush(self, client: _HubClient) -> None:
        if client.sock not in self._clients:
            return
        try:
            n = client.sock.send(client.outbuf) if client.outbuf else 0
        except BlockingIOError:
            n = 0
        except OSError:
            self._drop_client(client)
            return
        del client.outbuf[:n]
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if client.outbuf else 0)
        self._sel.modify(client.sock, events, client)


# ---------------------------------------------------------------------------------------
# Backend registry
# ---------------------------------------------------------------------------------------


def _serial_emulated(*, pair: UartPair, end: str) -> SerialPort:
    if end not in ("a", "b"):
        raise BackendError(f"emulated serial end = {end!r} is not allowed: 'a' or 'b'")
    return pair.a if end == "a" else pair.b


def _serial_pty(
    *,
    path: str | None = None,
    pair: PtySerialPair | None = None,
    end: str = "master",
    write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S,
) -> SerialPort:
    if (path is None) == (pair is None):
        raise BackendError("pty serial needs exactly one of path= (a pty slave) or pair=")
    if path is not None:
        if not os.path.exists(path):
            raise LinkError(f"pty path {path!r} does not exist")
        return PySerialPort(path, write_timeout_s=write_timeout_s)
    assert pair is not None
    if end == "master":
        return pair.master
    if end == "slave" and pair.slave is not None:
        return pair.slave
    raise BackendError(
        f"pty serial end = {end!r} is not allowed: 'master', or 'slave' when the pair "
        "opened its slave"
    )


def _serial_device(
    *,
    url: str,
    baudrate: int = 115200,
    write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S,
) -> SerialPort:
    return PySerialPort(url, baudrate=baudrate, write_timeout_s=write_timeout_s)


def _can_emulated(
    *,
    bus: EmulatedCanBus,
    node: str,
    rx_fifo_frames: int = DEFAULT_CAN_RX_FIFO,
    tx_mailboxes: int = BXCAN_TX_MAILBOXES,
    filters: Iterable[CanFilter | tuple[int, int]] | None = None,
) -> CanPort:
    return bus.attach(node, rx_fifo_frames, tx_mailboxes, filters)


def _can_socketcand(
    *, port: int, host: str = "127.0.0.1", channel: str = "can0", clock: Clock | None = None
) -> CanPort:
    # tcp_tune sets TCP_NODELAY on the client: without it Nagle + delayed ACK hold every
    # second frame ~40 ms.
    return PythonCanPort.open(
        "socketcand", channel, clock=clock, host=host, port=port, tcp_tune=True
    )


def _can_socketcan(*, channel: str = "can0", clock: Clock | None = None) -> CanPort:
    return PythonCanPort.open("socketcan", channel, clock=clock)


SERIAL_BACKENDS: Mapping[str, Callable[..., SerialPort]] = MappingProxyType(
    {"emulated": _serial_emulated, "pty": _serial_pty, "device": _serial_device}
)
CAN_BACKENDS: Mapping[str, Callable[..., CanPort]] = MappingProxyType(
    {"emulated": _can_emulated, "socketcand": _can_socketcand, "socketcan": _can_socketcan}
)


def _open(kind: str, registry: Mapping[str, Callable[..., Any]], backend: str, options: Any) -> Any:
    factory = registry.get(backend)
    if factory is None:
        raise BackendError(
            f"{kind} backend {backend!r} is not known: choose one of {', '.join(registry)}"
        )
    sig = inspect.signature(factory)
    try:
        sig.bind(**options)
    except TypeError as exc:
        allowed = ", ".join(
            f"{p.name}{'' if p.default is inspect.Parameter.empty else '=…'}"
            for p in sig.parameters.values()
        )
        raise BackendError(
            f"{kind} backend {backend!r} options {sorted(options)} are not allowed ({exc}): "
            f"it takes {allowed}"
        ) from exc
    return factory(**options)


def open_serial(backend: str, **options: Any) -> SerialPort:
    """Open a serial HAL port by backend name (see :data:`SERIAL_BACKENDS`).

    - ``emulated``: ``pair`` (:class:`~hil_bridge.links.UartPair`), ``end`` ('a' | 'b').
    - ``pty``: ``path`` of a pty slave (opened through pyserial), or ``pair``
      (:class:`PtySerialPair`) and ``end`` ('master' | 'slave').
    - ``device``: ``url`` (``/dev/ttyUSB0``, ``loop://``, …) and ``baudrate``.
    """
    port: SerialPort = _open("serial", SERIAL_BACKENDS, backend, options)
    return port


def open_can(backend: str, **options: Any) -> CanPort:
    """Open a CAN HAL port by backend name (see :data:`CAN_BACKENDS`).

    - ``emulated``: ``bus`` (:class:`~hil_bridge.links.EmulatedCanBus`), ``node`` name,
      ``rx_fifo_frames``, ``tx_mailboxes``, ``filters``.
    - ``socketcand``: ``port``, ``host`` (127.0.0.1), ``channel`` (can0), ``clock``.
    - ``socketcan``: ``channel`` (can0), ``clock`` (a real SocketCAN interface).
    """
    port: CanPort = _open("CAN", CAN_BACKENDS, backend, options)
    return port
