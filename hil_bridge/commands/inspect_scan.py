"""Reading a run's MCAP recording front to back, as far as it is intact.

The file is read with ``mcap.stream_reader.StreamReader`` (chunk CRCs checked), so a
truncated file (a killed writer) is read up to its last intact chunk; the scenario is
rebuilt from the recording's ``scenario`` metadata. :mod:`hil_bridge.commands.inspect`
summarizes what is read, :mod:`hil_bridge.commands.replay` feeds it back to the firmware.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Collection, Iterator, Mapping
from pathlib import Path
from typing import Any

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from hil_bridge import config
from hil_bridge.config import PARAMS_BY_KEY, Config
from hil_bridge.errors import RecordingError, ScenarioError

MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first and the last 8 bytes of a finished MCAP file
SCENARIO_METADATA = "scenario"  # MCAP metadata record written by the lockstep run
TICK_TOPIC = "/tick"
TIMING_TOPIC = "/timing"
IO_TOPIC = "/stm32/io"
CAN_TOPIC = "/can/frames"
# What a truncated or damaged file raises while its records are parsed.
_DAMAGE = (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError)


def check_mcap(path: Path) -> bool:
    """Refuse a missing or non-MCAP file; True when the file is finished (ends in the magic)."""
    if not path.exists():
        raise RecordingError(f"recording {str(path)!r} does not exist: give a run.mcap file")
    if not path.is_file():
        raise RecordingError(f"recording {str(path)!r} is not a file: give a run.mcap file")
    size = path.stat().st_size
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            tail = b""
            if size >= 2 * len(MCAP_MAGIC):
                f.seek(size - len(MCAP_MAGIC))
                tail = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise RecordingError(f"cannot open recording {str(path)!r}: {exc}") from exc
    if size == 0:
        raise RecordingError(
            f"{str(path)!r} is empty, not an MCAP recording (a writer killed before its "
            "first record leaves an empty file: nothing can be recovered)"
        )
    if head != MCAP_MAGIC[: len(head)] or len(head) < len(MCAP_MAGIC):
        raise RecordingError(
            f"{str(path)!r} is not an MCAP recording: it starts with {head!r}, an MCAP file "
            f"with {MCAP_MAGIC!r}"
        )
    return tail == MCAP_MAGIC


class RecordingScan:
    """A recording read front to back, stopping at the first damaged or missing record.

    ``metadata()`` reads the metadata records (chunks skipped, not decompressed);
    ``messages(topics)`` yields ``(topic, log_time_ns, decoded JSON)`` in write order.
    After ``messages`` is exhausted, ``data_complete`` tells whether the data section
    was read to its end and ``stopped_at`` why reading stopped early.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.finished = check_mcap(path)  # ends in the magic: footer written
        self.data_complete = False
        self.stopped_at = ""
        self.topics: dict[str, str] = {}  # topic → schema name, as declared in the file

    def metadata(self) -> dict[str, dict[str, str]]:
        """Every metadata record before the first damage, by name."""
        out: dict[str, dict[str, str]] = {}
        with open(self.path, "rb") as f:
            try:
                for record in StreamReader(f, skip_magic=False, emit_chunks=True).records:
                    if isinstance(record, Metadata):
                        out[record.name] = dict(record.metadata)
                    elif isinstance(record, DataEnd | Footer):
                        break
            except _DAMAGE:
                pass  # the truncated tail: the metadata before it is all there is
        return out

    def messages(self, topics: Collection[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """``(topic, log_time_ns, message)`` of the chosen topics (all when None)."""
        for topic, log_time, data in self.raw_messages(topics):
            yield topic, log_time, decode(self.path, topic, log_time, data)

    def raw_messages(
        self, topics: Collection[str] | None = None
    ) -> Iterator[tuple[str, int, bytes]]:
        """Like :meth:`messages`, with the undecoded payload."""
        self.data_complete, self.stopped_at = False, ""
        channels: dict[int, str] = {}
        schemas: dict[int, str] = {}
        with open(self.path, "rb") as f:
            try:
                for record in StreamReader(f, validate_crcs=True).records:
                    if isinstance(record, Message):
                        topic = channels.get(record.channel_id)
                        if topic is None:
                            raise RecordingError(
                                f"recording {str(self.path)!r}: message on channel "
                                f"{record.channel_id}, which was never declared"
                            )
                        if topics is None or topic in topics:
                            yield topic, record.log_time, record.data
                    elif isinstance(record, Channel):
                        channels[record.id] = record.topic
                        self.topics.setdefault(record.topic, schemas.get(record.schema_id, ""))
                    elif isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, DataEnd | Footer):
                        self.data_complete = True
                        break
                else:
                    self.stopped_at = "end of file before the data section ended"
            except _DAMAGE as exc:
                kind = "struct.error" if isinstance(exc, struct.error) else type(exc).__name__
                self.stopped_at = f"{kind}: {exc}" if str(exc) else kind


def malformed(path: Path, topic: str, t_ns: int, exc: Exception) -> RecordingError:
    """The error for a message that does not have the layout its topic has."""
    detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return RecordingError(
        f"recording {str(path)!r}: the {topic} message at {t_ns} ns is malformed ({detail})"
    )


def decode(path: Path, topic: str, t_ns: int, data: bytes) -> Any:
    """One message's JSON payload (a :class:`RecordingError` when it is not JSON)."""
    try:
        return json.loads(data)
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError
        raise malformed(path, topic, t_ns, exc) from exc


def scenario_from_metadata(metadata: Mapping[str, Mapping[str, str]]) -> Config:
    """Rebuild the run's scenario from the recording's ``scenario`` metadata record.

    The record holds every key (dotted) and its value; a derived key is ``null`` and gets
    its declared default (also ``None``) back.
    """
    record = metadata.get(SCENARIO_METADATA)
    if record is None or "json" not in record:
        raise RecordingError(
            "the recording has no 'scenario' metadata: it was not written by a lockstep "
            "run (or it went through recover(), which does not copy metadata: use the "
            "original file)"
        )
    try:
        values = json.loads(record["json"])
    except json.JSONDecodeError as exc:
        raise RecordingError(f"the recording's scenario metadata is not JSON: {exc}") from exc
    if not isinstance(values, dict):
        raise RecordingError("the recording's scenario metadata is not a JSON object")
    table: dict[str, Any] = {}
    for key, value in values.items():
        if value is None:
            p = PARAMS_BY_KEY.get(key)
            if p is not None and p.default is not None:
                raise RecordingError(
                    f"the recording's scenario has {key} = null, but {key} is not a derived "
                    f"parameter (default {p.default!r})"
                )
            continue  # derived later: the declared default (None) stands
        table[key] = value
    source = record.get("source", "recording")
    try:
        return config.from_mapping(table, source)
    except ScenarioError as exc:
        raise RecordingError(
            f"the recording's scenario cannot be rebuilt by this version: {exc}"
        ) from exc


def sibling_recovered(path: Path) -> Path:
    """``run.mcap`` → ``run.recovered.mcap`` beside it."""
    return path.with_name(f"{path.stem}.recovered{path.suffix or '.mcap'}")


__all__ = [
    "CAN_TOPIC",
    "IO_TOPIC",
    "MCAP_MAGIC",
    "SCENARIO_METADATA",
    "TICK_TOPIC",
    "TIMING_TOPIC",
    "RecordingScan",
    "check_mcap",
    "decode",
    "malformed",
    "scenario_from_metadata",
    "sibling_recovered",
]
