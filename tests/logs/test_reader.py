"""A cell log that no analysis can go on with is refused with one message naming the file, the
topic or column, the sample and the fix; one it can go on with (dropouts, gaps) is read with a
warning that counts them; nothing is filled in."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

from twin.logs import CellHeader, CellLog, CellLogError, check_log, log_from_bytes, log_to_csv
from twin.logs.schema import HEADER, JOINTS, MEASUREMENT, TOPICS


def _log(n: int = 50) -> CellLog:
    """A small log made up here: both robots still, both objects seen at every sample."""
    t = np.arange(n) * 0.03
    pose = np.tile([0.1, 0.2, 2.5, 0.0, 0.0, 0.0, 1.0], (n, 1))
    header = CellHeader(
        "semicircle", "d_prism", "afp-twin nominal", 0.03, 0.03, 0.3, {"platform": 4, "head": 5},
        "a test",
    )  # fmt: skip
    return check_log(
        CellLog(
            header=header,
            seq=np.arange(n, dtype=np.int64),
            exposure_s=t - 0.03,
            arrival_s=t,
            pose_ps={"platform": pose.copy(), "head": pose + [0, 0, 0.1, 0, 0, 0, 0]},
            seen={"platform": np.ones((n, 4), bool), "head": np.ones((n, 5), bool)},
            t_s=t,
            q_cranks=np.zeros((n, 6)),
            u_cranks=np.zeros((n, 6)),
            theta=np.zeros(n),
            u_stage=np.zeros(n),
            q_arm=np.full((n, 6), 0.5),
            u_arm=np.zeros((n, 6)),
            source="made.csv",
        )
    )


def _csv(log: CellLog) -> list[str]:
    return log_to_csv(log).splitlines()


def _read(lines: list[str]) -> CellLog:
    return log_from_bytes(("\n".join(lines) + "\n").encode(), "log.csv")


def test_a_good_log_reads_without_a_warning() -> None:
    """The made-up log through its CSV: the same samples, no warning."""
    log = _read(_csv(_log()))
    assert log.n_measurements == 50 and log.n_joint_samples == 50 and log.warnings == ()


def _swap(L: list[str], c: int) -> list[str]:
    return L[: c + 2] + [L[c + 3], L[c + 2]] + L[c + 4 :]


def _row(L: list[str], c: int, fn: object) -> list[str]:
    """The file with its 7th data row edited (line c + 8 of the file)."""
    return L[: c + 7] + [fn(L[c + 7])] + L[c + 8 :]  # type: ignore[operator]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_swap, "sample 2: exposure_time_s 0 s does not come after the previous 0.03 s"),
        (lambda L, c: [x for x in L if not x.startswith("# course_start_s")], "header lines lack course_start_s"),
        (lambda L, c: L[:c] + [L[c].replace("arm_encoder_3_rad", "arm_enc_3")] + L[c + 1:], "the columns lack arm_encoder_3_rad"),
        (lambda L, c: _row(L, c, lambda r: r.replace("0.5", "nan", 1)), "column arm_encoder_1_rad: 'nan' is not finite"),
        (lambda L, c: _row(L, c, lambda r: r.replace("0.5", "28.6", 1)), None),
        (lambda L, c: _row(L, c, lambda r: r + ",1"), "47 fields, the column line has 46"),
        (lambda L, c: _row(L, c, lambda r: r[:-1]), "give one digit per reflector (5)"),
    ],
)  # fmt: skip
def test_a_broken_csv_log_is_refused_with_where_and_fix(edit: object, message: str | None) -> None:
    """Time going backwards, a header line or column missing, a NaN, an extra field, a seen
    string of the wrong length: one CellLogError each, naming the place (an angle of 28.6 rad
    is read: still radians)."""
    lines = _csv(_log())
    c = next(i for i, x in enumerate(lines) if x.startswith("time_s,"))
    lines = edit(lines, c)  # type: ignore[operator]
    if message is None:
        _read(lines)
        return
    with pytest.raises(CellLogError) as e:
        _read(lines)
    assert message in str(e.value) and str(e.value).startswith("log.csv"), str(e.value)


def test_wrong_units_and_repeated_sequence_numbers_are_refused() -> None:
    """Poses in millimetres, encoders in degrees, a measurement repeated: each refused saying
    what to fix."""
    log = _log()
    in_mm = {o: np.column_stack([p[:, :3] * 1e3, p[:, 3:]]) for o, p in log.pose_ps.items()}
    mm = CellLog(**{**log.__dict__, "pose_ps": in_mm})
    with pytest.raises(CellLogError, match=r"not metres \(millimetres\?\)"):
        check_log(mm)
    deg = CellLog(**{**log.__dict__, "q_arm": log.q_arm * 0 + 250.0})
    with pytest.raises(CellLogError, match=r"not radians \(degrees\?\)"):
        check_log(deg)
    seq = log.seq.copy()
    seq[10] = seq[9]
    with pytest.raises(CellLogError, match=r"sample 10: seq 9 does not follow 9"):
        check_log(CellLog(**{**log.__dict__, "seq": seq}))


def test_dropouts_and_gaps_are_read_with_a_warning_that_counts_them() -> None:
    """15 of 50 samples without the head, and one gap of 10 samples: read, with warnings that
    count them; the lost poses stay NaN."""
    log = _log()
    head = log.pose_ps["head"].copy()
    head[5:20] = np.nan
    keep = np.r_[0:30, 40:50]
    cut = {
        k: (v[keep] if isinstance(v, np.ndarray) and len(v) == 50 else v)
        for k, v in log.__dict__.items()
    }
    cut["pose_ps"] = {"platform": log.pose_ps["platform"][keep], "head": head[keep]}
    cut["seen"] = {o: s[keep] for o, s in log.seen.items()}
    out = check_log(CellLog(**{**cut, "warnings": ()}))
    text = " ".join(out.warnings)
    assert "head not measured in 15 of 40 samples (38 %)" in text
    assert "1 gap(s) in the joint samples" in text and np.isnan(out.pose_ps["head"][5:20]).all()


def _mcap(messages: dict[str, list[dict[str, object]]]) -> bytes:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    for topic, docs in messages.items():
        sid = w.register_schema(
            TOPICS[topic]["title"], "jsonschema", json.dumps(TOPICS[topic]).encode()
        )
        cid = w.register_channel(topic, "json", sid)
        for i, d in enumerate(docs):
            w.add_message(cid, i * 30_000_000, json.dumps(d).encode(), i * 30_000_000)
    w.finish()
    return buf.getvalue()


def test_an_mcap_log_with_a_topic_missing_or_a_wrong_joint_count_is_refused(
    tmp_path: Path,
) -> None:
    """No joints topic; a joints message with five crank encoders: each one message naming the
    topic, the message and the field."""
    log = _log(5)
    header = log.header.document()
    meas = [
        {
            "seq": i,
            "exposure_time_s": i * 0.03,
            "arrival_time_s": i * 0.03 + 0.03,
            "objects": {
                o: {"pose": None, "seen": [False] * log.header.reflectors[o]}
                for o in ("platform", "head")
            },
        }
        for i in range(5)
    ]
    with pytest.raises(CellLogError, match=rf"no message on topic {JOINTS}"):
        log_from_bytes(_mcap({HEADER: [header], MEASUREMENT: meas}), "a.mcap")
    joint = {
        "time_s": 0.0,
        "leader": {"crank_command_rad_s": [0] * 6, "crank_encoder_rad": [0] * 5,
                   "stage_command_rad_s": 0, "stage_encoder_rad": 0},
        "follower": {"joint_command_rad_s": [0] * 6, "joint_encoder_rad": [0] * 6},
    }  # fmt: skip
    with pytest.raises(CellLogError) as e:
        log_from_bytes(_mcap({HEADER: [header], MEASUREMENT: meas, JOINTS: [joint]}), "b.mcap")
    assert f"b.mcap, topic {JOINTS}, message 0, leader, field crank_encoder_rad: holds 5" in str(
        e.value
    )
    with pytest.raises(CellLogError, match="not an MCAP file"):
        log_from_bytes(b"garbage", "c.mcap")


def _bomb(sizes: list[int], topic: str = "/tf") -> bytes:
    """An MCAP file of one message per chunk, each ``size`` bytes of one repeated character
    compressed with zstd (a few kB on disk each)."""
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD, chunk_size=1 << 20)
    w.start()
    cid = w.register_channel(topic, "json", 0)
    for i, size in enumerate(sizes):
        w.add_message(cid, i, b'"' + b"0" * (size - 2) + b'"', i)
    w.finish()
    return buf.getvalue()


def test_a_compression_bomb_is_refused_from_what_its_chunks_announce() -> None:
    """A chunk that announces more than 64 MiB decompressed, or chunks that together announce
    more than 64 times the file (and 64 MiB), are refused before they are decompressed; a cell
    topic's message over 1 MiB is refused by its topic and number."""
    one = _bomb([70 << 20])
    assert len(one) < 100_000
    with pytest.raises(CellLogError, match=r"^one\.mcap: a chunk announces 7[0-9,]+ bytes once"):
        log_from_bytes(one, "one.mcap")
    many = _bomb([40 << 20, 40 << 20])
    with pytest.raises(CellLogError, match=r"64 times the file in all"):
        log_from_bytes(many, "many.mcap")
    big = _bomb([2 << 20], topic=MEASUREMENT)
    with pytest.raises(CellLogError, match=rf"^big\.mcap, topic {MEASUREMENT}, message 0: 2,09"):
        log_from_bytes(big, "big.mcap")


def test_a_log_with_lz4_or_uncompressed_chunks_reads_as_the_twin_s_own() -> None:
    """The same log written with lz4, or no compression, reads back equal to the zstd one."""
    from twin.logs.writer import log_to_mcap

    log = _log(30)
    logs = []
    for compression in ("zstd", "lz4", ""):
        buf = io.BytesIO()
        log_to_mcap(log, buf, block=7, compression=compression)
        if compression:  # the chunks are compressed as asked
            assert compression.encode() in buf.getvalue()
        logs.append(log_from_bytes(buf.getvalue(), "x.mcap"))
    for other in logs[1:]:
        assert other.warnings == logs[0].warnings == ()
        np.testing.assert_array_equal(other.t_s, logs[0].t_s)
        np.testing.assert_array_equal(other.q_arm, logs[0].q_arm)
        np.testing.assert_array_equal(other.pose_ps["head"], logs[0].pose_ps["head"])
