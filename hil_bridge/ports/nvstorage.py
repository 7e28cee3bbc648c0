"""Persistent storage of the nodes (:class:`~firmware_py.stm32.hal.NvStorage`): in memory or
in a directory.

- :class:`MemoryNvStorage`: the records live as long as the object. Handed to a node that
  resets (a brown-out, a restart) it is the flash that survives the reset; a fresh one per
  run makes every run a first boot.
- :class:`FileNvStorage`: one JSON file per node in a directory (``--state DIR``), written
  through a temporary file and an atomic rename, so a run can start from what an earlier
  run left: the next session of the same robot.

Neither reads a clock; what is stored, and when, is the node's business.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from firmware_py.stm32.hal import NvStorage
from hil_bridge.errors import StateError
from protocols.signing_time import STORAGE_KEY, SigningClock, decode_stored, encode_stored

__all__ = ["FileNvStorage", "MemoryNvStorage", "StoredSigningTime", "state_file"]

STATE_SUFFIX = ".json"
_FORMAT = "tasr-fil node storage 1"  # the files' format tag


class MemoryNvStorage(NvStorage):
    """Records in a dict; ``writes`` counts the writes (flash wear)."""

    def __init__(self, records: dict[str, bytes] | None = None) -> None:
        self._records: dict[str, bytes] = dict(records or {})
        self.writes = 0

    def read(self, key: str) -> bytes | None:
        """The record under ``key``, or None."""
        return self._records.get(key)

    def write(self, key: str, value: bytes) -> None:
        """Store ``value`` under ``key``."""
        self._records[key] = bytes(value)
        self.writes += 1

    def snapshot(self) -> dict[str, bytes]:
        """Every record (a copy)."""
        return dict(self._records)


def state_file(directory: Path, node: str) -> Path:
    """The file holding ``node``'s records in a state directory."""
    return directory / f"{node}{STATE_SUFFIX}"


class FileNvStorage(MemoryNvStorage):
    """Records of node ``node`` in ``directory``/``node``.json, read when opened and written
    on every :meth:`write` (atomically). The directory is created when missing."""

    def __init__(self, directory: Path, node: str) -> None:
        self.path = state_file(Path(directory), node)
        super().__init__(self._load())

    def _load(self) -> dict[str, bytes]:
        if not self.path.exists():
            return {}
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
                raise ValueError(f"no 'format': {_FORMAT!r}")
            records = doc["records"]
            return {str(k): bytes.fromhex(v) for k, v in records.items()}
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as e:
            raise StateError(
                f"state file {str(self.path)!r} is not allowed: a node storage file written by "
                f"tasr-fil ({e}); remove it to start that node afresh"
            ) from e

    def write(self, key: str, value: bytes) -> None:
        """Store ``value`` under ``key`` and write the file."""
        super().write(key, value)
        records = {k: v.hex() for k, v in sorted(self.snapshot().items())}
        doc = {"format": _FORMAT, "records": records}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(STATE_SUFFIX + ".tmp")
            tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as e:
            raise StateError(
                f"state file {str(self.path)!r} cannot be written ({e.strerror}): a writable "
                "directory for --state"
            ) from e


NV_WRITE_PERIOD_US = 10_000_000  # [µs] a node stores its signing time this often (≤ 1 min)


class StoredSigningTime:
    """The signing time of an emulated node (the actuator node's) kept in its storage, as
    the firmware keeps the STM32's: read at boot (:meth:`boot_clock`), written every
    ``NV_WRITE_PERIOD_US`` (:meth:`tick`) and at an orderly stop (:meth:`store`)."""

    def __init__(self, nv: NvStorage) -> None:
        self.nv = nv
        self.clock: SigningClock | None = None
        self._stored_us = 0

    def boot_clock(self, rtc_at_zero: int, boot_us: int = 0) -> SigningClock:
        """The node's clock at boot: its RTC, never behind what the storage holds."""
        stored = decode_stored(self.nv.read(STORAGE_KEY))
        self.clock = SigningClock(rtc_at_zero, stored=stored, boot_us=boot_us)
        self._stored_us = boot_us
        return self.clock

    def tick(self, t_us: int) -> None:
        """Store the signing time when the write period has passed."""
        if t_us - self._stored_us >= NV_WRITE_PERIOD_US:
            self.store(t_us)

    def store(self, t_us: int) -> None:
        """Store the signing time now."""
        if self.clock is not None:
            self.nv.write(STORAGE_KEY, encode_stored(self.clock.stored_value(t_us)))
            self._stored_us = t_us
