"""The bad files of issue 35, kept as regression tests: each is refused on the command line
with one error line and exit 2, at once; each loader refuses it with one error of the twin's
own (``TwinError``, which the page's upload handlers show as a red notification), naming the
file and the place; and a refused file leaves nothing allocated behind."""

from __future__ import annotations

import contextlib
import gc
import os
import threading
import time
import tracemalloc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from planner.mandrel_io import load_mandrel
from planner.trajectory_io import accept_trajectory
from tests.cli import assert_one_error_line, run_app
from tests.fuzz import bad_files
from twin.model.cell import Cell
from twin.model.errors import TwinError

CORPUS: dict[str, tuple[Callable[[], bytes], str]] = {
    "late.csv": (
        bad_files.huge_time_csv,
        "late.csv, line 3: time 1e+308 s is beyond any clock (over 1e+10 s from zero)",
    ),
    "xy.obj": (
        bad_files.two_coordinate_obj,
        "xy.obj, line 1: 'v 0 0' has 2 coordinate(s): a vertex needs three coordinates",
    ),
    "loop.glb": (
        bad_files.cycle_glb,
        "loop.glb, glTF field nodes[0].children: the nodes form a cycle (0 -> 1 -> 0)",
    ),
    "bomb.glb": (
        bad_files.instancing_bomb,
        "bomb.glb: 10,000,000 triangles once its nodes' instances are placed",
    ),
    "tilted.obj": (bad_files.slanted_triangle_obj, "tilted.obj: the mesh is flat: "),
}
"""Each bad file: how it is made, and the start of its refusal (after 'error: ' and a path)."""


def _load(name: str, data: bytes, cell: Cell) -> object:
    if name.endswith(".csv"):
        return accept_trajectory(data, name)
    return load_mandrel(data, name, cell)


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_each_bad_file_is_one_twin_error_naming_the_place(cell: Cell, name: str) -> None:
    """Through the loader the page's uploads use, each file is one TwinError (the page's
    notification) whose message is the expected one line."""
    make, said = CORPUS[name]
    with pytest.raises(TwinError) as e:
        _load(name, make(), cell)
    assert str(e.value).startswith(said) and "\n" not in str(e.value)


def test_a_refused_file_leaves_nothing_allocated(cell: Cell) -> None:
    """After each file's refusal (the first one warmed up), the memory Python holds is within
    64 KiB of what it held before: the loaders keep no part of a file they refused."""
    files = {name: make() for name, (make, _) in CORPUS.items()}
    for name, data in files.items():  # warm: imports, caches, first-use allocations
        with pytest.raises(TwinError):
            _load(name, data, cell)
    gc.collect()
    tracemalloc.start()
    try:
        for name, data in files.items():
            gc.collect()
            before = tracemalloc.get_traced_memory()[0]
            with pytest.raises(TwinError):
                _load(name, data, cell)
            gc.collect()
            kept = tracemalloc.get_traced_memory()[0] - before
            assert kept < 64 * 1024, f"{name}: {kept} bytes kept"
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize(
    ("name", "flag"),
    [("late.csv", "--trajectory"), ("xy.obj", "--mandrel"), ("loop.glb", "--mandrel")],
)
def test_each_bad_file_on_the_command_line_is_one_line_and_exit_2(
    tmp_path: Path, name: str, flag: str
) -> None:
    """Headless, the files that raised OverflowError, IndexError and ValueError (a traceback
    and exit 1) are one error line naming the file and the place, exit 2."""
    make, said = CORPUS[name]
    p = tmp_path / name
    p.write_bytes(make())
    r = run_app("run", "--out", str(tmp_path / "out"), flag, str(p), "--methods", "pblf")
    assert_one_error_line(r, f"{tmp_path}/{said}")


def test_the_instancing_bomb_and_the_tilted_triangle_are_refused_by_plan(tmp_path: Path) -> None:
    """`app.py plan` refuses the GLB bomb (its expansion took 1.2 GB and many seconds) within
    seconds, and the single tilted triangle it called feasible with 0 findings."""
    for name in ("bomb.glb", "tilted.obj"):
        make, said = CORPUS[name]
        p = tmp_path / name
        p.write_bytes(make())
        t0 = time.perf_counter()
        r = run_app("plan", "--out", str(tmp_path / "out"), "--mandrel", str(p))
        assert_one_error_line(r, f"{tmp_path}/{said}")
        assert time.perf_counter() - t0 < 30.0
        assert not (tmp_path / "out" / "plan.json").exists()


