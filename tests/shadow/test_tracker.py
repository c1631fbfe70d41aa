"""The twin fed a cell's stream gives the residual the offline replay gives (within 5 %), stays
in step through loss and jitter and says so, raises the residual alarm within 3 samples of a
2 mm jump in the head's measurement and the silence alarm once the stream stops, and its
recording reads back as a cell log that replays and identifies like any other."""

from __future__ import annotations

import io
import json
import random

import numpy as np
import pytest

from tests.shadow.conftest import HIDDEN
from twin.logs import CellLog, log_from_bytes
from twin.logs.schema import HEADER
from twin.model.pose_error import AXES
from twin.replay.fidelity import fidelity
from twin.replay.log_course import log_course
from twin.shadow.alarms import AlarmLimits
from twin.shadow.fake_cell import FakeCellOptions, messages
from twin.shadow.feed import StreamHealth
from twin.shadow.recording import ShadowRecording
from twin.shadow.tracker import ShadowTwin
from twin.shadow.wire import Packet, parse

TRUE_CELL = {"calib_error": HIDDEN["calib_error"], "latency_ms": HIDDEN["latency_ms"]}


def _packets(
    log: CellLog, o: FakeCellOptions, loss: float = 0.0, jitter_s: float = 0.0
) -> list[Packet]:
    """The fake cell's messages parsed as the feed would, after loss and jitter (reordering)."""
    rng = random.Random(7)
    out, refl = [], None
    timed = []
    for t, data in messages(log, o):
        p = parse(data, "127.0.0.1", refl)
        if p.topic == HEADER:
            refl = p.payload.reflectors  # type: ignore[union-attr]
        elif rng.random() < loss:
            continue
        timed.append((t + rng.uniform(0.0, jitter_s), p))
    timed.sort(key=lambda x: x[0])
    out = [p for _, p in timed]
    return out


def _feed(twin: ShadowTwin, packets: list[Packet]) -> None:
    for p in packets:
        twin.take([(0.0, p)])


