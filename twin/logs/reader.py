"""Reading a cell log: MCAP (the twin's recordings, a cell's logs) or the wide CSV layout, into
a checked ``CellLog``.

Every log is untrusted: it is read through ``twin.files`` (a regular file within ``MAX_LOG_BYTES``),
each message is taken apart field by field, and what is wrong is one ``CellLogError`` naming the
file, the topic (or CSV column), the message and the fix. A recording whose run was killed has no
summary: it is read record by record up to its last whole chunk, with a warning saying so.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import lz4.frame
import numpy as np
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from twin.files import UntrustedFileError, read_bytes
from twin.logs.cell_log import CellLog, CellLogError, check_log
from twin.logs.csv_layout import log_from_csv
from twin.logs.messages import Fields, header_from, joints_from, measurement_from
from twin.logs.schema import (
    CELL_TOPICS,
    HEADER,
    JOINTS,
    MEASUREMENT,
    METADATA_SCENARIO,
    OBJECTS,
)

__all__ = ["read_cell_log", "log_from_bytes", "MAX_LOG_BYTES"]

MAX_LOG_BYTES = 2 << 30
"""The largest log read [bytes] (hours of a cell at 30 ms)."""
_MCAP_MAGIC = b"\x89MCAP0\r\n"


def read_cell_log(path: str | Path) -> CellLog:
    """A cell log from a file (``.mcap``, or ``.csv`` in the wide layout), checked."""
    p = Path(path)
    try:
        data = read_bytes(p, MAX_LOG_BYTES)
    except FileNotFoundError:
        raise CellLogError(f"{p}: no such file") from None
    except UntrustedFileError as e:
        raise CellLogError(str(e)) from None
    except OSError as e:
        raise CellLogError(f"{p}: cannot read the log ({e.strerror})") from None
    return log_from_bytes(data, str(p))


def log_from_bytes(data: bytes, source: str) -> CellLog:
    """A cell log from a file's bytes (source: its name, for messages), checked."""
    if data.startswith(_MCAP_MAGIC):
        return check_log(_from_mcap(data, source))
    if source.lower().endswith(".mcap"):
        raise CellLogError(f"{source}: not an MCAP file (its first bytes are not MCAP's magic)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise CellLogError(
            f"{source}: neither an MCAP file nor UTF-8 text (byte {e.start}); give the log as "
            "MCAP or as the wide CSV layout"
        ) from None
    return check_log(log_from_csv(text, source))


MAX_CHUNK_DECODED_BYTES = 64 << 20
"""The largest chunk of an MCAP log decompressed [bytes] (the twin writes chunks of 4 MiB)."""
MAX_DECODED_RATIO = 64
"""A log's chunks may decompress to at most this many times the file's size (with 64 MiB more),
the twin's own logs to about 7 times; a log claiming more is a compression bomb."""
MAX_KEPT_BYTES = 1 << 30
"""The cell topics' messages kept while a log is read [bytes] (about 7 h of a cell at 30 ms)."""
MAX_MESSAGE_BYTES = 1 << 20
"""The largest message of a cell topic [bytes] (the twin's are under 1 kB)."""
_COMPRESSIONS = ("", "zstd", "lz4")


class _Messages:
    """The cell topics' messages of an MCAP file in file order, read record by record within
    the budgets above: chunks are decompressed here, each after its announced size is checked,
    so that no record of the file makes the reader build more than the budgets allow."""

    def __init__(self, data: bytes, source: str) -> None:
        self.source = source
        self.by_topic: dict[str, list[bytes]] = {t: [] for t in CELL_TOPICS}
        self.scenario: str | None = None
        self._channels: dict[int, str] = {}
        self._decoded_left = MAX_DECODED_RATIO * len(data) + (64 << 20)
        self._kept = 0
        reader = StreamReader(
            io.BytesIO(data), emit_chunks=True, validate_crcs=True, record_size_limit=len(data)
        )
        self.ended_early: str | None = None
        try:
            for record in reader.records:
                self._take(record)
        except CellLogError:
            raise
        except Exception as e:  # the mcap library's errors on bad bytes are many (struct,
            # zstd, lz4, its own, ValueError, KeyError): each means the file ends or breaks here
            self.ended_early = f"{type(e).__name__}: {str(e)[:120]}"

    def _take(self, record: Any) -> None:
        if isinstance(record, Channel):
            self._channels[record.id] = record.topic
        elif isinstance(record, Message):
            self._message(record)
        elif isinstance(record, Chunk):
            self._chunk(record)
        elif isinstance(record, Metadata) and record.name == METADATA_SCENARIO:
            self.scenario = record.metadata.get("scenario.toml")

    def _chunk(self, chunk: Chunk) -> None:
        if chunk.compression not in _COMPRESSIONS:
            raise CellLogError(
                f"{self.source}: a chunk compressed with {chunk.compression[:40]!r}; the twin "
                "reads chunks uncompressed, zstd or lz4"
            )
        size = chunk.uncompressed_size
        if size > MAX_CHUNK_DECODED_BYTES or size > self._decoded_left:
            raise CellLogError(
                f"{self.source}: a chunk announces {size:,} bytes once decompressed, more than "
                f"the reader allows ({MAX_CHUNK_DECODED_BYTES >> 20} MiB a chunk, "
                f"{MAX_DECODED_RATIO} times the file in all); write the log in smaller chunks"
            )
        self._decoded_left -= size
        if chunk.compression == "lz4":
            # lz4's one-shot decompression has no bound of its own: the frame decompressor's
            # does, and one byte more shows a chunk larger than it announced.
            out = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
            if len(out) > size:
                raise ValueError("an lz4 chunk larger than it announces")
            chunk = Chunk(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                uncompressed_size=size,
                uncompressed_crc=chunk.uncompressed_crc,
                compression="",
                data=out,
            )
        for record in breakup_chunk(chunk, validate_crc=True):
            self._take(record)

    def _message(self, m: Message) -> None:
        topic = self._channels.get(m.channel_id)
        if topic not in self.by_topic:
            return
        if len(m.data) > MAX_MESSAGE_BYTES:
            raise CellLogError(
                f"{self.source}, topic {topic}, message {len(self.by_topic[topic])}: "
                f"{len(m.data):,} bytes; a message of a cell topic holds at most "
                f"{MAX_MESSAGE_BYTES >> 20} MiB"
            )
        self._kept += len(m.data)
        if self._kept > MAX_KEPT_BYTES:
            raise CellLogError(
                f"{self.source}: its cell topics hold more than {MAX_KEPT_BYTES >> 30} GiB of "
                "messages, more than the reader keeps; cut the log into parts"
            )
        self.by_topic[topic].append(bytes(m.data))