@contextmanager
def _released_after(fifo: Path, seconds: float) -> Iterator[None]:
    """If something still waits on ``fifo`` after ``seconds``, open and close its writing end,
    so that a reader blocked on it (the defect under test) sees the end of the file and the
    test fails on its time instead of hanging."""
    done = threading.Event()

    def release() -> None:
        if done.wait(seconds):
            return
        while not done.is_set():
            with contextlib.suppress(OSError):  # no reader yet
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            done.wait(0.2)

    t = threading.Thread(target=release, daemon=True)
    t.start()
    try:
        yield
    finally:
        done.set()
        t.join()


@pytest.mark.parametrize(
    ("command", "name", "kind"),
    [
        (("run", "--trajectory"), "course.csv", "a course file"),
        (("run", "--mandrel"), "part.stl", "a mandrel mesh"),
        (("run", "--gains"), "gains.json", "a gains file"),
        (("study",), "study.toml", "a study file"),
    ],
)
@pytest.mark.parametrize("target", ["/dev/zero", "fifo"])
def test_a_device_or_fifo_given_on_the_command_line_is_one_line_at_once(
    tmp_path: Path, command: tuple[str, ...], name: str, kind: str, target: str
) -> None:
    """A file name that links to /dev/zero (read until 2.7 GB and a MemoryError) or is a FIFO
    (the command hung, silent) is one error line saying what it is, exit 2, within seconds."""
    p = tmp_path / name
    if target == "fifo":
        os.mkfifo(p)
    else:
        p.symlink_to(target)
    what = "a FIFO" if target == "fifo" else "a device"
    t0 = time.perf_counter()
    with _released_after(p, 20.0):
        r = run_app(*command, str(p), "--out", str(tmp_path / "out"))
    assert_one_error_line(r, f"{p} is {what}, not a regular file; give a file ({kind})")
    assert time.perf_counter() - t0 < 15.0


def test_an_overlong_integer_in_study_json_is_named_by_file(tmp_path: Path) -> None:
    """A study.json whose schema is a number of 5,000 digits is refused naming study.json."""
    from twin.study.results import read_results

    files = bad_files.results_folder_files()
    files["study.json"] = files["study.json"].replace(b'"schema": 1', b'"schema": ' + b"9" * 5000)
    for name, content in files.items():
        (tmp_path / name).write_bytes(content)
    with pytest.raises(ValueError, match=r"^study\.json, line 2"):
        read_results(tmp_path)


@pytest.mark.parametrize("cut", [10, 18])
def test_a_cut_mcap_log_is_one_cell_log_error(cut: int) -> None:
    """An MCAP cell log cut a few bytes after its magic is one CellLogError naming the file."""
    from tests.fuzz.test_loaders import _log_seed
    from twin.logs import CellLogError, log_from_bytes

    with pytest.raises(CellLogError, match=r"^cut\.mcap"):
        log_from_bytes(_log_seed("log.mcap")[:cut], "cut.mcap")


def _log_with_cell(column: str, value: str) -> bytes:
    """The fuzz tests' made-up cell log (CSV) with one cell of its first row replaced."""
    from tests.fuzz.test_loaders import _log_seed

    lines = _log_seed("log.csv").decode().splitlines()
    head = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    row = lines[head + 1].split(",")
    row[lines[head].split(",").index(column)] = value
    lines[head + 1] = ",".join(row)
    return ("\n".join(lines) + "\n").encode()


@pytest.mark.parametrize(
    ("column", "value"),
    [("time_s", "9" * 5000), ("seq", "9" * 5000), ("seq", "18446744073709551617")],
)
def test_a_cell_log_cell_of_a_huge_integer_is_one_cell_log_error(column: str, value: str) -> None:
    """A cell log whose first time or sequence number is a huge integer is one short
    CellLogError naming the file, line and column."""
    from twin.logs import CellLogError, log_from_bytes

    with pytest.raises(CellLogError) as e:
        log_from_bytes(_log_with_cell(column, value), "log.csv")
    assert str(e.value).startswith(f"log.csv, line 16, column {column}") and len(str(e.value)) < 300
