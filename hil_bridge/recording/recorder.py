"""MCAP recording of a run, its crash recovery and reading back.

Channels are JSON-schema channels (schema encoding ``jsonschema``, message encoding
``json``), which Foxglove plots without plugins. ``log_time`` and ``publish_time`` are
SIMULATED time in integer ns. Which channels a run has, and their schemas, is
:mod:`hil_bridge.recording.channels`.

Crash safety: only closed chunks survive a kill, so chunks are small (64 KiB) and every
closed chunk goes straight to the OS (the file is written unbuffered; a chunk is a few
``write`` calls). A ``with Recorder(...)`` block finishes the file on normal exit, on
exceptions, and on SIGTERM/SIGINT; after SIGKILL, :func:`recover` copies every intact
record of the truncated file into a new, valid one.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import FrameType, TracebackType
from typing import IO, Any, Self

import zstandard
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hil_bridge.errors import Interrupted, RecordingError, RecordingInterrupted
from hil_bridge.recording.mcap_writer import ChunkedWriter

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "LIBRARY",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "JsonDecoderFactory",
    "Recorder",
    "RecoverResult",
    "read_messages",
    "recover",
    "summarize",
]

DEFAULT_CHUNK_SIZE = 64 * 1024  # [B] small, so a killed run leaves closed chunks
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
LIBRARY = "tasr-fil"
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
# What a truncated or damaged file can raise while its records are parsed.
_DAMAGE = (McapError, struct.error, ValueError, zstandard.ZstdError)
# Compact JSON of a message; built once (json.dumps would build one per call). Stateless.
MESSAGE_JSON = json.JSONEncoder(separators=(",", ":"), allow_nan=False)
_MESSAGE_JSON = MESSAGE_JSON


class _UnbufferedSink:
    """Write-through file for mcap's Writer: every ``write`` reaches the OS at once.

    (mcap wraps a raw file in a BufferedWriter, which would keep closed chunks in
    process memory, lost on SIGKILL.)
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self._fd = os.open(os.fspath(path), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _check_t_ns(t_ns: object) -> int:
    if isinstance(t_ns, bool) or not isinstance(t_ns, int) or t_ns < 0:
        raise RecordingError(
            f"t_ns = {t_ns!r} is not allowed: simulated time as an integer ≥ 0 [ns]"
        )
    return t_ns


class Recorder:
    """One MCAP file of JSON-schema channels, timestamps in simulated ns.

    ``channel(topic, schema)`` registers a topic once (again with the same schema: same
    id; with another schema: error); ``write(topic, t_ns, message)`` adds one message
    (log_time = publish_time = ``t_ns``); ``close()`` finishes the file.

    Used as a context manager it also installs SIGTERM and SIGINT handlers (main thread
    only) and restores the previous ones on exit. A signal arriving inside ``write`` is
    held until the message is complete (it is in the file); then SIGTERM raises
    :class:`~hil_bridge.errors.RecordingInterrupted` and SIGINT
    :class:`~hil_bridge.errors.Interrupted`, the ``with`` block finishes the file, and the
    exception propagates for the caller to decide the exit status.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        profile: str = "",
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise RecordingError(
                f"chunk_size = {chunk_size!r} is not allowed: a positive number of bytes"
            )
        if compression not in _COMPRESSION:
            raise RecordingError(
                f"compression = {compression!r} is not allowed: one of {', '.join(_COMPRESSION)}"
            )
        self.path = os.fspath(path)
        try:
            self._sink = _UnbufferedSink(path)
        except OSError as exc:
            raise RecordingError(f"cannot create recording {self.path!r}: {exc}") from exc
        self._writer = ChunkedWriter(self._sink, chunk_size, compression)
        self._writer.start(profile=profile, library=LIBRARY)
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, dict(data))
        self._channels: dict[str, int] = {}
        self._schemas_by_topic: dict[str, str] = {}
        self._schema_ids: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False
        self._busy = False
        self._pending_signal: int | None = None
        self._saved_handlers: dict[int, Any] = {}
        self.messages_written = 0

    # -- writing ------------------------------------------------------------------------
    def channel(self, topic: str, schema: Mapping[str, Any]) -> int:
        """Register ``topic`` with a JSON schema (its ``title`` names it); return its id."""
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise RecordingError(f"topic {topic!r} is not allowed: a non-empty string")
        schema_text = json.dumps(schema, sort_keys=True, ensure_ascii=False)
        if topic in self._channels:
            if self._schemas_by_topic[topic] != schema_text:
                raise RecordingError(
                    f"topic {topic!r} is already registered with another schema: "
                    "one schema per topic"
                )
            return self._channels[topic]
        name = str(schema.get("title") or topic)
        key = (name, schema_text)
        schema_id = self._schema_ids.get(key)
        self._busy = True
        try:
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=name, encoding=SCHEMA_ENCODING, data=schema_text.encode("utf-8")
                )
                self._schema_ids[key] = schema_id
            channel_id: int = self._writer.register_channel(
                topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
            )
        finally:
            self._busy = False
        self._channels[topic] = channel_id
        self._schemas_by_topic[topic] = schema_text
        self._sequence[channel_id] = 0
        self._deliver_pending_signal()
        return channel_id

    def write(self, topic: str, t_ns: int, message: Mapping[str, Any]) -> None:
        """Add one message to ``topic`` at simulated time ``t_ns`` [ns]."""
        self._check_open()
        channel_id = self._channels.get(topic)
        if channel_id is None:
            known = ", ".join(sorted(self._channels)) or "none yet"
            raise RecordingError(
                f"topic {topic!r} is not registered: call channel() first (registered: {known})"
            )
        _check_t_ns(t_ns)
        try:
            data = _MESSAGE_JSON.encode(message).encode("utf-8")
        except (TypeError, ValueError) as exc:
            raise RecordingError(f"message on {topic!r} cannot be written as JSON: {exc}") from exc
        seq = self._sequence[channel_id]
        self._busy = True
        try:
            self._writer.add_message(channel_id, t_ns, data, t_ns, seq)
        finally:
            self._busy = False
        self._sequence[channel_id] = seq + 1
        self.messages_written += 1
        self._deliver_pending_signal()

    def write_text(self, topic: str, t_ns: int, text: str) -> None:
        """Add one message given as its JSON text (what :meth:`write` would encode its dict
        to: :mod:`~hil_bridge.recording.templates` builds it) at ``t_ns`` [ns]."""
        self._check_open()
        channel_id = self._channels.get(topic)
        if channel_id is None:
            self.write(topic, t_ns, {})  # raises: not registered
            return
        if type(t_ns) is not int or t_ns < 0:
            _check_t_ns(t_ns)
        seq = self._sequence[channel_id]
        self._busy = True
        try:
            self._writer.add_message(channel_id, t_ns, text.encode("ascii"), t_ns, seq)
        finally:
            self._busy = False
        self._sequence[channel_id] = seq + 1
        self.messages_written += 1
        self._deliver_pending_signal()

    def close(self) -> None:
        """Finish the file (summary, footer) and close it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        was_busy, self._busy = self._busy, True
        try:
            self._writer.finish()
        finally:
            self._busy = was_busy
            self._sink.close()
        if not was_busy:
            self._deliver_pending_signal()

    @property
    def closed(self) -> bool:
        """True once the file is finished."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"recording {self.path!r} is closed: nothing more can be written")

    # -- signals ------------------------------------------------------------------------
    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self._busy:
            self._pending_signal = signum  # never interrupt a half-written record
            return
        _raise_for_signal(signum)

    def _deliver_pending_signal(self) -> None:
        signum, self._pending_signal = self._pending_signal, None
        if signum is not None:
            _raise_for_signal(signum)

    def __enter__(self) -> Self:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGTERM, signal.SIGINT):
                self._saved_handlers[signum] = signal.signal(signum, self._on_signal)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._busy = True  # hold signals until the file is finished and handlers restored
        try:
            self.close()
        finally:
            for signum, handler in self._saved_handlers.items():
                signal.signal(signum, handler)
            self._saved_handlers.clear()
            self._busy = False
        self._deliver_pending_signal()


def _raise_for_signal(signum: int) -> None:
    if signum == signal.SIGINT:
        raise Interrupted
    raise RecordingInterrupted(signum)


# ---------------------------------------------------------------------------------------
# Reading, summary, recovery
# ---------------------------------------------------------------------------------------


class JsonDecoderFactory(DecoderFactory):
    """Decodes ``json`` channels (mcap ships no decoder for them)."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        """``json.loads`` for JSON channels, None for every other encoding."""
        if message_encoding != MESSAGE_ENCODING:
            return None
        return _json_loads


def _json_loads(data: bytes) -> Any:
    return json.loads(data)


def _open_for_reading(path: str | os.PathLike[str]) -> IO[bytes]:
    try:
        return open(path, "rb")
    except OSError as exc:
        raise RecordingError(f"cannot open recording {os.fspath(path)!r}: {exc}") from exc


def read_messages(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, log_time_ns, message)`` in file (write) order.

    ``topics`` limits the output to those topics. The file must be complete (finished
    or recovered).
    """
    wanted = None if topics is None else list(topics)
    with _open_for_reading(path) as f:
        try:
            reader = make_reader(f, decoder_factories=[JsonDecoderFactory()])
            for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=wanted, log_time_order=False
            ):
                yield channel.topic, message.log_time, decoded
        except _DAMAGE as exc:
            raise RecordingError(
                f"recording {os.fspath(path)!r} cannot be read ({exc}); if the writer was "
                "killed, run recover() on it first"
            ) from exc