def _rmse(doc: dict, obj: str) -> np.ndarray:  # type: ignore[type-arg]
    return np.array([doc[obj][a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"] for a in AXES])


@pytest.mark.parametrize("values", [{}, TRUE_CELL], ids=["nominal", "true cell"])
def test_the_live_residual_matches_the_offline_replay(hidden_log: CellLog, values: dict) -> None:  # type: ignore[type-arg]
    """Per object and axis, the fed twin's residual RMSE is the replay's within 5 %."""
    twin = ShadowTwin(values)
    try:
        _feed(twin, _packets(hidden_log, FakeCellOptions()))
        live = twin.summary()["residual"]
    finally:
        twin.close()
    offline = fidelity(hidden_log, log_course(hidden_log, values)).document()
    assert live["compared"] == offline["compared"]
    for o in ("platform", "head"):
        np.testing.assert_allclose(_rmse(live, o), _rmse(offline, o), rtol=0.05)
    if not values:  # the nominal cell: the hidden 8, -5, 2 mm shows in the head's residual
        assert _rmse(live, "head")[0] == pytest.approx(8.0, abs=0.5)


def test_with_loss_and_jitter_the_twin_stays_in_step_and_counts_the_gaps(
    hidden_log: CellLog,
) -> None:
    """5 % loss and 20 ms of jitter: lost joint samples are filled in, none is dropped as late,
    the twin's time ends at the cell's last sample and the residual stays at the noise."""
    twin = ShadowTwin(TRUE_CELL)
    try:
        _feed(twin, _packets(hidden_log, FakeCellOptions(), loss=0.05, jitter_s=0.02))
        doc = twin.summary()
        lag = twin.lag_ms()
    finally:
        twin.close()
    c = doc["counts"]
    n = hidden_log.n_joint_samples
    assert c["filled"] > 0 and c["joints"] + c["filled"] == pytest.approx(n, abs=2)
    assert c["late_joints"] == 0
    assert lag is not None and abs(lag) <= 30.0  # within one sample period
    assert np.linalg.norm(_rmse(doc["residual"], "head")[:3]) < 1.0


def test_a_2_mm_jump_raises_the_residual_alarm_within_3_samples(hidden_log: CellLog) -> None:
    """The head's measured x jumps 2 mm at t = 2 s; the alarm names the residual within three
    measurements of it, and none was raised before."""
    jump_at = 2.0
    twin = ShadowTwin(TRUE_CELL, AlarmLimits(residual_mm=1.5))
    try:
        _feed(twin, _packets(hidden_log, FakeCellOptions(jump_mm=2.0, jump_at_s=jump_at)))
        events = [a for a in twin.alarms.events if a.kind == "residual" and a.raised]
    finally:
        twin.close()
    assert events, "no residual alarm"
    first = events[0]
    assert first.cell_time_s is not None and first.cell_time_s >= jump_at
    after = hidden_log.exposure_s[hidden_log.exposure_s >= jump_at]
    assert first.cell_time_s <= after[2] + 1e-9
    assert "the twin and the cell part" in first.text() and "mm" in first.text()


def test_silence_and_hidden_reflectors_raise_their_alarms_and_clear(hidden_log: CellLog) -> None:
    """A stream silent past the limit raises 'silent', a message clears it; with a tiny hidden
    limit a reflector that turns away raises 'hidden'."""
    twin = ShadowTwin(TRUE_CELL, AlarmLimits(hidden_s=0.05))
    try:
        packets = _packets(hidden_log, FakeCellOptions())
        _feed(twin, packets)
        h = StreamHealth(1, 0.0, 0, 0, 0, None, None, 1.2, {}, {}, 0, "udp://127.0.0.1:1")
        twin.tick(h)
        assert any(k == "silent" for k, _ in twin.alarms.standing())
        assert "the cell is silent" in twin.snapshot(h).standing
        twin.tick(h._replace(silent_s=0.01))
        assert not any(k == "silent" for k, _ in twin.alarms.standing())
        assert any(a.kind == "hidden" for a in twin.alarms.events)
    finally:
        twin.close()


def test_a_recorded_session_replays_and_identifies(hidden_log: CellLog) -> None:
    """The session's recording is a cell log: it reads back with the stream's samples, and
    identification finds the hidden base error from it."""
    from twin.model.cell import nominal_cell
    from twin.replay.identify import identify

    buf = io.BytesIO()
    rec = ShadowRecording(buf)
    twin = ShadowTwin({}, recorder=rec)
    try:
        _feed(twin, _packets(hidden_log, FakeCellOptions()))
    finally:
        twin.close()
        rec.close()
    log = log_from_bytes(buf.getvalue(), "shadow.mcap")
    assert log.n_joint_samples == hidden_log.n_joint_samples
    assert len(log.seq) == len(hidden_log.seq)
    found = identify(log, nominal_cell())
    assert found.get("base_dx").value == pytest.approx(8.0, abs=0.3)
    from mcap.reader import make_reader

    topics = {c.topic for _, c, _ in make_reader(io.BytesIO(buf.getvalue())).iter_messages()}
    assert {"/shadow/residual", "/shadow/alarm"} <= topics
    alarms = [
        json.loads(m.data)
        for _, c, m in make_reader(io.BytesIO(buf.getvalue())).iter_messages()
        if c.topic == "/shadow/alarm"
    ]
    assert any(a["kind"] == "residual" and a["raised"] for a in alarms)


def test_a_log_converted_from_csv_plays_the_same(hidden_log: CellLog) -> None:
    """A cell's log in the wide CSV layout, played by the fake cell, gives the same residual
    as its MCAP original."""
    from twin.logs import log_from_csv, log_to_csv

    csv_log = log_from_csv(log_to_csv(hidden_log), "cell.csv")
    docs = []
    for log in (hidden_log, csv_log):
        twin = ShadowTwin(TRUE_CELL)
        try:
            _feed(twin, _packets(log, FakeCellOptions()))
            docs.append(twin.summary()["residual"])
        finally:
            twin.close()
    for o in ("platform", "head"):
        np.testing.assert_allclose(_rmse(docs[1], o), _rmse(docs[0], o), rtol=1e-6)


def test_the_lag_counts_what_waits_in_the_feed(hidden_log: CellLog) -> None:
    """Fed half the stream while the feed has received it all, the twin says it is behind by
    the cell time between the two; fed everything, by less than a sample period."""
    packets = _packets(hidden_log, FakeCellOptions())
    twin = ShadowTwin(TRUE_CELL)
    try:
        _feed(twin, packets[: len(packets) // 2])
        end = float(hidden_log.t_s[-1])
        h = StreamHealth(1, 0.0, 0, 0, 0, None, None, 0.0, {}, {}, 0, "udp://x:1", end)
        lag = twin.lag_ms(h)
        assert lag is not None and lag > 1000.0 * (end - hidden_log.t_s[-1] / 2) - 100
        _feed(twin, packets[len(packets) // 2 :])
        lag = twin.lag_ms(h)
        assert lag is not None and 0.0 <= lag <= 30.0
        assert twin.snapshot(h).limits == twin.limits
    finally:
        twin.close()
