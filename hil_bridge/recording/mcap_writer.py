"""A chunked MCAP writer with a cheap per-message path, byte for byte mcap's ``Writer``.

The recorder adds tens of thousands of small messages a run; mcap's ``Writer`` builds a
``Message`` record object and makes six small writes for each one. This writer appends a
message as one packed header and its payload to the open chunk's buffer, and keeps the
chunk's message index as plain lists. Everything that happens once a chunk or once a file
(chunk, chunk index, message index, schema, channel, metadata, statistics, summary and
footer records) is written with mcap's own record classes, in mcap's order, so the file is
the one ``mcap.writer.Writer(stream, chunk_size, compression)`` writes with its defaults
(every index, repeated schemas and channels, statistics, summary offsets, chunk CRCs, no
data-section CRC); ``tests/hil_bridge/test_recording_mcap_writer.py`` checks that on
random message streams. No I/O of its own: it writes to the ``stream`` it is given.
"""

from __future__ import annotations

import importlib
import struct
import zlib
from collections.abc import Mapping
from typing import Any, Protocol

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["COMPRESSIONS", "ChunkedWriter"]

MCAP_MAGIC = b"\x89MCAP0\r\n"  # [8 B] file start and end
COMPRESSIONS = ("zstd", "lz4", "none")
_ZSTD_LEVEL = 3  # zstandard.compress's default level, which mcap uses
# op (1), record length (8), channel id (2), sequence (4), log time (8), publish time (8)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 22  # [B] a message record's fields before its payload
_MESSAGE_OP = int(Opcode.MESSAGE)
_INDEX_OP = int(Opcode.MESSAGE_INDEX)


class Stream(Protocol):
    """Where the file goes: ``write`` and ``tell``."""

    def write(self, data: bytes) -> int: ...

    def tell(self) -> int: ...


