"""The Shadow folder shows what a shadow snapshot says (status, the twin's lag, the stream's health,
the alarms standing in bold and the events newest first, the residual and relative error plots
without their unmeasured rows, the cell as measured and the twin in the scene), builds its alarm
limit fields from ``AlarmLimits``' metadata, posts good limits and refuses bad ones with their
ranges, starts and stops a recording and offers it for download, and never raises into the
shadow thread (a real viser server and scene, a stand-in session, no page)."""

from __future__ import annotations

import html
import re
from collections.abc import Iterator
from dataclasses import fields
from typing import Any, NamedTuple

import numpy as np
import pytest
import viser

from twin.model.cell import nominal_cell
from twin.shadow.alarms import AlarmLimits, limit_range
from twin.shadow.feed import LOOPBACK, StreamHealth, parse_address
from twin.shadow.runner import ShadowConfig
from twin.shadow.tracker import ShadowSnapshot
from twin.web.panel.context import PanelContext
from twin.web.panel.shadow_folder import NO_ALARM, RECORDING_NAME, ShadowFolder
from twin.web.scene import CellScene


def _text(markdown: str) -> str:
    """Markdown's text as the page shows it (``plain``'s escapes undone)."""
    return html.unescape(re.sub(r"\\([!-/:-@\[-`{-~])", r"\1", markdown))


class _Feed(NamedTuple):
    address: str


class _Shadow:
    """What the folder uses of a ShadowSession: config, feed address, post, recording state."""

    def __init__(self) -> None:
        self.config = ShadowConfig(
            parse_address("udp://127.0.0.1:7400"), LOOPBACK, {}, AlarmLimits()
        )
        self.feed = _Feed("udp://127.0.0.1:7400")
        self.posted: list[tuple[str, Any]] = []
        self.recording = False
        self.recorded: bytes | None = None

    def post(self, what: str, arg: Any = None) -> None:
        self.posted.append((what, arg))


class _Event:
    client = None


Said = list[tuple[str, str, bool]]


@pytest.fixture
def folder(server: viser.ViserServer) -> Iterator[tuple[ShadowFolder, _Shadow, Said]]:
    cell = nominal_cell()
    ctx = PanelContext(server, cell, CellScene(server, cell, None))
    said: Said = []
    ctx.notify = lambda client, title, body, error=False, max_len=300: said.append(  # type: ignore[method-assign]
        (title, body, error)
    )
    shadow = _Shadow()
    with server.gui.add_folder("Shadow"):
        f = ShadowFolder(ctx, server.gui, shadow)  # type: ignore[arg-type]
    yield f, shadow, said


def _health(silent_s: float = 0.01) -> StreamHealth:
    return StreamHealth(
        received=1234,
        rate_hz=133.0,
        lost=2,
        reordered=1,
        duplicates=0,
        latency_ms=31.0,
        latency_last_ms=30.0,
        silent_s=silent_s,
        bad={"malformed": 3},
        examples={"malformed": "not JSON: <b>x</b>"},
        queued=0,
        address="udp://127.0.0.1:7400",
    )


def _snapshot(k: int = 50, standing: tuple[str, ...] = (), t0: float = 0.0) -> ShadowSnapshot:
    t = t0 + 0.03 * np.arange(k)
    head = np.tile([0.1, -0.2, 0.3, 0.01, 0.02, 0.03], (k, 1))
    head[5] = np.nan  # a measurement without the head
    rel = np.tile([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], (k, 1))
    rel[7] = np.nan
    T = np.eye(4)
    T[:3, 3] = (0.5, 0.1, 0.8)
    return ShadowSnapshot(
        status="following semicircle on D: cell t = 1.50 s",
        health=_health(),
        lag_ms=12.0,
        t=t,
        residual={"platform": np.zeros((k, 6)), "head": head},
        relative_error=rel,
        placement={},
        cell_pb={"platform": np.eye(4), "head": T},
        twin_pb={"platform": np.eye(4), "head": T},
        standing=standing,
        events=("ALARM first", "cleared: first", "ALARM second"),
        counts={"joints": 150, "filled": 1, "late_joints": 0, "compared": k, "too_old": 0},
    )


def test_a_snapshot_is_shown_in_the_folder_the_plots_and_the_scene(
    folder: tuple[ShadowFolder, _Shadow, Said],
) -> None:
    """Status, lag, the latest residual and relative error, the health lines (a bad message's
    example escaped), no alarm, events newest first, plots without the unmeasured rows, and the
    cell as measured and the twin in the scene."""
    f, _, _ = folder
    f.show(_snapshot())
    status = _text(f.status.content)
    assert "**Shadow**: following semicircle on D" in status
    assert "lag behind the cell: 12 ms" in status
    assert "head residual now (cell minus twin): x 0.10, y -0.20, z 0.30 mm" in status
    assert "relative error now (measured): x 1.00, y 2.00, z 3.00 mm" in status
    health = _text(f.health.content)
    assert "1,234 messages" in health and "lost 2, reordered 1, repeated 0" in health
    assert "latency exposure to arrival 31 ms" in health and "<b>" not in f.health.content
    assert (
        "3 messages that are not JSON objects of the wire format (first: not JSON: <b>x</b>)"
        in health
    )
    assert f.alarms.content == NO_ALARM
    events = _text(f.events.content)
    assert events.endswith("- ALARM second\n- cleared: first\n- ALARM first")
    assert len(f.plot_res_pos.data[0]) == 49 and len(f.plot_rel_ang.data[0]) == 49
    assert np.all(np.isfinite(np.concatenate(f.plot_res_pos.data)))
    cell = f.ctx.scene._pairs["shadow_cell"]
    twin = f.ctx.scene._pairs["shadow_twin"]
    assert cell["head"].visible and twin["platform"].visible
    assert np.allclose(cell["platform"].position, (0.0, 0.0, 0.0))


