"""A study file expands into the runs it describes, and a bad one is refused with its file, line,
key and the fix, before anything runs."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pytest

from tests.cli import assert_one_error_line, run_app
from twin.study.spec import StudyError, file_digest, load_study, study_tasks

GOOD = """\
seeds = [0, 3]
[base]
methods = ["pblf", "nonc"]
duration = 1.5
[grid]
calib_error = ["0,0,0", [12, 0, 0]]
latency_ms = [0, 30, 60]
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def test_a_grid_is_every_combination_times_seeds_and_methods(tmp_path: Path) -> None:
    """2 x 3 points, 2 seeds and 2 methods make 24 runs with the values the file gave."""
    spec = load_study(_write(tmp_path, GOOD))
    points, tasks = study_tasks(spec)
    assert len(points) == 6 and len(tasks) == 24
    assert spec.swept == ["calib_error", "latency_ms"]
    t = next(t for t in tasks if t.point == 5 and t.method == "nonc" and t.seed == 3)
    assert t.scenario.calib_error_mm_deg == (12.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert t.scenario.timing.latency_ms == 60 and t.scenario.seed == 3
    assert t.scenario.methods == ("nonc",) and t.scenario.duration_s == 1.5
    assert len({t.key for t in tasks}) == 24


def test_random_draws_are_reproducible_and_honour_steps(tmp_path: Path) -> None:
    """The same draw seed gives the same points; latency is drawn on its 10 ms grid."""
    text = '[base]\nmethods = ["pblf"]\n[random]\nn = 6\nseed = 4\narm_error = [0, 1]\nlatency_ms = [0, 55]\n'
    a = [p.values for p in study_tasks(load_study(_write(tmp_path, text)))[0]]
    b = [p.values for p in study_tasks(load_study(_write(tmp_path, text)))[0]]
    assert a == b and len(a) == 6
    assert all(0 <= v["arm_error"] <= 1 for v in a)
    assert all(v["latency_ms"] % 10 == 0 and 0 <= v["latency_ms"] <= 50 for v in a)


def test_a_changed_option_changes_the_key(tmp_path: Path) -> None:
    """Keys follow the complete scenario: another noise scale, another key."""
    one = study_tasks(load_study(_write(tmp_path, GOOD)))[1]
    two = study_tasks(
        load_study(
            _write(tmp_path, GOOD.replace("duration = 1.5", "duration = 1.5\nnoise_scale = 2"))
        )
    )[1]
    assert {t.key for t in one}.isdisjoint({t.key for t in two})


def test_a_course_file_is_hashed_once_per_version(tmp_path: Path, monkeypatch: Any) -> None:
    """The same file asked for again is not read again; rewritten (another size or time), its
    new contents decide the digest."""
    course = tmp_path / "c.csv"
    course.write_text("one\n")
    reads: list[Path] = []
    real = Path.open

    def counted(self: Path, mode: str = "r", *args: Any, **kw: Any) -> Any:
        if mode == "rb":
            reads.append(self)
        return real(self, mode, *args, **kw)

    monkeypatch.setattr(Path, "open", counted)
    first = file_digest(str(course))
    assert file_digest(str(course)) == first and len(reads) == 1
    course.write_text("two, longer\n")
    second = file_digest(str(course))
    assert second != first and second == hashlib.sha256(b"two, longer\n").hexdigest()
    assert len(reads) == 2 and file_digest("semicircle") == "" and file_digest("no/such.csv") == ""
    # Larger than any loader takes (a sparse 100 MiB file): not read; the loader refuses it.
    big = tmp_path / "big.stl"
    with big.open("wb") as f:
        f.truncate(100 << 20)
    assert file_digest(str(big)) == "" and len(reads) == 2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[base]\nlatecy_ms = 3\n",
            "line 2, key base.latecy_ms: unknown option; did you mean latency_ms?",
        ),
        (
            "[grid]\nlatency_ms = [0, 25]\n",
            "line 2, key grid.latency_ms: value 25: latency_ms must be a multiple of the 10 ms physics step, got 25",
        ),
        (
            "[grid]\narm_error = [0, 9]\n",
            "line 2, key grid.arm_error: value 9: arm_error must be in [0, 5] mm, got 9",
        ),
        (
            "[grid]\nlatency_ms = 30\n",
            "line 2, key grid.latency_ms: a grid option maps to a non-empty list",
        ),
        ("[base]\nseed = 3\n", "line 2, key base.seed: list the seeds at the top"),
        ("seeds = [1, 1]\n", "line 1, key seeds: a seed is listed twice"),
        ('[grid]\nmethods = ["pblf"]\n', "key grid.methods: every point runs every method"),
        ('[base]\nmethods = ["pblf", "foo"]\n', "methods has an unknown name 'foo'"),
        (
            "[random]\nn = 3\narm_error = [1, 0]\n",
            "line 3, key random.arm_error: a random option maps to [low, high]",
        ),
        ('[base]\ntrajectory = "nope.csv"\n', "nope.csv"),
        ("[base\n", "not valid TOML"),
        # Errors at the end of the file name where the unclosed part began, and the fix.
        ("seeds = [0\n", "Unclosed array: the file ends inside what opens at line 1, column 9"),
        (
            '[base]\nmethods = ["pblf", # [\n  "nonc"\n',
            "opens at line 2, column 11; close the list with ]",
        ),
        ('[base]\nm = [1, "]"\n', "opens at line 2, column 5; close the list with ]"),
        ('[base]\nx = """abc\n', "opens at line 2, column 5; close the string with its quote"),
        ("[base]\nspeed = true\n", "key base.speed: value true: speed takes a number, got true"),
        ("[base]\nmethods = []\n", "key base.methods: value []: methods takes at least one name"),
        (
            "[base]\nspeed = 1979-05-27\n",
            "key base.speed: value 1979-05-27: speed takes a number, got a date",
        ),
        ('[base]\nout = "x"\n', "key base.out: unknown option"),
        ("", "the file sets nothing"),
        ("[grid]\nlatency_ms = [0, 30, 0]\n", "key grid.latency_ms: a value is listed twice"),
        (
            "[random]\nn = 1\narm_error = [0, 50]\n",
            "line 3, key random.arm_error: [low, high] reaches 50.0: arm_error must be in",
        ),
        (
            "[random]\nn = 1\nlatency_ms = [-100, 10]\n",
            "key random.latency_ms: [low, high] reaches -100",
        ),
        (
            "[random]\nn = 3\ntrajectory = [0, 1]\n",  # drew floats as file names, every run failed
            "line 3, key random.trajectory: [random] draws numbers, and this option takes names",
        ),
        (
            "[grid]\n"  # 10^5 points x 4 methods: refused before any point is made
            + "noise_scale = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n"
            + "latency_ms = [0, 10, 20, 30, 40, 50, 60, 70, 80, 90]\n"
            + "arm_tau_ms = [0, 10, 20, 30, 40, 50, 60, 70, 80, 90]\n"
            + "crank_tau_ms = [0, 10, 20, 30, 40, 50, 60, 70, 80, 90]\n"
            + "stage_tau_ms = [0, 10, 20, 30, 40, 50, 60, 70, 80, 90]\n",
            "asks for over 100000 runs",
        ),
    ],
)
def test_bad_study_files_are_refused_with_where_and_fix(
    tmp_path: Path, text: str, message: str
) -> None:
    """Each mistake gives one StudyError naming the file, the line and key, and the fix."""
    path = _write(tmp_path, text)
    with pytest.raises(StudyError) as e:
        study_tasks(load_study(path))
    assert str(e.value).startswith(str(path)) and message in str(e.value), str(e.value)


