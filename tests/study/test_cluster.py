"""A study submitted with --scheduler to a separately started Dask cluster (a real `dask
scheduler` and `dask worker` on 127.0.0.1) gives the same numbers as on a local cluster."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cli import ROOT, run_app
from tests.study.test_engine import numbers
from twin.study.engine import EngineError, start_client

STUDY = """\
[base]
methods = ["pblf_ff"]
duration = 1
[grid]
latency_ms = [0, 60]
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_worker(address: str, timeout_s: float) -> None:
    from distributed import Client

    with Client(address, timeout=timeout_s) as c:
        c.wait_for_workers(1, timeout=timeout_s)


def _worker_settings(address: str) -> list[tuple[bool, str | None]]:
    """Each worker's profiler setting and MALLOC_TRIM_THRESHOLD_ (None where unset)."""
    import dask
    from distributed import Client

    def settings() -> tuple[bool, str | None]:
        profile = dask.config.get("distributed.worker.profile.enabled")
        return bool(profile), os.environ.get("MALLOC_TRIM_THRESHOLD_")

    with Client(address, timeout=30) as c:
        return list(c.run(settings).values())


def _scheduler_saturation(address: str) -> float:
    """The scheduler's worker-saturation setting (tasks handed a worker per thread)."""
    from distributed import Client

    with Client(address, timeout=30) as c:
        return float(c.run_on_scheduler(lambda dask_scheduler: dask_scheduler.WORKER_SATURATION))


def test_a_study_on_a_running_dask_cluster_matches_the_local_one(tmp_path: Path) -> None:
    """Scheduler and worker started as docs/guide/studies.md says (with examples/dask's
    settings); both run with them, and the study's results equal a local run's."""
    (tmp_path / "s.toml").write_text(STUDY)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    procs = [
        subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            cwd=ROOT,
            env={**os.environ, "DASK_CONFIG": str(ROOT / "examples" / "dask")},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        time.sleep(1.0)
        procs.append(
            subprocess.Popen(
                [
                    *dask,
                    "worker",
                    address,
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                cwd=tmp_path,  # the worker needs only the installed project, not this folder
                env={**os.environ, "DASK_CONFIG": str(ROOT / "examples" / "dask")},
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        _wait_for_worker(address, 60)
        assert _worker_settings(address) == [(False, None)]
        assert _scheduler_saturation(address) == 1.0
        r = run_app(
            "study",
            str(tmp_path / "s.toml"),
            "--out",
            str(tmp_path / "remote"),
            "--scheduler",
            address,
        )
        assert r.returncode == 0, r.stderr
        assert f"Dask scheduler {address}" in r.stdout
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    r = run_app(
        "study", str(tmp_path / "s.toml"), "--out", str(tmp_path / "local"), "--workers", "1"
    )
    assert r.returncode == 0, r.stderr
    assert numbers(tmp_path / "remote") == numbers(tmp_path / "local")
    assert len(numbers(tmp_path / "local")) == 2


def test_an_unreachable_scheduler_is_one_clear_error(tmp_path: Path) -> None:
    """No scheduler at the address: exit 2, one line saying how to start one."""
    (tmp_path / "s.toml").write_text(STUDY)
    r = run_app(
        "study",
        str(tmp_path / "s.toml"),
        "--out",
        str(tmp_path / "o"),
        "--scheduler",
        f"tcp://127.0.0.1:{_free_port()}",
    )
    assert r.returncode == 2, r.stderr
    assert "cannot reach a Dask scheduler" in r.stderr and "Traceback" not in r.stderr


def test_a_malformed_scheduler_address_is_one_clear_error() -> None:
    """An address without a port or with another scheme is refused with the form to use."""
    for address in ("garbage", "http://127.0.0.1:8786"):
        with pytest.raises(EngineError, match=r"is not a scheduler address .*tcp://HOST:PORT"):
            start_client(None, address, False)


_GC_AT_EVERY_ALLOCATION = """
import gc
from twin.study.engine import EngineError, start_client
gc.set_threshold(1)
refused = 0
for address in ("garbage", "http://127.0.0.1:8786", "tcp://", "garbage"):
    try:
        start_client(None, address, False)
    except EngineError as e:
        refused += "is not a scheduler address" in str(e)
print("all refused", refused)
"""


def test_refused_addresses_one_after_another_never_hang_on_a_half_built_client() -> None:
    """Four malformed addresses in one process, the collector running at almost every
    allocation: each is refused and the process ends at once (1 s here), with no half-built
    Client left to close. Before, each one's close waited 30 s for its loop when it was collected
    (91 s in all), and one collected inside the next Client's start waited forever on the lock
    that start held (a test process hung so)."""
    r = subprocess.run(
        [sys.executable, "-c", _GC_AT_EVERY_ALLOCATION],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0 and "all refused 4" in r.stdout, r.stderr[-2000:]
    assert "Client.__del__" not in r.stderr, r.stderr[-2000:]