def test_a_standing_alarm_shows_at_once_in_bold(
    folder: tuple[ShadowFolder, _Shadow, Said],
) -> None:
    """The alarms are not throttled as the text and plots are: the next snapshot shows them."""
    f, _, _ = folder
    f.show(_snapshot())
    f.show(_snapshot(standing=("the cell is silent",)))
    assert f.alarms.content == "**ALARM: the cell is silent**"
    f.show(_snapshot())
    assert f.alarms.content == NO_ALARM


def test_the_limit_fields_come_from_the_limits_metadata(
    folder: tuple[ShadowFolder, _Shadow, Said],
) -> None:
    """One field per limit, labelled by its text, unit and range; latency's 0 is the margin."""
    f, _, _ = folder
    assert list(f.fields) == [x.name for x in fields(AlarmLimits)]
    res = f.fields["residual_mm"]
    assert res.label == "Alarm when the head's residual passes [mm], [0.01,\u00a01000]"
    assert res.value == AlarmLimits().residual_mm
    lat = f.fields["latency_ms"]
    assert (
        lat.label == "Alarm when latency passes [ms] (0: the method's margin), 0 or [1,\u00a010000]"
    )
    assert lat.value == 0.0
    assert limit_range("latency_ms").text() in (lat.hint or "")


def test_good_limits_are_posted_and_bad_ones_refused_with_their_ranges(
    folder: tuple[ShadowFolder, _Shadow, Said],
) -> None:
    """Apply posts ('limits', AlarmLimits) (0 latency: None); two values out of range are both
    named with their ranges, nothing is posted and the fields show the limits in use again."""
    f, shadow, said = folder
    f.fields["residual_mm"].value = 3.0
    assert f.apply.label.endswith("values typed, not applied yet")
    f.apply.value = True  # a click
    assert shadow.posted == [("limits", AlarmLimits(residual_mm=3.0))]
    assert said[-1][0] == "Alarm limits applied" and f.apply.label == "Apply alarm limits"
    f.fields["silent_s"].value = 0.0
    f.fields["latency_ms"].value = 0.5
    f.apply.value = True
    title, body, red = said[-1]
    assert title == "Alarm limits refused" and red
    assert "Alarm when the cell is silent for must be in [0.1, 60] s, got 0.0" in body
    assert "Alarm when latency passes must be 0 (the method's margin) or in [1, 10000] ms" in body
    assert len(shadow.posted) == 1
    assert f.fields["silent_s"].value == 1.0 and f.fields["residual_mm"].value == 3.0
    f.fields["latency_ms"].value = 80.0
    f.apply.value = True
    assert shadow.posted[-1] == ("limits", AlarmLimits(residual_mm=3.0, latency_ms=80.0))


def test_a_recording_is_started_stopped_and_offered_for_download(
    folder: tuple[ShadowFolder, _Shadow, Said],
) -> None:
    """Record posts 'record', the button then says Stop; stopped, the download is enabled."""
    f, shadow, _ = folder
    assert f.download.disabled
    f.record.value = True
    assert shadow.posted == [("record", None)]
    shadow.recording = True
    f._text_at = -1e9
    f.show(_snapshot())
    assert f.record.label == "Stop recording"
    f.record.value = True
    assert shadow.posted[-1] == ("stop recording", None)
    shadow.recording, shadow.recorded = False, b"MCAP"
    f._text_at = -1e9
    f.show(_snapshot())
    assert f.record.label.startswith("Record") and not f.download.disabled
    assert RECORDING_NAME in f.download.label


def test_a_failing_update_is_logged_once_and_never_raised(
    folder: tuple[ShadowFolder, _Shadow, Said], capfd: pytest.CaptureFixture[str]
) -> None:
    """A snapshot the folder cannot show: the bug goes to the server's log, once; the caller
    (the shadow thread) sees nothing; a good snapshot is shown afterwards."""
    f, _, _ = folder
    broken = _snapshot()._replace(relative_error=None)
    f.show(broken)  # type: ignore[arg-type]
    f.show(broken)  # type: ignore[arg-type]
    err = capfd.readouterr().err
    assert err.count("the Shadow folder's update failed (a bug") == 1
    f._text_at = -1e9
    f.show(_snapshot(standing=("the cell is silent",)))
    assert "silent" in f.alarms.content