def summarize(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Topics, message counts, time range and schema names of a finished recording."""
    with _open_for_reading(path) as f:
        try:
            summary = make_reader(f).get_summary()
        except _DAMAGE as exc:
            raise RecordingError(
                f"recording {os.fspath(path)!r} has no readable summary ({exc}); if the writer "
                "was killed, run recover() on it first"
            ) from exc
    if summary is None or summary.statistics is None:
        raise RecordingError(f"recording {os.fspath(path)!r} has no summary statistics")
    stats = summary.statistics
    topics: dict[str, dict[str, Any]] = {}
    for channel_id, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        topics[channel.topic] = {
            "count": int(stats.channel_message_counts.get(channel_id, 0)),
            "schema": schema.name if schema is not None else "",
            "message_encoding": channel.message_encoding,
        }
    count = int(stats.message_count)
    start = int(stats.message_start_time) if count else None
    end = int(stats.message_end_time) if count else None
    return {
        "path": os.fspath(path),
        "message_count": count,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if start is not None and end is not None else 0.0,
        "topics": topics,
        "schemas": sorted({s.name for s in summary.schemas.values()}),
        "chunks": len(summary.chunk_indexes),
    }


@dataclass(frozen=True, slots=True)
class RecoverResult:
    """What :func:`recover` salvaged."""

    messages: int
    channels: int
    schemas: int
    complete: bool  # True if the whole data section was read (a cut, if any, was after it)
    stopped_at: str  # why reading stopped early ("" when complete)


def recover(
    path_in: str | os.PathLike[str],
    path_out: str | os.PathLike[str],
    *,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> RecoverResult:
    """Copy every intact record of a (possibly truncated) MCAP file into a new valid file.

    Records are read in order with ``mcap.stream_reader.StreamReader`` (chunk CRCs
    checked); reading stops at the first damaged or missing record, i.e. after the last
    closed chunk of a killed writer. Schemas, channels and messages are re-registered in
    a fresh, finished file at ``path_out``.
    """
    if os.path.abspath(path_in) == os.path.abspath(path_out):
        raise RecordingError("recover needs path_out different from path_in")
    messages = 0
    complete = False
    stopped_at = ""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with _open_for_reading(path_in) as f:
        try:
            sink = _UnbufferedSink(path_out)
        except OSError as exc:
            raise RecordingError(f"cannot create {os.fspath(path_out)!r}: {exc}") from exc
        writer = Writer(sink, chunk_size=chunk_size)  # type: ignore[arg-type]
        started = False
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Header):
                    writer.start(profile=record.profile, library=record.library or LIBRARY)
                    started = True
                    continue
                if not started:
                    writer.start(library=LIBRARY)
                    started = True
                if isinstance(record, Schema):
                    if record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(
                            name=record.name, encoding=record.encoding, data=record.data
                        )
                elif isinstance(record, Channel):
                    if record.id not in channel_ids:
                        channel_ids[record.id] = writer.register_channel(
                            topic=record.topic,
                            message_encoding=record.message_encoding,
                            schema_id=schema_ids.get(record.schema_id, 0),
                            metadata=dict(record.metadata),
                        )
                elif isinstance(record, Message):
                    new_id = channel_ids.get(record.channel_id)
                    if new_id is None:
                        raise RecordingError(
                            f"message on unknown channel {record.channel_id} in {path_in!r}"
                        )
                    writer.add_message(
                        channel_id=new_id,
                        log_time=record.log_time,
                        data=record.data,
                        publish_time=record.publish_time,
                        sequence=record.sequence,
                    )
                    messages += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, DataEnd | Footer):
                    complete = True
                    break
        except _DAMAGE as exc:
            stopped_at = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        finally:
            if not started:
                writer.start(library=LIBRARY)
            writer.finish()  # type: ignore[no-untyped-call]
            sink.close()
    return RecoverResult(messages, len(channel_ids), len(schema_ids), complete, stopped_at)
