"""MAVLink telemetry log (``run.tlog``) and candump log (``run.log``) of a run."""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterable
from typing import Any

from hil_bridge.closing import ClosesOnExit

__all__ = ["CandumpWriter", "TlogWriter"]


def _logformats() -> Any:
    # Imported on first use: the log-format codecs are not needed to record MCAP.
    return importlib.import_module("protocols.logformats")


class TlogWriter(ClosesOnExit):
    """MAVLink telemetry log: each record is an 8-byte big-endian µs time + the raw frame.

    The record layout comes from ``protocols.logformats.tlog_record`` (imported when the
    writer is created). ``mavutil.mavlink_connection(path)`` reads the file back.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self._record: Callable[[int, bytes], bytes] = _logformats().tlog_record
        self.path = os.fspath(path)
        self._file = open(self.path, "wb")  # noqa: SIM115  # closed by close()/__exit__
        self.records = 0

    def write(self, t_us: int, frame: bytes) -> None:
        """Append one MAVLink frame received/sent at simulated time ``t_us`` [µs]."""
        self._file.write(self._record(t_us, frame))
        self.records += 1

    def close(self) -> None:
        """Flush and close the file. Idempotent."""
        self._file.close()


class CandumpWriter(ClosesOnExit):
    """candump ``.log`` file (``(secs.usecs) can0 123#DEADBEEF``) of a run, simulated time.

    Lines come from ``protocols.logformats.candump_line`` (imported when the writer is
    created); ``can.LogReader`` and ``cantools decode`` read the file back.
    """

    def __init__(self, path: str | os.PathLike[str], channel: str = "can0") -> None:
        self._line: Callable[[int, str, int, bytes], str] = _logformats().candump_line
        self.path = os.fspath(path)
        self.channel = channel
        self._file = open(self.path, "w", encoding="ascii", newline="\n")  # noqa: SIM115
        self.lines = 0

    def write(self, t_us: int, arbitration_id: int, data: bytes) -> None:
        """Append one frame seen on the bus at simulated time ``t_us`` [µs]."""
        line = self._line(t_us, self.channel, arbitration_id, data)
        self._file.write(line if line.endswith("\n") else line + "\n")
        self.lines += 1

    def write_frames(self, frames: Iterable[tuple[int, int, bytes]]) -> None:
        """Append frames ``(t_us, arbitration_id, data)`` seen on the bus, in order: the
        lines :meth:`write` writes, standard ids formatted here in one go."""
        out = []
        channel = self.channel
        if not channel or any(c.isspace() for c in channel):
            self._line(0, channel, 0, b"")  # raises: the channel is not allowed
        line = self._line
        for t_us, arbitration_id, data in frames:
            if t_us >= 0 and 0 <= arbitration_id <= 0x7FF and len(data) <= 8:
                sec, usec = divmod(t_us, 1_000_000)
                payload = data.hex().upper()
                out.append(f"({sec}.{usec:06d}) {channel} {arbitration_id:03X}#{payload}\n")
            else:  # an extended id, or a value candump_line refuses
                text = line(t_us, channel, arbitration_id, data)
                out.append(text if text.endswith("\n") else text + "\n")
        self._file.write("".join(out))
        self.lines += len(out)

    def close(self) -> None:
        """Flush and close the file. Idempotent."""
        self._file.close()
