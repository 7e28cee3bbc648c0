"""The results table: a Parquet dataset written as the rows come in.

``DIR/results.parquet/`` is a folder of Parquet files (``part-000001.parquet`` ...), each a
batch of finished rows, written to a hidden temporary name and renamed into place, so a
file is either whole or absent: a campaign stopped at any point keeps every row that was
flushed (a batch is flushed at most :data:`FLUSH_INTERVAL_S` after its first row, and on
every stop; a part costs about 10 ms of the client's CPU whatever its size, so rows are
batched). When a campaign completes, its parts are merged into one file (from the rows in
memory, reading back only the parts of earlier sessions), which
``pyarrow.parquet.read_table(DIR / "results.parquet")``, pandas or polars read as is; while
it has several parts, :func:`read_arrow` unifies their columns.

A config hash appears once: reading keeps the first ``ok`` or ``error`` row of each hash
(a ``lost`` row only while there is no other), so an interrupted merge or a repeated
flush never shows a row twice. One campaign writes a folder at a time (a lock file).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from hil_bridge.errors import CampaignError

RESULTS = "results.parquet"
LOCK = ".campaign.lock"
PART_RE = re.compile(r"part-(\d{6,})\.parquet")
FLUSH_INTERVAL_S = 2.0  # [s] a finished row waits at most this long to be written
FLUSH_ROWS = 500  # rows: a batch this large is written at once
COMPRESSION = "zstd"


def _column(values: list[Any]) -> pa.Array:
    """One column; values of mixed kinds (a number here, a text there) become JSON text."""
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, OverflowError):
        return pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())


def to_arrow(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """Rows (dicts) as an Arrow table over the union of their keys, in first-seen order."""
    names = list(dict.fromkeys(k for r in rows for k in r))
    return pa.table({n: _column([r.get(n) for r in rows]) for n in names})


def _rank(row: Mapping[str, Any]) -> int:
    return 1 if row.get("status") == "lost" else 0


def dedupe(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per config hash: the first ok/error row, else the first lost one."""
    best: dict[str, dict[str, Any]] = {}
    for r in rows:
        h = r.get("config_hash")
        if not isinstance(h, str):
            continue
        if h not in best or _rank(r) < _rank(best[h]):
            best[h] = r
    return sorted(best.values(), key=lambda r: (int(r.get("row") or 0), str(r["config_hash"])))


def _seq(part: Path) -> int:
    m = PART_RE.fullmatch(part.name)
    return int(m.group(1)) if m else 0


def _parts(path: Path) -> list[Path]:
    """The table's part files, in the order they were written."""
    if not path.is_dir():
        return []
    return sorted((p for p in path.iterdir() if PART_RE.fullmatch(p.name)), key=_seq)


def read(out: Path) -> list[dict[str, Any]]:
    """Every row of the table in ``out`` (one per config hash, in row order; every row with
    every column, null where its part lacks it); [] when there is none."""
    rows = [r for part in _parts(out / RESULTS) for r in _read_part(part)]
    return _same_columns(dedupe(rows))


def _read_part(part: Path) -> list[dict[str, Any]]:
    try:
        return pq.read_table(part).to_pylist()  # type: ignore[no-any-return]
    except (OSError, pa.ArrowInvalid) as exc:
        raise CampaignError(f"{part}: not a readable Parquet file ({exc})") from exc


def _same_columns(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    names = list(dict.fromkeys(k for r in rows for k in r))
    return [{n: r.get(n) for n in names} for r in rows]


def read_arrow(out: Path) -> pa.Table:
    """The table in ``out`` as one Arrow table (the parts' columns unified)."""
    return to_arrow(read(out))


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock file for a campaign; refuse a folder another live process holds."""
    lock = out / LOCK
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _holder(lock)
            if holder is not None and _alive(holder):
                raise CampaignError(
                    f"{out} is in use by another campaign (process {holder}); wait for it or "
                    "choose another --out"
                ) from None
            lock.unlink(missing_ok=True)  # left by a process that is gone
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        break
    else:
        raise CampaignError(f"{out}: cannot take the lock file {lock.name}")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _holder(lock: Path) -> int | None:
    try:
        return int(lock.read_text(encoding="utf-8").strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ResultsTable:
    """Appends rows to ``out/results.parquet/`` in batches (see the module doc)."""

    def __init__(self, out: Path, fresh: bool = False) -> None:
        self.path = out / RESULTS
        if fresh and self.path.exists():
            self._remove_parts()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CampaignError(f"cannot create {self.path}: {exc.strerror or exc}") from exc
        earlier = _parts(self.path)
        self._next = 1 + max((_seq(p) for p in earlier), default=0)
        self._earlier = {p.name for p in earlier}  # parts of earlier sessions
        self._mine: dict[str, list[dict[str, Any]]] = {}  # part name → the rows written in it
        self._buffer: list[dict[str, Any]] = []
        self._first_buffered = 0.0
        self.written = 0  # rows written by this process

    def _remove_parts(self) -> None:
        for p in self.path.iterdir():
            if PART_RE.fullmatch(p.name) or p.name.startswith(".part-"):
                p.unlink()
            elif p.is_dir():
                shutil.rmtree(p)

    def append(self, row: dict[str, Any]) -> None:
        """Buffer one finished row; write the batch when it is due."""
        if not self._buffer:
            self._first_buffered = time.monotonic()
        self._buffer.append(row)
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Write the batch if its first row has waited long enough or it is large."""
        if self._buffer and (
            len(self._buffer) >= FLUSH_ROWS
            or time.monotonic() - self._first_buffered >= FLUSH_INTERVAL_S
        ):
            self.flush()

    def flush(self) -> None:
        """Write every buffered row now, as one new part."""
        if not self._buffer:
            return
        part = self._write(self._buffer)
        self._mine[part.name] = self._buffer
        self.written += len(self._buffer)
        self._buffer = []

    def _write(self, rows: Sequence[Mapping[str, Any]]) -> Path:
        name = f"part-{self._next:06d}.parquet"
        self._next += 1
        tmp = self.path / f".{name}.tmp"
        pq.write_table(to_arrow(rows), tmp, compression=COMPRESSION)
        os.replace(tmp, self.path / name)
        return self.path / name

    def compact(self) -> None:
        """Merge every part into one (the old parts removed after the merged one is in place).

        The rows this table wrote are merged from memory; only the parts of earlier sessions
        are read back (all of them, should a part have appeared that neither wrote).
        """
        self.flush()
        parts = _parts(self.path)
        if len(parts) < 2:
            return
        rows: list[dict[str, Any]] = []
        if all(p.name in self._earlier or p.name in self._mine for p in parts):
            for p in parts:
                rows.extend(self._mine[p.name] if p.name in self._mine else _read_part(p))
            merged = _same_columns(dedupe(rows))
        else:
            merged = read(self.path.parent)
        part = self._write(merged)
        for p in parts:
            p.unlink(missing_ok=True)
        self._earlier, self._mine = set(), {part.name: merged}
