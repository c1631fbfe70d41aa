"""Benchmark: the shadow feed at ten times a cell's rate, and 1,000 malformed datagrams.

Run: ``python -m tests.bench.bench_shadow``. Lines:

* ``rate``: a twin-made log (PBLF-FF, 30 s of course) played by the fake cell over UDP on
  127.0.0.1 at 5x real time (its joint samples and measurements together: about 330 messages a
  second) to a ``ShadowSession`` comparing with the true cell. It reports the messages a second
  sent, when the twin had caught up (its header's course planned, nothing waiting), its lag
  behind the cell from then on (the latest cell time received minus the twin's, in each
  published snapshot: median, 99th percentile, max; and when the last
  message arrived, with the wall time until the twin had taken everything), the largest queue
  seen, the messages lost, and the residual against the offline replay's.
* ``malformed``: 1,000 datagrams each of several kinds (garbage, oversized, wrong version, bad
  fields) sent to a running session; its process's resident memory before and after, and that
  it still follows a good stream afterwards.
"""

from __future__ import annotations

import json
import resource
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from twin.logs import read_cell_log
from twin.model.pose_error import AXES
from twin.replay.fidelity import fidelity
from twin.replay.log_course import log_course
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.options import scenario_from_values
from twin.shadow.alarms import AlarmLimits
from twin.shadow.fake_cell import FakeCellOptions, play
from twin.shadow.feed import LOOPBACK, parse_address
from twin.shadow.runner import ShadowConfig, ShadowSession
from twin.shadow.tracker import ShadowSnapshot
from twin.shadow.wire import MAX_MESSAGE_BYTES

TRUE = {"calib_error": "8,-5,2,0,0,0", "latency_ms": 60}


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _log(tmp: Path) -> Path:
    sc = scenario_from_values({**TRUE, "methods": "pblf_ff", "duration": 30, "seed": 1})
    path = tmp / "cell.mcap"
    run_method(prepare_scenario(sc), "pblf_ff", record=path)
    return path


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        path = _log(Path(d))
        log = read_cell_log(path)
        offline = fidelity(log, log_course(log, TRUE)).document()
        config = ShadowConfig(parse_address("udp://127.0.0.1:0"), LOOPBACK, TRUE, AlarmLimits())
        biggest = [0]
        lags: list[float] = []
        caught_up: list[float] = []

        def seen(snap: ShadowSnapshot) -> None:
            # From when the twin first has nothing waiting (the header's course planned and the
            # messages that came meanwhile taken) on.
            if snap.lag_ms is None or snap.health is None:
                return
            if not caught_up and snap.health.queued == 0 and snap.counts["compared"]:
                caught_up.append(time.monotonic())
            if caught_up:
                lags.append(snap.lag_ms)

        session = ShadowSession(config, on_snapshot=seen)

        def watch(stop: threading.Event) -> None:
            while not stop.is_set():
                biggest[0] = max(biggest[0], session.feed.health().queued)
                time.sleep(0.01)

        stop = threading.Event()
        watcher = threading.Thread(target=watch, args=(stop,), daemon=True)
        watcher.start()
        t0 = time.monotonic()
        sent = play(log, session.feed.address, FakeCellOptions(speed=5.0))
        t_sent = time.monotonic()
        lag_ms = session.twin.lag_ms()
        while session.feed.health().queued or session.feed.health().received < sent["sent"]:
            if time.monotonic() - t_sent > 30:
                break
            time.sleep(0.001)
        drained_ms = (time.monotonic() - t_sent) * 1e3
        stop.set()
        session.stop()
        doc = session.summary()
        live = doc["residual"]["head"]
        ratio = {
            a: live[a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"]
            / offline["head"][a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"]
            for a in AXES
        }
        print(
            json.dumps(
                {
                    "bench": "shadow_rate",
                    "messages": sent["sent"],
                    "messages_per_s": round(sent["sent"] / (t_sent - t0), 1),
                    "lost": doc["stream"]["lost"],
                    "lag_at_last_ms": lag_ms,
                    "drained_after_last_ms": round(drained_ms, 1),
                    "largest_queue": biggest[0],
                    "caught_up_after_s": round(caught_up[0] - t0, 2),
                    "lag_median_ms": round(float(np.median(lags)), 1),
                    "lag_p99_ms": round(float(np.percentile(lags, 99)), 1),
                    "lag_max_ms": round(float(np.max(lags)), 1),
                    "head_rmse_live_over_replay": {a: round(v, 4) for a, v in ratio.items()},
                }
            )
        )

        # 1,000 of each malformed kind, then a good stream again.
        session = ShadowSession(config)
        addr = (session.feed.address.host, session.feed.address.port)
        kinds = {
            "garbage": b"\x00\x01 not json",
            "oversized": b"{" * (MAX_MESSAGE_BYTES + 10),
            "version": b'{"wire": 7, "n": 1, "topic": "/cell/joints", "msg": {}}',
            "fields": b'{"wire": 1, "n": 1, "topic": "/cell/joints", "msg": {"time_s": "x"}}',
        }
        time.sleep(0.5)
        before = _rss_mb()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for rounds in range(10):
                for data in kinds.values():
                    for _ in range(100):
                        s.sendto(data, addr)
                time.sleep(0.05)
                _ = rounds
        time.sleep(1.0)
        after = _rss_mb()
        bad = session.feed.health().bad
        short = read_cell_log(path)
        play(short, session.feed.address, FakeCellOptions(speed=20.0))
        time.sleep(0.5)
        following = session.twin.status()
        session.stop()
        print(
            json.dumps(
                {
                    "bench": "shadow_malformed",
                    "sent": 1000 * len(kinds),
                    "counted": bad,
                    "rss_before_mb": round(before, 1),
                    "rss_after_mb": round(after, 1),
                    "still_follows": following.startswith("following"),
                    "compared_after": session.twin.counts["compared"],
                }
            )
        )


if __name__ == "__main__":
    main()
