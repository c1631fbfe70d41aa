"""app.py: the web twin refuses the options it would ignore, with one line, before serving; a
headless run starts its plot helper early only when it will plot, and leaves none behind."""

from __future__ import annotations

from pathlib import Path

from tests.cli import assert_one_error_line, run_app


def test_run_options_without_headless_are_refused_not_ignored() -> None:
    r = run_app("--duration", "5", "--methods", "pblf", "--port", "0")
    assert_one_error_line(r, "--methods, --duration: the web twin takes only --host, --port")
    assert "--headless --out DIR" in r.stderr


def test_an_output_folder_without_headless_is_refused() -> None:
    r = run_app("--out", "somewhere")
    assert_one_error_line(r, "--out: the web twin takes only")


def test_web_options_in_a_headless_run_are_refused_not_ignored() -> None:
    r = run_app("--headless", "--out", "somewhere", "--host", "0.0.0.0")
    assert_one_error_line(
        r, "--host: options of the web twin, with nothing to do in a --headless run"
    )


def test_a_studies_root_that_is_not_a_folder_is_refused() -> None:
    r = run_app("--studies-root", "/no/such/folder", "--port", "0")
    assert_one_error_line(r, "--studies-root: /no/such/folder is not a folder on this machine")


def test_a_port_out_of_range_or_a_host_not_of_this_machine_is_refused_not_hung() -> None:
    """--port 99999 and --host 8.8.8.8 or a name that resolves nowhere are refused at once (viser
    counted ports up from a failed bind until it overflowed in its thread, and the command hung)."""
    r = run_app("--port", "99999")
    assert_one_error_line(r, "--port must be in [0, 65535] (0: any free port), got 99999")
    r = run_app("--host", "8.8.8.8", "--port", "0")
    assert_one_error_line(r, "--host '8.8.8.8' is not an address of this machine")
    r = run_app("--host", "999.1.1.1", "--port", "0")
    assert_one_error_line(r, "--host '999.1.1.1' is not an address or a known name")


def test_engine_options_in_a_headless_run_and_an_off_step_controller_latency_are_refused() -> None:
    """--workers, --scheduler and --dashboard have no engine to go to in a headless run, and a
    controller latency of 25 ms is off the 10 ms physics step: each was accepted and ignored."""
    r = run_app("--headless", "--out", "somewhere", "--workers", "3", "--dashboard")
    assert_one_error_line(r, "--dashboard, --workers: options of a study or a tuning's Dask engine")
    r = run_app("--headless", "--out", "somewhere", "--controller-latency-ms", "25")
    assert_one_error_line(r, "--controller-latency-ms must be a multiple of 10 ms")


def test_the_plot_helper_is_started_early_only_for_a_headless_run_that_plots() -> None:
    """The guess from the words of the command line: a headless run, not a study, a tuning, a
    plan preview or a help text."""
    from app import _plots_headless

    assert _plots_headless(["--headless", "--out", "d", "--methods", "pblf"])
    for words in (
        ["--out", "d"],
        ["--headless", "--out", "d", "--plan-only"],
        ["--headless", "--help"],
        ["--study", "s.toml", "--out", "d"],
        ["--tune", "t.toml", "--out", "d"],
    ):
        assert not _plots_headless(words), words


def test_a_refused_headless_run_leaves_no_helper_behind(tmp_path: Path) -> None:
    """A headless run refused for a bad option after its helper was started: exit 2 with one
    line, and no process of it left."""
    import os
    import uuid

    marker = uuid.uuid4().hex
    r = run_app(
        "--headless", "--out", str(tmp_path), "--speed", "fast", env={"AFP_TEST_RUN": marker}
    )
    assert_one_error_line(r, "--speed")
    left = []
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            if marker.encode() in Path(f"/proc/{pid}/environ").read_bytes():
                left.append(pid)
        except OSError:
            continue
    assert left == []
