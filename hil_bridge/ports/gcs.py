"""A MAVLink endpoint on localhost for a ground station (the Jetson's GCS link).

The Jetson forwards the STM32's telemetry frames to it verbatim and passes the frames a
ground station sends (COMMAND_LONG arm/disarm, mode) on to the STM32, which applies its
signing policy to them: with signing on, an unsigned command from the ground station is
refused and counted, a command signed with the link key is accepted.

Addresses, as MAVProxy and ``mavutil`` spell them:

- ``udpout:127.0.0.1:14550``: send to a ground station listening there (QGroundControl and
  ``mavutil.mavlink_connection("udpin:127.0.0.1:14550")`` listen); its replies come back
  to our socket.
- ``udpin:127.0.0.1:14551``: listen; telemetry goes to the last address heard from.
- ``tcpin:127.0.0.1:5760``: a TCP server; every connected client gets the telemetry.

Only loopback addresses are accepted: this endpoint is for watching a run on this machine.
Sockets are non-blocking: ``forward`` never waits (a frame that does not fit is dropped
and counted) and ``poll`` returns what has arrived.

Failure injection (as PX4's ``failure`` command and SITL): with ``on_inject_failure`` set,
a COMMAND_LONG MAV_CMD_INJECT_FAILURE (param1 failure unit, param2 failure type, param3
instance) from the ground station is taken out of the stream — it is for the emulator,
not the robot — handed to that handler, which applies the catalogue fault it names, and
answered here with COMMAND_ACK: ACCEPTED, or UNSUPPORTED for what the catalogue lacks.
MAVProxy's ``long INJECT_FAILURE 4 1 0`` (GPS off) or ``mavutil``'s ``command_long_send``
send it. The ACK comes from the system and component the command targeted.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from hil_bridge.errors import LinkError

__all__ = ["GcsEndpoint", "GcsStats", "InjectFailure"]

MAX_DATAGRAM = 65_535  # [B]
MAGIC_V2 = 0xFD  # MAVLink 2 start-of-frame
HEADER_LEN, CRC_LEN, SIGNATURE_LEN = 10, 2, 13  # [B]
COMMAND_LONG_ID = int(mavlink2.MAVLink_command_long_message.id)  # 76
# (failure unit, failure type, instance) → MAV_RESULT
InjectFailure = Callable[[int, int, int], int]


@dataclass
class GcsStats:
    """Traffic through the endpoint."""

    frames_out: int = 0
    bytes_out: int = 0
    bytes_in: int = 0
    dropped_out: int = 0
    clients: int = 0
    injections: int = 0  # MAV_CMD_INJECT_FAILURE commands answered


def _parse(url: str) -> tuple[str, str, int]:
    try:
        kind, host, port_s = url.split(":")
        port = int(port_s)
    except ValueError as exc:
        raise LinkError(
            f"ground-station endpoint {url!r} is not allowed: expected udpout:HOST:PORT, "
            "udpin:HOST:PORT or tcpin:HOST:PORT"
        ) from exc
    if kind not in ("udpout", "udpin", "tcpin"):
        raise LinkError(
            f"ground-station endpoint kind {kind!r} is not allowed: udpout, udpin or tcpin"
        )
    try:
        loopback = ipaddress.ip_address(host if host != "localhost" else "127.0.0.1").is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise LinkError(
            f"ground-station host {host!r} is not allowed: a loopback address "
            "(127.0.0.1, localhost or ::1)"
        )
    if not 0 <= port <= 65_535:
        raise LinkError(f"ground-station port {port} is not allowed: 0..65535")
    return kind, host, port


class GcsEndpoint:
    """One ground-station endpoint (see the module doc for the address forms)."""

    def __init__(self, url: str) -> None:
        self.kind, host, port = _parse(url)
        self.stats = GcsStats()
        self.on_inject_failure: InjectFailure | None = None
        self._mav = mavlink2.MAVLink(None)  # decodes the commands, packs the acks
        self._peer: tuple[str, int] | None = None
        self._clients: list[socket.socket] = []
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        if self.kind == "tcpin":
            self._sock = socket.socket(family, socket.SOCK_STREAM)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((host, port))
            self._sock.listen(4)
        else:
            self._sock = socket.socket(family, socket.SOCK_DGRAM)
            if self.kind == "udpin":
                self._sock.bind((host, port))
            else:
                self._sock.bind((host, 0))
                self._peer = (host, port)
        self._sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        """The local (host, port) this endpoint is bound to."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def forward(self, frames: bytes) -> None:
        """Send telemetry bytes (whole MAVLink frames) to the ground station, never blocking."""
        if not frames:
            return
        if self.kind == "tcpin":
            self._accept()
            for client in list(self._clients):
                try:
                    sent = client.send(frames)
                except BlockingIOError:
                    sent = 0
                except OSError:
                    self._drop_client(client)
                    continue
                if sent < len(frames):
                    self.stats.dropped_out += len(frames) - sent
                self.stats.bytes_out += sent
        elif self._peer is not None:
            try:
                self._sock.sendto(frames, self._peer)
                self.stats.bytes_out += len(frames)
            except (BlockingIOError, ConnectionRefusedError):
                self.stats.dropped_out += len(frames)
        self.stats.frames_out += 1

    def poll(self) -> bytes:
        """Bytes received from the ground station since the last call."""
        chunks: list[bytes] = []
        if self.kind == "tcpin":
            self._accept()
            for client in list(self._clients):
                while True:
                    try:
                        data = client.recv(MAX_DATAGRAM)
                    except BlockingIOError:
                        break
                    except OSError:
                        self._drop_client(client)
                        break
                    if not data:
                        self._drop_client(client)
                        break
                    chunks.append(data)
        else:
            while True:
                try:
                    data, addr = self._sock.recvfrom(MAX_DATAGRAM)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                chunks.append(data)
                if self.kind == "udpin":
                    self._peer = (str(addr[0]), int(addr[1]))
        out = b"".join(chunks)
        self.stats.bytes_in += len(out)
        if out and self.on_inject_failure is not None:
            out = self._intercept(out, self.on_inject_failure)
        return out

    def _intercept(self, data: bytes, handler: InjectFailure) -> bytes:
        """``data`` without its MAV_CMD_INJECT_FAILURE frames, each handled and acked."""
        kept = bytearray()
        pos, n = 0, len(data)
        while (i := data.find(MAGIC_V2, pos)) >= 0 and n - i >= HEADER_LEN:
            signed = data[i + 2] & mavlink2.MAVLINK_IFLAG_SIGNED
            end = i + HEADER_LEN + data[i + 1] + CRC_LEN + (SIGNATURE_LEN if signed else 0)
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            cmd = self._command(data[i:end]) if msgid == COMMAND_LONG_ID and end <= n else None
            if cmd is None or cmd.command != mavlink2.MAV_CMD_INJECT_FAILURE:
                kept += data[pos : i + 1]  # not ours: passed on byte for byte
                pos = i + 1
                continue
            kept += data[pos:i]
            pos = end
            self.stats.injections += 1
            unit, ftype, instance = (round(v) for v in (cmd.param1, cmd.param2, cmd.param3))
            self._ack(cmd, handler(unit, ftype, instance), data[i + 5], data[i + 6])
        kept += data[pos:]
        return bytes(kept)

    def _command(self, frame: bytes) -> mavlink2.MAVLink_command_long_message | None:
        try:
            msg = self._mav.decode(bytearray(frame))
        except (mavlink2.MAVError, ValueError, IndexError):
            return None  # not a whole valid frame: not a command for us
        return msg if isinstance(msg, mavlink2.MAVLink_command_long_message) else None

    def _ack(
        self, cmd: mavlink2.MAVLink_command_long_message, result: int, sysid: int, compid: int
    ) -> None:
        """COMMAND_ACK to the sender, from the system and component it addressed."""
        self._mav.srcSystem = cmd.target_system or 1
        self._mav.srcComponent = cmd.target_component or 1
        ack = mavlink2.MAVLink_command_ack_message(
            cmd.command, result, 0, 0, target_system=sysid, target_component=compid
        )
        self.forward(bytes(ack.pack(self._mav)))

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._sock.accept()
            except BlockingIOError:
                return
            client.setblocking(False)
            self._clients.append(client)
            self.stats.clients = len(self._clients)

    def _drop_client(self, client: socket.socket) -> None:
        client.close()
        self._clients.remove(client)
        self.stats.clients = len(self._clients)

    def close(self) -> None:
        """Close every socket."""
        for client in self._clients:
            client.close()
        self._clients.clear()
        self._sock.close()
