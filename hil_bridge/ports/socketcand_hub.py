"""A socketcand-protocol server on 127.0.0.1 that is itself the CAN bus.

CAN without the vcan kernel module: :class:`SocketcandHub` orders pending frames by
identifier, stamps time, counts frames and bytes and logs; python-can's stock
``socketcand`` client connects to it (:class:`~hil_bridge.ports.python_can.PythonCanPort`).
Real-time path only: the hub runs one thread and its timeouts use the monotonic wall clock.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Self

from firmware_py.stm32.hal import Clock
from hil_bridge.errors import LinkConfigError, LinkError
from hil_bridge.ports._common import CAN_MAX_EXT_ID, CAN_MAX_STD_ID
from protocols.timing import CAN_MAX_DLC, can_frame_bits, can_frame_time_ns

__all__ = ["HubFrame", "HubStats", "SocketcandHub"]

_TCP_QUICKACK: int | None = getattr(socket, "TCP_QUICKACK", None)  # Linux only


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
