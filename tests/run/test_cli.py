"""twin/run/cli.py: --plan-only writes plan.json; every bad option or file exits 2 with one line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tests.cli import ROOT, assert_one_error_line, run_app


def test_plan_only_writes_plan_json(tmp_path: Path) -> None:
    """--plan-only on the semicircle writes theta_d, p_d,p and findings for every sample and exits 0."""
    r = run_app("plan", "--trajectory", "semicircle", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "plan.json").read_text())
    n = doc["samples"]
    assert len(doc["theta_d_rad"]) == n == len(doc["p_dp"]["rows"]) == len(doc["t_s"])
    assert doc["p_dp"]["columns"] == ["x_m", "y_m", "z_m", "gamma_rad", "beta_rad", "alpha_rad"]
    assert doc["feasible"] is True and doc["findings"] == [] and doc["mandrel"] == "d_prism"
    assert "feasible" in r.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trajectory", "nope.csv"], "nope.csv: cannot read the file"),
        (["--trajectory", "spiral"], "neither a built-in"),
        (["--mandrel", "part.step"], "--mandrel 'part.step' is neither a built-in"),
        (["--calib-error", "1,x,3"], "--calib-error: value 2 ('x') is not a number"),
        (["--calib-error", "1,2"], "--calib-error takes 3 or 6 numbers (dx, dy, dz in mm, then"),
        (["--calib-error", "1,2,3,4"], "rx, ry, rz in deg), got 4: '1,2,3,4'"),
        (["--calib-error", "600,0,0"], "--calib-error dx must be in [-500, 500] mm, got 600"),
        (["--calib-error", "0,0,0,0,0,45"], "--calib-error rz must be in [-30, 30] deg, got 45"),
        (["--methods", "pblf,magic"], "--methods has an unknown name 'magic'; choose from pblf"),
        (["--methods", "pblf,pblf"], "--methods: pblf, pblf repeats a method"),
        (["--dropout", "2"], "--dropout must be in [0, 0.95], got 2"),
        (["--seed", "-5"], "--seed must be an integer in [0, 4294967295], got -5"),
        (["--seed", "1.5"], "--seed takes a whole number, got '1.5'"),
        (["--arm-error", "10000"], "--arm-error must be in [0, 5] mm, got 10000"),
        (["--arm-error", "1e9"], "--arm-error must be in [0, 5] mm, got 1e9"),
        (["--noise-scale", "1e6"], "--noise-scale must be in [0, 100], got 1e6"),
        (["--noise-scale", "nan"], "--noise-scale must be in [0, 100], got nan"),
        (["--latency", "-2"], "--latency must be an integer in [0, 20] samples, got -2"),
        (
            ["--latency-ms", "45"],
            "--latency-ms must be a multiple of the 10 ms physics step, got 45",
        ),
        (["--latency-ms", "1e9"], "--latency-ms must be in [0, 600] ms, got 1e9"),
        (["--latency", "2", "--latency-ms", "60"], "give latency or latency_ms, not both"),
        (["--transport-ms", "5"], "--transport-ms must be a multiple of the 10 ms physics step"),
        (["--arm-tau-ms", "500"], "--arm-tau-ms must be in [0, 200] ms, got 500"),
        (["--accel-scale", "0"], "--accel-scale must be in (0, 100], got 0"),
        (["--accel-scale", "0.01"], "--accel-scale 0.01 takes the drives' acceleration caps to"),
        (
            ["--timing", "ideal", "--accel-scale", "2"],
            "--accel-scale: the ideal timing's drives have no acceleration caps to scale",
        ),
        (["--timing", "fast"], "--timing must be one of ideal, cell, got 'fast'"),
        (["--speed", "0.5"], "--speed must be in [1, 100] mm/s, got 0.5"),
        (["--speed", "10", "--trajectory", "x.csv"], "--speed: a speed applies to built-in"),
        (["--duration", "-1"], "--duration must be in (0, 3600] s, got -1"),
        (["--duration", "1e308"], "--duration must be in (0, 3600] s, got 1e308"),
        (["--gains", "fast"], "--gains takes a preset (sim, exp) or a gains file PATH.json"),
        (["--ply", "0"], "--ply must be an integer in [1, 20] courses, got 0"),
        (["--ply", "2", "--mandrel", "none"], "--ply: a ply is laid on a mandrel"),
        (["--tow-width", "0"], "--tow-width must be in (0, 100] mm, got 0"),
        (["--fiber-angle-tol", "90"], "--fiber-angle-tol must be in (0, 45] deg, got 90"),
        (["--gap-tol", "-1"], "--gap-tol must be in [0, 20] mm, got -1"),
        (["--preset", "paper-xyz"], "--preset must be one of paper-exp, paper-sim, got"),
        (["--mandrel", "D_PRISM"], "--mandrel 'D_PRISM' is neither a built-in (d_prism, y_shape,"),
        (["--mandrel-units", "m"], "--mandrel-units is the length unit of a mandrel file, and the"),
        (["--methods", "pblf", "--methods=nonc"], "--methods is given twice; give it once"),
        (["--seed", "1", "--see", "2"], "--seed is given twice; give it once"),
        (["--mandrel", "none", "--mandrel-units", "mm"], "and no mandrel has no unit to set"),
        (["--out", "/proc/x/y"], "--out /proc/x/y: cannot write there"),
        (["--out", "/proc/self"], "--out /proc/self: cannot write there"),
        (["--calib-error", "-20,20,0", "--arm-error", "-1"], "--arm-error must be in [0, 5] mm"),
        (["--latency-ms", "-10"], "--latency-ms must be in [0, 600] ms, got -10"),
    ],
)
def test_bad_input_exits_2_with_one_message(tmp_path: Path, args: list[str], message: str) -> None:
    """Bad files and options exit 2 with one 'error:' line on stderr and no traceback."""
    out = [] if "--out" in args else ["--out", str(tmp_path)]
    r = run_app("plan", *out, *args)
    assert_one_error_line(r, message)


def test_bad_trajectory_file_names_line_and_column(tmp_path: Path) -> None:
    """A CSV with a bad cell is reported with file, line and column."""
    p = tmp_path / "t.csv"
    p.write_text(
        "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n0,1,2,250,0,0,0\n1,2,oops,250,0,0,0\n"
    )
    r = run_app("plan", "--out", str(tmp_path), "--trajectory", str(p))
    assert r.returncode == 2 and f"{p}, line 3, column 3 (y_mm): 'oops' is not a number" in r.stderr


def test_run_and_plan_need_out() -> None:
    """run or plan without --out is a usage error, exit 2."""
    assert_one_error_line(run_app("run"), "run needs --out DIR")
    assert_one_error_line(run_app("plan"), "plan needs --out DIR")


def test_runs_leave_nothing_in_the_temp_folder(tmp_path: Path) -> None:
    """A headless run of two methods in parallel, a plan-only run and a refused run leave TMPDIR empty."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {"TMPDIR": str(tmp)}
    out = tmp_path / "out"
    r = run_app("run", "--out", str(out), "--methods", "pblf,nonc", "--duration", "0.3", env=env)
    assert r.returncode == 0, r.stderr
    r = run_app("plan", "--out", str(out), env=env)
    assert r.returncode == 0, r.stderr
    r = run_app("run", "--out", str(out), "--trajectory", "nope.csv", env=env)
    assert r.returncode == 2
    assert sorted(p.name for p in tmp.iterdir()) == []