def test_a_course_or_mandrel_file_that_does_not_load_is_refused_before_any_run(
    tmp_path: Path,
) -> None:
    """A CSV course without units, or a mesh file without triangles, named in a study: one error
    with the study's line and the loader's message, before any run (they would all fail)."""
    (tmp_path / "c.csv").write_text("x,y,z\n0,0,0\n")
    (tmp_path / "m.stl").write_text("solid nothing\nendsolid nothing\n")
    path = _write(tmp_path, '[base]\ntrajectory = "c.csv"\n')
    with pytest.raises(StudyError, match=r"line 2, key base.trajectory: .*c.csv.*has no unit"):
        study_tasks(load_study(path))
    path = _write(tmp_path, '[grid]\nmandrel = ["d_prism", "m.stl"]\n')
    with pytest.raises(StudyError, match=r"key grid.mandrel: .*m.stl"):
        study_tasks(load_study(path))


def test_deep_nesting_is_one_study_error(tmp_path: Path) -> None:
    """A value nested thousands of lists deep is one StudyError: the TOML reader's recursion
    stops it ('nested too deeply'), or, where the interpreter's recursion limit lets the reader
    through, the value check does."""
    path = _write(tmp_path, "[grid]\nlatency_ms = " + "[" * 3000 + "0" + "]" * 3000 + "\n")
    with pytest.raises(StudyError, match="nested too deeply|latency_ms takes a number, got a list"):
        study_tasks(load_study(path))


