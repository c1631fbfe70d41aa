"""A recorded run is a valid MCAP cell log: every message holds to its schema (Foxglove's under
their exact names), it has one joint sample per control sample, and the run's CSV figures come
back from it; the wide CSV layout holds the same log; a run killed mid-way leaves a readable
file."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from tests.cli import ROOT
from twin.logs import SCHEMAS, TOPICS, check_log, log_from_csv, log_to_csv, read_cell_log
from twin.logs.schema import JOINTS, MEASUREMENT, POSE_TOPICS, TF, TWIN_ERRORS
from twin.logs.writer import log_to_mcap
from twin.model.pose_error import pose_error_mm_deg
from twin.run.build import prepare_scenario
from twin.run.experiment import MethodRun, run_method
from twin.run.options import scenario_from_values
from twin.run.recording import record_paths


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, MethodRun]:
    """PBLF on 4 s of the semicircle with a base error, recorded."""
    sc = scenario_from_values({"methods": "pblf", "duration": 4, "calib_error": "5,-3,0"})
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    return path, run_method(prepare_scenario(sc), "pblf", record=path)


def test_every_message_holds_to_its_schema_under_its_exact_name(
    recorded: tuple[Path, MethodRun],
) -> None:
    """Each channel's schema is the one of its topic, Foxglove's named foxglove.*, and every
    message validates against it; the summary counts one joint message per sample."""
    path, run = recorded
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        names = {s.name for s in summary.schemas.values()}
        assert {"foxglove.FrameTransforms", "foxglove.PoseInFrame"} <= names
        assert names <= set(SCHEMAS)
        counts = {
            summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()
        }
        assert counts[JOINTS] == len(run.record) and counts[TWIN_ERRORS] == len(run.record)
        assert counts[MEASUREMENT] == len(run.record) - 1  # 30 ms latency: none at the first
        validators = {t: jsonschema.Draft7Validator(s) for t, s in TOPICS.items()}
        seen_topics = set()
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.name == TOPICS[channel.topic]["title"]
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            validators[channel.topic].validate(json.loads(message.data))
            seen_topics.add(channel.topic)
        assert {TF, *POSE_TOPICS.values()} <= seen_topics
        attachments = [a.name for a in reader.iter_attachments()]
        assert any(a.endswith(".csv") for a in attachments)
        assert any(a.endswith(".stl") for a in attachments)


def test_the_run_s_figures_come_back_from_its_log(recorded: tuple[Path, MethodRun]) -> None:
    """The true relative error of every sample and the measured poses of the run are in the
    log to its ten digits, and the joint samples are the run's own times."""
    path, run = recorded
    rec = run.record
    with path.open("rb") as f:
        errors = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages([TWIN_ERRORS])]
    e = np.array([d["relative_error_mm_deg"] for d in errors])
    np.testing.assert_allclose(
        e, pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true), rtol=1e-9, atol=1e-9
    )
    log = read_cell_log(path)
    np.testing.assert_allclose(log.t_s, rec.t, atol=1e-12)
    assert log.n_joint_samples == len(rec) and log.warnings == ()
    assert log.header.method == "pblf" and log.header.course == "semicircle"
    assert log.scenario_text is not None and "calib_error = [5.0, -3.0, 0.0" in log.scenario_text
    lost = ~log.measured("head")
    assert lost.sum() == rec.dropout[1:, 1].sum()  # the head's dropouts, sample by sample


def test_the_wide_csv_layout_holds_the_same_log(
    recorded: tuple[Path, MethodRun], tmp_path: Path
) -> None:
    """A log written as CSV reads back to the same streams, and that CSV log written as MCAP
    reads back to them again."""
    log = read_cell_log(recorded[0])
    text = log_to_csv(log)
    (tmp_path / "log.csv").write_text(text)
    back = read_cell_log(tmp_path / "log.csv")
    for name in ("t_s", "q_arm", "u_arm", "q_cranks", "theta", "exposure_s", "arrival_s"):
        np.testing.assert_allclose(getattr(back, name), getattr(log, name), rtol=1e-9, atol=0)
    for o in ("platform", "head"):
        np.testing.assert_array_equal(np.isnan(back.pose_ps[o]), np.isnan(log.pose_ps[o]))
        np.testing.assert_allclose(back.pose_ps[o], log.pose_ps[o], rtol=1e-9, equal_nan=True)
        np.testing.assert_array_equal(back.seen[o], log.seen[o])
    buf = io.BytesIO()
    log_to_mcap(check_log(log_from_csv(text, "log.csv")), buf)
    (tmp_path / "again.mcap").write_bytes(buf.getvalue())
    again = read_cell_log(tmp_path / "again.mcap")
    np.testing.assert_allclose(again.q_arm, log.q_arm, rtol=1e-9)
    assert again.n_measurements == log.n_measurements


def test_a_run_of_several_methods_records_one_log_each() -> None:
    """FILE.mcap for one method, FILE_<method>.mcap for several, _course<N> for a ply."""
    p = Path("out/run.mcap")
    assert record_paths(p, ("pblf",)) == {"pblf": p}
    assert record_paths(p, ("pblf", "nonc"))["nonc"] == Path("out/run_nonc.mcap")
    assert record_paths(p, ("pblf",), 2)["pblf"] == Path("out/run_course2.mcap")


def test_a_run_killed_mid_way_leaves_a_readable_log(tmp_path: Path) -> None:
    """SIGKILL during a recorded run (no summary, no footer written): the log reads up to its
    last whole block, with a warning that it ends mid-way."""
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "app.py"), "run", "--methods", "pblf", "--speed", "1",
         "--out", str(tmp_path / "o"), "--record", str(path)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    try:
        for line in proc.stderr:  # progress lines: "  pblf: 400/7554 samples (5 %)"
            m = re.search(r"pblf: (\d+)/", line)
            if m and int(m.group(1)) > 100:
                break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = read_cell_log(path)
    assert log.n_joint_samples >= 10 and log.n_joint_samples % 10 == 0
    assert any("ends mid-way" in w for w in log.warnings), log.warnings
    # The run's errors.png helper sees its run die and ends (it used to wait forever).
    assert _gone(str(tmp_path / "o"), 20.0), "a process of the killed run is still running"


def _gone(mark: str, within_s: float) -> bool:
    """No process whose command line holds ``mark`` is left after ``within_s`` seconds (any
    left are killed, so that a failure leaves nothing behind)."""
    t_end = time.monotonic() + within_s
    while True:
        left = [
            int(d.name)
            for d in Path("/proc").iterdir()
            if d.name.isdigit() and mark.encode() in _cmdline(d)
        ]
        if not left or time.monotonic() > t_end:
            break
        time.sleep(0.2)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    return not left


def _cmdline(d: Path) -> bytes:
    try:
        return (d / "cmdline").read_bytes()
    except OSError:
        return b""