def _processes_with(marker: str) -> list[int]:
    """Live processes whose environment holds marker."""
    found = []
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            if marker.encode() in Path(f"/proc/{pid}/environ").read_bytes():
                found.append(int(pid))
        except OSError:
            continue
    return found


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads processes from /proc")
@pytest.mark.parametrize(
    ("methods", "when"),
    [("pblf", "running"), ("pblf,nonc", "running"), ("pblf,nonc", "starting")],
)
def test_ctrl_c_ends_a_run_with_130_one_line_and_no_process_left(
    tmp_path: Path, methods: str, when: str
) -> None:
    """Ctrl-C during a run of one method or of two (in parallel processes on a machine of two
    cores or more), while the loop runs or while the workers are still starting: exit 130, one
    'interrupted:' line, no traceback, and the errors.png helper or the workers (and every other
    child) gone."""
    marker = f"AFP_TEST_RUN={uuid.uuid4().hex}"
    key, value = marker.split("=")
    proc = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "app.py"),
            "run",
            "--out",
            str(tmp_path),
            "--methods",
            methods,
            # A course twenty times as long (460 s, 15,000 samples, some 4 s of loop here): the
            # loop outlasts the first progress line (after 2 s of wall time) on a fast machine
            # too; at ten times (7,354 samples) a quiet machine ended the loop in 2 s, before it.
            "--speed",
            "1",
        ],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env={**os.environ, key: value},
        start_new_session=True,  # its own process group, as a terminal's foreground job
        # As a terminal starts it: Ctrl-C not ignored (a background job's shell ignores it, and
        # the child would inherit that).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    seen = []
    try:
        if when == "running":
            for line in proc.stderr:  # the loop is running once a progress line shows
                seen.append(line)
                if "pblf: " in line and "samples" in line:
                    break
        else:  # the run's process and its two workers exist; soon after, they are importing
            deadline = time.monotonic() + 60
            while len(_processes_with(marker)) < 3 and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(0.2)  # past the milliseconds of a start, in which Ctrl-C reaches nobody
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole group gets it
        rest = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    err = "".join(seen) + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted: " in err, err
    deadline = time.monotonic() + 10
    while _processes_with(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _processes_with(marker) == []


def test_a_run_into_a_folder_with_another_run_s_csvs_says_so(tmp_path: Path) -> None:
    """A second run of fewer methods into the same --out leaves the first run's other CSVs
    there: the run warns that they are not its own."""
    first = run_app("run", "--methods", "pblf,nonc", "--duration", "1", "--out", str(tmp_path))
    assert first.returncode == 0, first.stderr
    again = run_app("run", "--methods", "pblf", "--duration", "1", "--out", str(tmp_path))
    assert again.returncode == 0, again.stderr
    assert f"warning: {tmp_path} also holds nonc.csv of an earlier run" in again.stderr


def test_a_headless_run_of_a_course_the_cell_cannot_lay_warns(tmp_path: Path) -> None:
    """The semicircle on the Y tube digs the head into the part: the run is made (as the page's
    is after its warning) and says so on stderr; the semicircle on its own D-prism does not."""
    bad = run_app(
        "run", "--methods", "pblf", "--duration", "1", "--mandrel", "y_shape",
        "--out", str(tmp_path / "bad"),
    )  # fmt: skip
    assert bad.returncode == 0, bad.stderr
    assert "warning: the plan is NOT feasible: at t = 0.00 s, collision: head digs" in bad.stderr
    good = run_app("run", "--methods", "pblf", "--duration", "1", "--out", str(tmp_path))
    assert good.returncode == 0 and "NOT feasible" not in good.stderr, good.stderr


def test_an_unknown_joint_motion_is_refused_with_one_line(tmp_path: Path) -> None:
    """--joint-motion takes kinematic or pybullet; another word is one error line naming both."""
    r = run_app("run", "--out", str(tmp_path), "--joint-motion", "euler")
    assert_one_error_line(r, "--joint-motion")
    assert "kinematic" in r.stderr and "pybullet" in r.stderr