def _from_mcap(data: bytes, source: str) -> CellLog:
    """The cell's topics of an MCAP file, read record by record (a file without its summary,
    from a run that was killed, up to its last whole chunk)."""
    read = _Messages(data, source)
    messages = read.by_topic
    scenario = read.scenario
    warnings: list[str] = []
    if read.ended_early is not None:
        if not any(messages.values()):
            raise CellLogError(f"{source}: not a readable MCAP file ({read.ended_early})")
        warnings.append(
            f"{source}: the recording ends mid-way (its run was stopped?): read up to its last "
            f"whole chunk, {len(messages[JOINTS])} joint samples"
        )
    for topic in CELL_TOPICS:
        if not messages[topic]:
            raise CellLogError(
                f"{source}: no message on topic {topic}; a cell log has {', '.join(CELL_TOPICS)}"
            )

    def docs(topic: str) -> Iterator[tuple[int, Any]]:
        """Each message of a topic as JSON, parsed one at a time (the raw bytes are what is
        kept: a parsed message takes ten times their room)."""
        for i, m in enumerate(messages[topic]):
            try:
                yield i, json.loads(m)
            except (ValueError, RecursionError):
                raise CellLogError(f"{source}, topic {topic}, message {i}: not JSON") from None

    header = header_from(Fields(source, HEADER, 0, next(docs(HEADER))[1]))
    seq, exposure, arrival = [], [], []
    poses: dict[str, list[list[float]]] = {o: [] for o in OBJECTS}
    seen: dict[str, list[list[bool]]] = {o: [] for o in OBJECTS}
    for i, doc in docs(MEASUREMENT):
        m = measurement_from(Fields(source, MEASUREMENT, i, doc), header.reflectors)
        seq.append(m.seq)
        exposure.append(m.exposure_s)
        arrival.append(m.arrival_s)
        for o in OBJECTS:
            poses[o].append(m.pose_ps[o])
            seen[o].append(m.seen[o])
    t, qc, uc, th, us, qa, ua = [], [], [], [], [], [], []
    for i, doc in docs(JOINTS):
        j = joints_from(Fields(source, JOINTS, i, doc))
        t.append(j.t_s)
        qc.append(j.q_cranks)
        uc.append(j.u_cranks)
        th.append(j.theta)
        us.append(j.u_stage)
        qa.append(j.q_arm)
        ua.append(j.u_arm)
    return CellLog(
        header=header,
        seq=np.asarray(seq, np.int64),
        exposure_s=np.asarray(exposure),
        arrival_s=np.asarray(arrival),
        pose_ps={o: np.asarray(poses[o], float).reshape(-1, 7) for o in OBJECTS},
        seen={
            o: np.asarray(seen[o], bool).reshape(len(seq), header.reflectors[o]) for o in OBJECTS
        },
        t_s=np.asarray(t),
        q_cranks=np.asarray(qc).reshape(-1, 6),
        u_cranks=np.asarray(uc).reshape(-1, 6),
        theta=np.asarray(th),
        u_stage=np.asarray(us),
        q_arm=np.asarray(qa).reshape(-1, 6),
        u_arm=np.asarray(ua).reshape(-1, 6),
        source=source,
        scenario_text=scenario,
        warnings=tuple(warnings),
    )
