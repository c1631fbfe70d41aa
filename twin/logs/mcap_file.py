"""A small MCAP writer: what a cell log needs of the format, at a cost per message of a struct
pack and an append.

The ``mcap`` package's writer spends about 8 us of Python on each message (a record object, its
fields written one call each, statistics kept field by field); a recorded run writes five
messages a control sample, and that was most of what recording cost. This writer keeps the same
file layout the format specifies (version 0): the magic, a header, schemas and channels in the
data section, messages in chunks (zstd, lz4 or none) each followed by its message indexes,
metadata and attachments between chunks, the data section's CRC, and a summary (schemas,
channels, statistics, chunk, attachment and metadata indexes, with its summary offsets) and a
footer with the summary's CRC. It only writes: the ``mcap`` package reads what it writes (the
tests read every log back through it, seeking and not).
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

import lz4.frame
import zstandard

__all__ = ["McapFile", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"

_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _CHUNK_INDEX, _ATTACHMENT, _ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
_STATISTICS, _METADATA, _METADATA_INDEX, _SUMMARY_OFFSET, _DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""A message record's opcode, length, channel, sequence, log and publish times."""
_COMPRESSIONS = ("zstd", "lz4", "")


def _string(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _string_map(d: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


class McapFile:
    """An MCAP file written front to back into ``out`` (a binary stream).

    ``flush()`` ends the chunk in progress and writes it out, so that a process killed after it
    leaves a file readable up to there; ``finish()`` writes the summary and footer."""

    def __init__(self, out: IO[bytes], compression: str = "zstd") -> None:
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression {compression!r}: one of zstd, lz4 or ''")
        self._out = out
        self._compression = compression
        self._zstd = zstandard.ZstdCompressor() if compression == "zstd" else None
        self._pos = 0
        self._crc = 0
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._messages = 0
        self._first_time: int | None = None
        self._last_time = 0
        self._chunks = 0
        self._attachments = 0
        self._metadata = 0
        self._chunk = bytearray()
        self._index: dict[int, list[int]] = {}
        self._chunk_start = 0
        self._chunk_end = 0
        self._finished = False

    # ------------------------------------------------------------------ writing
    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)

    def start(self, profile: str = "", library: str = "") -> None:
        """The magic and the header."""
        self._write(MAGIC)
        self._write(_record(_HEADER, _string(profile) + _string(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema's id (from 1)."""
        sid = len(self._schemas) + 1
        rec = _record(
            _SCHEMA,
            struct.pack("<H", sid) + _string(name) + _string(encoding)
            + struct.pack("<I", len(data)) + data,
        )  # fmt: skip
        self._schemas.append(rec)
        self._write(rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        """A channel's id (from 1)."""
        cid = len(self._channels) + 1
        rec = _record(
            _CHANNEL,
            struct.pack("<HH", cid, schema_id) + _string(topic) + _string(message_encoding)
            + _string_map({}),
        )  # fmt: skip
        self._channels.append(rec)
        self._counts[cid] = 0
        self._write(rec)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        """A message into the chunk in progress (times in ns)."""
        if not self._chunk:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        entries += (log_time, len(self._chunk))
        self._chunk += _MESSAGE_HEAD.pack(
            _MESSAGE, 22 + len(data), channel_id, 0, log_time, publish_time
        )
        self._chunk += data
        self._counts[channel_id] += 1
        self._messages += 1
        if self._first_time is None or log_time < self._first_time:
            self._first_time = log_time
        if log_time > self._last_time:
            self._last_time = log_time

    def flush(self) -> None:
        """End the chunk in progress (if it holds a message) and write everything out."""
        self._end_chunk()
        self._out.flush()

    def _end_chunk(self) -> None:
        if not self._chunk:
            return
        records = bytes(self._chunk)
        if self._zstd is not None:
            packed = self._zstd.compress(records)
        elif self._compression == "lz4":
            packed = lz4.frame.compress(records)
        else:
            packed = records
        chunk_start = self._pos
        self._write(
            _record(
                _CHUNK,
                struct.pack("<QQQI", self._chunk_start, self._chunk_end, len(records),
                            zlib.crc32(records))
                + _string(self._compression) + struct.pack("<Q", len(packed)) + packed,
            )
        )  # fmt: skip
        chunk_length = self._pos - chunk_start
        index_start = self._pos
        offsets = []
        for cid, entries in self._index.items():
            offsets.append(struct.pack("<HQ", cid, self._pos))
            pairs = struct.pack(f"<{len(entries)}Q", *entries)
            self._write(_record(_MESSAGE_INDEX, struct.pack("<HI", cid, len(pairs)) + pairs))
        offset_map = b"".join(offsets)
        self._chunk_indexes.append(
            _record(
                _CHUNK_INDEX,
                struct.pack("<QQQQ", self._chunk_start, self._chunk_end, chunk_start, chunk_length)
                + struct.pack("<I", len(offset_map)) + offset_map
                + struct.pack("<Q", self._pos - index_start) + _string(self._compression)
                + struct.pack("<QQ", len(packed), len(records)),
            )
        )  # fmt: skip
        self._chunks += 1
        self._chunk = bytearray()
        self._index = {}

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """A metadata record (between chunks: the chunk in progress is ended first)."""
        self._end_chunk()
        offset = self._pos
        rec = _record(_METADATA, _string(name) + _string_map(metadata))
        self._write(rec)
        self._metadata += 1
        self._metadata_indexes.append(
            _record(_METADATA_INDEX, struct.pack("<QQ", offset, len(rec)) + _string(name))
        )

    def add_attachment(
        self, log_time: int, create_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        """An attachment (a file inside the log; between chunks)."""
        self._end_chunk()
        body = (
            struct.pack("<QQ", log_time, create_time) + _string(name) + _string(media_type)
            + struct.pack("<Q", len(data)) + data
        )  # fmt: skip
        body += struct.pack("<I", zlib.crc32(body))
        offset = self._pos
        rec = _record(_ATTACHMENT, body)
        self._write(rec)
        self._attachments += 1
        self._attachment_indexes.append(
            _record(
                _ATTACHMENT_INDEX,
                struct.pack("<QQQQQ", offset, len(rec), log_time, create_time, len(data))
                + _string(name) + _string(media_type),
            )
        )  # fmt: skip

    def finish(self) -> None:
        """The last chunk, the data section's end and CRC, the summary and the footer (once)."""
        if self._finished:
            return
        self._finished = True
        self._end_chunk()
        self._write(_record(_DATA_END, struct.pack("<I", self._crc)))
        summary_start = self._pos
        self._crc = 0  # from here: the summary's CRC
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items())
        statistics = _record(
            _STATISTICS,
            struct.pack("<QHIIIIQQ", self._messages, len(self._schemas), len(self._channels),
                        self._attachments, self._metadata, self._chunks,
                        self._first_time or 0, self._last_time)
            + struct.pack("<I", len(counts)) + counts,
        )  # fmt: skip
        groups = [
            (_SCHEMA, self._schemas),
            (_CHANNEL, self._channels),
            (_STATISTICS, [statistics]),
            (_CHUNK_INDEX, self._chunk_indexes),
            (_ATTACHMENT_INDEX, self._attachment_indexes),
            (_METADATA_INDEX, self._metadata_indexes),
        ]
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            start = self._pos
            for rec in records:
                self._write(rec)
            offsets.append(
                _record(_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, start, self._pos - start))
            )
        offset_start = self._pos
        for rec in offsets:
            self._write(rec)
        footer_head = struct.pack("<BQQQ", _FOOTER, 20, summary_start, offset_start)
        self._write(footer_head)
        self._out.write(struct.pack("<I", self._crc))
        self._out.write(MAGIC)
        self._out.flush()
