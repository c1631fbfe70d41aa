"""app.py and its commands: each command refuses the options it would ignore with one line that
names the command that takes them; the first command line's flags still work with a note; a
headless run starts its plot helper early only when it will plot, and leaves none behind."""

from __future__ import annotations

from pathlib import Path

from tests.cli import assert_one_error_line, run_app


def test_run_options_given_to_the_web_twin_are_refused_not_ignored() -> None:
    """Scenario options (or --out) with no command or with serve: refused, pointing at run."""
    r = run_app("--duration", "5", "--methods", "pblf", "--port", "0")
    assert_one_error_line(r, "--duration, --methods: the web twin takes only --host, --port")
    assert "app.py run --out DIR" in r.stderr
    assert_one_error_line(run_app("serve", "--out", "somewhere"), "--out: the web twin takes only")


def test_web_options_in_a_run_are_refused_not_ignored() -> None:
    """--host in a run: refused, naming the web twin's command."""
    r = run_app("run", "--out", "somewhere", "--host", "0.0.0.0")
    assert_one_error_line(r, "--host: options of the web twin (app.py serve), with nothing to do")


def test_the_first_command_line_s_flags_still_work_with_a_note(tmp_path: Path) -> None:
    """--headless --plan-only is `plan`, with one note line naming the new form, and its result
    is the new form's; --study and --tune both at once are refused."""
    r = run_app("--headless", "--plan-only", "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines()[0] == (
        "note: --headless --plan-only is now `app.py plan` (`app.py plan --help`); the old form "
        "still works"
    )
    s = run_app("plan", "--out", str(tmp_path / "b"))
    assert s.returncode == 0 and "note:" not in s.stderr
    assert (tmp_path / "a" / "plan.json").read_text() == (tmp_path / "b" / "plan.json").read_text()
    assert_one_error_line(
        run_app("--study", "a.toml", "--tune", "b.toml", "--out", "x"),
        "give --study or --tune, not both",
    )


def test_each_command_has_its_own_help() -> None:
    """app.py --help lists the commands; each command's --help lists its own options."""
    top = run_app("--help")
    assert top.returncode == 0 and all(c in top.stdout for c in ("serve", "run", "plan", "study"))
    run = run_app("run", "--help")
    assert run.returncode == 0 and "--latency-ms" in run.stdout and "--host" not in run.stdout
    words = " ".join(run.stdout.split())  # argparse wraps lines
    assert "timing options" in words and "in [0, 600] ms, a multiple of 10 ms" in words
    serve = run_app("serve", "--help")
    assert serve.returncode == 0 and "--studies-root" in serve.stdout
    assert "--latency-ms" not in serve.stdout


def test_a_port_taken_is_refused_and_an_ipv6_page_is_bracketed() -> None:
    """A port another program listens on is refused at once (viser moved to the next port
    without a word), and an IPv6 host's page address is written in brackets."""
    import socket

    from twin.web.serve import page_url

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = run_app("--port", str(port))
        assert_one_error_line(r, f"--port {port} is taken on 127.0.0.1")
    assert page_url("::1", 8080) == "http://[::1]:8080"
    assert page_url("127.0.0.1", 80) == "http://127.0.0.1:80"


def test_a_studies_root_that_is_not_a_folder_is_refused() -> None:
    r = run_app("--studies-root", "/no/such/folder", "--port", "0")
    assert_one_error_line(r, "--studies-root: /no/such/folder is not a folder on this machine")


def test_the_visitors_options_out_of_range_or_beside_shared_are_refused() -> None:
    """--max-visitors, --idle-minutes and --rejoin-seconds outside their ranges are refused with
    one line naming the range; the help says the default grace the server uses."""
    from twin.web.visitors import REJOIN_S

    for args, line in (
        (("--max-visitors", "0"), "--max-visitors must be in [1, 256], got 0"),
        (("--idle-minutes", "0.5"), "--idle-minutes must be in [1, 1440] min, got 0.5"),
        (("--rejoin-seconds", "-1"), "--rejoin-seconds must be in [0, 3600] s, got -1.0"),
        (("--rejoin-seconds", "nan"), "--rejoin-seconds must be in [0, 3600] s, got nan"),
    ):
        assert_one_error_line(run_app(*args, "--port", "0"), line)
    words = " ".join(run_app("serve", "--help").stdout.split())
    assert f"(default {REJOIN_S:g};" in words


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
    r = run_app("run", "--out", "somewhere", "--workers", "3", "--dashboard")
    assert_one_error_line(r, "--workers, --dashboard: options of a study or a tuning's Dask engine")
    r = run_app("run", "--out", "somewhere", "--controller-latency-ms", "25")
    assert_one_error_line(r, "--controller-latency-ms must be a multiple of the 10 ms physics step")


def test_the_plot_helper_is_started_early_only_for_a_headless_run_that_plots() -> None:
    """The guess from the words of the command line: a headless run, not a study, a tuning, a
    plan preview or a help text."""
    from app import plots_headless

    assert plots_headless(["--headless", "--out", "d", "--methods", "pblf"])
    assert plots_headless(["run", "--out", "d"])
    for words in (
        ["plan", "--out", "d"],
        ["run", "--help"],
        ["--out", "d"],
        ["--headless", "--out", "d", "--plan-only"],
        ["--headless", "--help"],
        ["--study", "s.toml", "--out", "d"],
        ["--tune", "t.toml", "--out", "d"],
    ):
        assert not plots_headless(words), words


def test_a_refused_headless_run_leaves_no_helper_behind(tmp_path: Path) -> None:
    """A headless run refused for a bad option after its helper was started: exit 2 with one
    line, and no process of it left."""
    import os
    import uuid

    marker = uuid.uuid4().hex
    r = run_app("run", "--out", str(tmp_path), "--speed", "fast", env={"AFP_TEST_RUN": marker})
    assert_one_error_line(r, "--speed")
    left = []
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            if marker.encode() in Path(f"/proc/{pid}/environ").read_bytes():
                left.append(pid)
        except OSError:
            continue
    assert left == []
