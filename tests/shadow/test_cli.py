"""`app.py shadow` follows a fake cell over 127.0.0.1 at real time (times two) to the offline
replay's residual within 5 %, says "silent" within 1.5 s of the stream's end, records the
session; bad options of shadow, fake-cell and serve --shadow are refused with one line."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.shadow.test_tracker import TRUE_CELL, _rmse
from twin.logs import CellLog, read_cell_log
from twin.replay.fidelity import fidelity
from twin.replay.log_course import log_course
from twin.shadow.fake_cell import FakeCellOptions, play
from twin.shadow.feed import parse_address

ROOT = Path(__file__).resolve().parents[2]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _app(*words: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(ROOT / "app.py"), *words],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def test_shadow_follows_a_fake_cell_over_udp(
    hidden_log: CellLog, hidden_log_path: Path, tmp_path: Path
) -> None:
    """The headless twin, fed the log at twice real time, matches the replay's residual, raises
    'silent' once the stream ends, and its recording is a cell log of the stream."""
    scenario = tmp_path / "true.toml"
    scenario.write_text(f"calib_error = [{TRUE_CELL['calib_error']}]\nlatency_ms = 60\n")
    port = _free_udp_port()
    out, rec = tmp_path / "out", tmp_path / "session.mcap"
    proc = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "app.py"),
            "shadow",
            f"udp://127.0.0.1:{port}",
            "--shadow-scenario",
            str(scenario),
            "--out",
            str(out),
            "--record",
            str(rec),
            "--end-when-silent",
            "1.5",
            "--duration",
            "120",
        ],
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        assert "listening on udp://127.0.0.1:" in line, line
        sent = play(
            hidden_log, parse_address(f"udp://127.0.0.1:{port}"), FakeCellOptions(speed=2.0)
        )
        rest = proc.communicate(timeout=60)[1]
    finally:
        proc.kill()
        proc.wait(10)
    assert proc.returncode == 0, rest
    assert "ALARM the cell is silent" in rest
    doc = json.loads((out / "summary.json").read_text())
    assert doc["stream"]["received"] == sent["sent"] and doc["stream"]["lost"] == 0
    offline = fidelity(hidden_log, log_course(hidden_log, TRUE_CELL)).document()
    for o in ("platform", "head"):
        np.testing.assert_allclose(_rmse(doc["residual"], o), _rmse(offline, o), rtol=0.05)
    silent = [a for a in doc["alarms"] if a["kind"] == "silent" and a["raised"]]
    assert len(silent) == 1 and silent[0]["value"] <= 1.5
    back = read_cell_log(rec)
    assert back.n_joint_samples == hidden_log.n_joint_samples


def test_fake_cell_is_bounded_in_time(hidden_log_path: Path) -> None:
    """fake-cell at 20 times real time to a port no one listens on ends on its own."""
    t0 = time.monotonic()
    r = _app(
        "fake-cell",
        str(hidden_log_path),
        "--to",
        f"udp://127.0.0.1:{_free_udp_port()}",
        "--speed",
        "20",
    )
    assert r.returncode == 0, r.stderr
    assert "sent" in r.stderr and time.monotonic() - t0 < 30


@pytest.mark.parametrize(
    ("words", "says"),
    [
        (
            ["shadow", "--out", "x", "--alarm-residual-mm", "0"],
            "--alarm-residual-mm must be in [0.01, 1000] mm",
        ),
        (["shadow", "udp://127.0.0.1:99999", "--out", "x"], "udp://HOST:PORT"),
        (["shadow", "--out", "x", "--shadow-allow", "everyone"], "--shadow-allow"),
        (["shadow", "--out", "x", "--identified", "/nonexistent"], "--identified"),
        (["fake-cell", "nolog.mcap", "--speed", "500"], "--speed must be in (0, 100]"),
        (["fake-cell", "nolog.mcap"], "nolog.mcap: no such file"),
        (["serve", "--alarm-silent-s", "2"], "need --shadow"),
    ],
)
def test_bad_shadow_options_are_one_line(words: list[str], says: str, tmp_path: Path) -> None:
    """Exit 2 and one error line naming the option and its range."""
    r = _app(*[w if w != "x" else str(tmp_path / "o") for w in words], timeout=30)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and says in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_a_taken_port_is_refused(tmp_path: Path) -> None:
    """A UDP port already bound by another program: one line, exit 2."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = _app("shadow", f"udp://127.0.0.1:{port}", "--out", str(tmp_path / "o"), timeout=30)
    assert r.returncode == 2 and "cannot listen there" in r.stderr, r.stderr