class ChunkedWriter:
    """MCAP writer, chunked, with mcap ``Writer``'s output for the same calls.

    ``start``, ``register_schema``, ``register_channel``, ``add_metadata``,
    ``add_message`` and ``finish`` take what mcap's ``Writer`` methods of the same names
    take (``add_message`` by position: channel id, log time, data, publish time, sequence).
    """

    def __init__(self, stream: Stream, chunk_size: int, compression: str = "zstd") -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r}: one of {COMPRESSIONS}")
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._zstd = zstandard.ZstdCompressor(level=_ZSTD_LEVEL)
        self._lz4: Any = None
        if compression == "lz4":  # optional, as in mcap (ImportError without it)
            self._lz4 = importlib.import_module("lz4.frame")
        self._records = RecordBuilder()  # the data section's records outside chunks
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        # the open chunk: its records, and per channel (first message order) its index
        self._chunk = bytearray()
        self._chunk_index: dict[int, list[int]] = {}  # channel → [log time, offset, ...]
        self._chunk_messages = 0
        self._chunk_start = 0  # [ns] earliest and latest log time in the open chunk
        self._chunk_end = 0
        # statistics
        self._message_count = 0
        self._start_time = 0  # [ns]
        self._end_time = 0  # [ns]
        self._channel_counts: dict[int, int] = {}
        self._metadata_count = 0
        self._chunk_count = 0

    # -- records that happen once ---------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        """The magic and the header record."""
        self._stream.write(MCAP_MAGIC)
        Header(profile, library).write(self._records)
        self._flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema record (into the open chunk); its id."""
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        self._add_to_chunk(schema)
        return schema_id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """A channel record (into the open chunk); its id."""
        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels[channel_id] = channel
        self._add_to_chunk(channel)
        return channel_id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A metadata record (outside chunks) and its index."""
        self._flush()
        offset = self._stream.tell()
        self._metadata_count += 1
        Metadata(name=name, metadata=dict(data)).write(self._records)
        self._metadata_indexes.append(
            MetadataIndex(offset=offset, length=self._records.count, name=name)
        )
        self._flush()

    def _add_to_chunk(self, record: Schema | Channel) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._chunk += builder.end()  # type: ignore[no-untyped-call]
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    # -- the per-message path -------------------------------------------------------------
    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int
    ) -> None:
        """One message record into the open chunk (the chunk closes once it is full)."""
        if self._message_count == 0 or log_time < self._start_time:
            self._start_time = log_time
        self._end_time = max(self._end_time, log_time)
        counts = self._channel_counts
        counts[channel_id] = counts.get(channel_id, 0) + 1
        self._message_count += 1
        chunk = self._chunk
        if self._chunk_messages == 0 or log_time < self._chunk_start:
            self._chunk_start = log_time
        self._chunk_end = max(self._chunk_end, log_time)
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = []
        index += (log_time, len(chunk))
        self._chunk_messages += 1
        chunk += _MESSAGE_HEAD.pack(
            _MESSAGE_OP,
            _MESSAGE_FIXED + len(data),
            channel_id,
            sequence,
            log_time,
            publish_time,
        )
        chunk += data
        if len(chunk) > self._chunk_size:
            self._finish_chunk()

    # -- chunks and the end ---------------------------------------------------------------
    def _flush(self) -> None:
        self._stream.write(self._records.end())  # type: ignore[no-untyped-call]

    def _finish_chunk(self) -> None:
        """Close the open chunk (none with no message): the chunk, its message indexes."""
        if self._chunk_messages == 0:
            return  # mcap keeps its schema and channel records for the next chunk
        self._chunk_count += 1
        data = bytes(self._chunk)
        if self._compression == "zstd":
            compressed = self._zstd.compress(data)
        elif self._compression == "lz4":
            compressed = self._lz4.compress(data)
        else:
            compressed = data
        name = "" if self._compression == "none" else self._compression
        chunk = Chunk(
            compression=name,
            data=compressed,
            message_start_time=self._chunk_start,
            message_end_time=self._chunk_end,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        self._flush()
        chunk_start = self._stream.tell()
        chunk.write(self._records)
        chunk_length = self._records.count
        index = ChunkIndex(
            message_start_time=chunk.message_start_time,
            message_end_time=chunk.message_end_time,
            chunk_start_offset=chunk_start,
            chunk_length=chunk_length,
            message_index_offsets={},
            message_index_length=0,
            compression=name,
            compressed_size=len(compressed),
            uncompressed_size=len(data),
        )
        self._flush()
        index_start = self._stream.tell()
        out = bytearray()
        for channel_id, entries in self._chunk_index.items():
            index.message_index_offsets[channel_id] = index_start + len(out)
            n = len(entries)
            out += struct.pack(f"<BQHI{n}Q", _INDEX_OP, 6 + 8 * n, channel_id, 8 * n, *entries)
        index.message_index_length = len(out)
        self._stream.write(bytes(out))
        self._chunk_indexes.append(index)
        self._chunk = bytearray()
        self._chunk_index = {}
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0

    def finish(self) -> None:
        """The last chunk, the data end, the summary section and the footer (the stream is
        left open)."""
        self._finish_chunk()
        DataEnd(0).write(self._records)
        self._flush()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Any) -> None:
            start = summary.count
            for r in records:
                r.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=summary.count - start,
                )
            )

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        stats = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=self._channel_counts,
            chunk_count=self._chunk_count,
            message_count=self._message_count,
            message_end_time=self._end_time,
            message_start_time=self._start_time,
            metadata_count=self._metadata_count,
            schema_count=len(self._schemas),
        )
        group(Opcode.STATISTICS, (stats,))
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, ())
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + summary.count
        for o in offsets:
            o.write(summary)
        summary_data = summary.end()  # type: ignore[no-untyped-call]
        summary_crc = zlib.crc32(summary_data)
        start_field = 0 if not summary_data else summary_start
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, start_field, offset_start)
        summary_crc = zlib.crc32(footer_head, summary_crc)
        self._stream.write(summary_data)
        Footer(
            summary_start=start_field, summary_offset_start=offset_start, summary_crc=summary_crc
        ).write(self._records)
        self._flush()
        self._stream.write(MCAP_MAGIC)
