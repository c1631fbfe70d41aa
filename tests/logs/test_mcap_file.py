"""twin/logs/mcap_file.py writes files the mcap package reads back whole, seeking and not, with
every CRC checked: messages in time order through the summary's indexes, metadata, attachments and
statistics as written; a file cut after a flush reads up to that flush."""

from __future__ import annotations

import io
import zlib

import pytest
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.stream_reader import StreamReader

from twin.logs.mcap_file import McapFile


def _file(compression: str) -> tuple[bytes, int]:
    buf = io.BytesIO()
    f = McapFile(buf, compression)
    f.start(profile="", library="test")
    a = f.register_channel("/a", "json", f.register_schema("A", "jsonschema", b"{}"))
    b = f.register_channel("/b", "json", f.register_schema("B", "jsonschema", b'{"x": 1}'))
    f.add_metadata("scenario", {"scenario.toml": "seed = 1\n"})
    f.add_attachment(0, 0, "course.csv", "text/csv", b"t_s,x\n0,1\n")
    for k in range(30):
        f.add_message(a, k * 1000, b'{"k": %d}' % k, k * 1000)
        if k % 3 == 0:
            f.add_message(b, k * 1000 + 500, b'{"j": %d}' % k, k * 1000 + 500)
        if k % 10 == 9:
            f.flush()
    cut = len(buf.getvalue())  # a whole chunk ends here
    f.add_message(a, 99_000, b'{"late": 1}', 99_000)
    f.finish()
    return buf.getvalue(), cut


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_the_mcap_package_reads_back_what_was_written(compression: str) -> None:
    """Every message in log-time order with its channel, the statistics, metadata and the
    attachment, by the seeking reader (through the summary) and the streaming one, CRCs checked."""
    data, _ = _file(compression)
    seeking = SeekingReader(io.BytesIO(data), validate_crcs=True)
    summary = seeking.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 41 and summary.statistics.chunk_count == 4
    assert {c.topic for c in summary.channels.values()} == {"/a", "/b"}
    assert len(summary.chunk_indexes) == 4
    msgs = [(c.topic, m.log_time, m.data) for _, c, m in seeking.iter_messages()]
    assert [t for _, t, _ in msgs] == sorted(t for _, t, _ in msgs)
    assert msgs[0] == ("/a", 0, b'{"k": 0}') and msgs[-1] == ("/a", 99_000, b'{"late": 1}')
    assert sum(t == "/b" for t, _, _ in msgs) == 10
    assert [m.name for m in seeking.iter_metadata()] == ["scenario"]
    (att,) = list(seeking.iter_attachments())
    assert att.name == "course.csv" and att.data == b"t_s,x\n0,1\n"
    streamed = [m.data for _, _, m in NonSeekingReader(io.BytesIO(data), validate_crcs=True)
                .iter_messages(log_time_order=False)]  # fmt: skip
    assert sorted(streamed) == sorted(d for _, _, d in msgs)
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    footer = records[-1]
    assert type(footer).__name__ == "Footer"
    # The summary's CRC (the library does not check it): from the summary's start through the
    # footer's summary offset field.
    at = len(data) - 8 - 29
    assert zlib.crc32(data[footer.summary_start : at + 25]) == footer.summary_crc


def test_a_file_cut_after_a_flush_reads_up_to_it() -> None:
    """A process killed after a flush leaves the chunks flushed: 30 + 10 messages."""
    data, cut = _file("zstd")
    got = []
    with pytest.raises(Exception):  # noqa: B017, PT011 - the cut end, as the library says it
        for _, _, m in NonSeekingReader(io.BytesIO(data[:cut])).iter_messages(log_time_order=False):
            got.append(m)
    assert len(got) == 40