def test_a_byte_order_mark_is_not_an_error(tmp_path: Path) -> None:
    """A study file saved with a UTF-8 byte-order mark reads as the same study."""
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert load_study(tmp_path / "bom.toml").grid == load_study(_write(tmp_path, GOOD)).grid


def test_the_command_line_refuses_a_bad_study_in_one_line(tmp_path: Path) -> None:
    """app.py --study with a bad file exits 2 with one error line and no traceback."""
    path = _write(tmp_path, "[grid]\nlatency_ms = [0, 25]\n")
    r = run_app("study", str(path), "--out", str(tmp_path / "o"))
    assert_one_error_line(r, "line 2, key grid.latency_ms")
    r = run_app("study", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"))
    assert_one_error_line(r, "cannot read the study file")
    (tmp_path / "a_file").write_text("x")
    r = run_app("study", str(_write(tmp_path, GOOD)), "--out", str(tmp_path / "a_file"))
    assert_one_error_line(r, "a_file: is a file; give a folder")


def test_every_bad_key_of_a_study_file_is_said_at_once(tmp_path: Path) -> None:
    """Two unknown options and a bad value: one StudyError names all three at their lines."""
    path = _write(tmp_path, "[base]\nlatecy_ms = 3\nspeed = 500\n[grid]\nfoo = [1]\n")
    with pytest.raises(StudyError) as e:
        study_tasks(load_study(path))
    text = str(e.value)
    assert text.startswith(f"{path}, line 2, key base.latecy_ms: unknown option"), text
    assert "; line 5, key grid.foo: unknown option" in text
    assert "; line 3, key base.speed: value 500: speed must be in [1, 100] mm/s" in text


@pytest.mark.parametrize("value", ["3", "0"])
def test_run_options_beside_a_study_are_refused_not_ignored(tmp_path: Path, value: str) -> None:
    """--seed on the command line with --study would be ignored: it is refused instead, also
    when its value is 0 (once taken for 'not given')."""
    path = _write(tmp_path, GOOD)
    r = run_app("study", str(path), "--out", str(tmp_path / "o"), "--seed", value)
    assert_one_error_line(r, "--seed: a study's runs take their options from the file's [base]")


def test_a_study_whose_every_run_failed_exits_3_and_one_that_kept_some_exits_0(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A study where nothing was computed well tells scripts so (exit 3 and a line saying where
    the reasons are); a study with some failed runs is done (exit 0), as documented."""
    from twin.commands import build_parser
    from twin.study import cli, engine

    def outcome(failed: int) -> Any:
        def run(*_: Any, **__: Any) -> engine.StudyOutcome:
            return engine.StudyOutcome(4, 4, 0, failed, False, 1.0, 0.0, "local", "")

        return run

    args = build_parser().parse_args(
        ["study", str(_write(tmp_path, GOOD)), "--out", str(tmp_path / "o"), "--workers", "1"]
    )
    monkeypatch.setattr(engine, "run_study", outcome(4))
    assert cli.main(args) == cli.ALL_FAILED == 3
    assert "error: every run of the study failed; the status column of" in capsys.readouterr().err
    monkeypatch.setattr(engine, "run_study", outcome(1))
    assert cli.main(args) == 0
