"""The entry point of a real-time process: config → ready → go → done → close."""

from __future__ import annotations

import contextlib
import logging
import signal
import traceback
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from hil_bridge.config import Config
from hil_bridge.errors import RealtimeError
from hil_bridge.processes.plan import LinkPlan
from hil_bridge.processes.sides import FirmwareSide, WorldSide

if TYPE_CHECKING:
    from hil_bridge.processes.qemu_side import QemuSide

FIRMWARE = "firmware"
WORLD = "world"
READY_TIMEOUT_S = 60.0  # [s] spawn, imports and opening the ports, on a loaded machine
CLOSE_TIMEOUT_S = 120.0  # [s] a finished process keeps its links open this long for the rest


def _recv(conn: Connection, timeout_s: float) -> tuple[Any, ...]:
    if not conn.poll(timeout_s):
        raise RealtimeError(f"no word from the coordinator within {timeout_s:g} s")
    msg: tuple[Any, ...] = conn.recv()
    return msg


def _quiet_partial_reads(record: logging.LogRecord) -> bool:
    # python-can's socketcand client warns whenever one recv() ends inside a frame, which
    # is routine on a busy bus; its other warnings stay
    return not record.getMessage().startswith("Got incomplete message")


def child_main(conn: Connection, role: str, scn: Config, plan: LinkPlan) -> None:
    """Entry point of a real-time process: config → ready → go → done → close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the coordinator stops us
    logging.getLogger("can.interfaces.socketcand.socketcand").addFilter(_quiet_partial_reads)
    side: FirmwareSide | WorldSide | QemuSide | None = None
    try:
        msg = _recv(conn, READY_TIMEOUT_S)
        if msg[0] != "config":
            return
        if role == FIRMWARE and scn.firmware == "qemu":
            from hil_bridge.processes.qemu_side import QemuSide  # noqa: PLC0415  # on use only

            side = QemuSide(scn, plan, **msg[1])
        elif role == FIRMWARE:
            side = FirmwareSide(scn, plan, **msg[1])
        else:
            side = WorldSide(scn, plan, **msg[1])
        conn.send(("ready", side.ready_info()))
        msg = _recv(conn, READY_TIMEOUT_S)
        if msg[0] != "go":
            return
        report = side.run(conn, **msg[1])
        if report is None:
            return
        conn.send(("done", report))
        _recv(conn, CLOSE_TIMEOUT_S)  # "close": the other process is done with the links
    except BaseException as exc:
        with contextlib.suppress(OSError, ValueError):
            conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        raise SystemExit(1) from None
    finally:
        if side is not None:
            side.close()
        conn.close()
