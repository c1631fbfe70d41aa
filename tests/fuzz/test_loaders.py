"""Every loader of a file from outside, fed valid files broken by hypothesis and files made up
from nothing: each either loads something that keeps its promises or refuses with one
message of its own error type (one line, naming the file); no other exception escapes.

``make test`` runs each property with a few examples (tests/fuzz/profiles.py);
``HYPOTHESIS_PROFILE=long .venv/bin/python -m pytest tests/fuzz`` searches far longer.
"""

from __future__ import annotations

import functools
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.mandrel_io import (
    MAX_FACES,
    MAX_VERTICES,
    MIN_THICKNESS_M,
    load_mandrel,
    principal_thickness,
)
from planner.trajectory import TrajectoryError
from planner.trajectory_io import accept_trajectory
from tests.fuzz import bad_files
from tests.fuzz.mutate import HOSTILE_NUMBERS, mutated, mutated_glb
from tests.fuzz.profiles import FUZZ
from twin.control.gains_file import gains_from_text
from twin.model.cell import Cell, nominal_cell
from twin.model.errors import MeshError, ScenarioError
from twin.run.scenario_file import scenario_file_from_text, scenario_toml
from twin.study.results import read_results
from twin.study.spec import StudyError, study_from_text

T = TypeVar("T")
ROOT = Path(__file__).resolve().parents[2]
LONGEST_MESSAGE = 4_000
"""No refusal is longer (a file of many bad keys names each, each value cut short)."""


def refused_or_loaded(call: Callable[[], T], error: type[Exception], name: str) -> T | None:
    """What ``call`` loads, or None when it refuses with one ``error`` whose message is one
    line naming the file; any other exception propagates and fails the test."""
    try:
        return call()
    except error as e:
        message = str(e)
        assert message and "\n" not in message and "\r" not in message, repr(message)
        assert len(message) <= LONGEST_MESSAGE, message[:200]
        assert name in message, message
        return None


@functools.cache
def _cell() -> Cell:
    return nominal_cell()


@functools.cache
def _seed(kind: str) -> bytes:
    seeds: dict[str, Callable[[], bytes]] = {
        "course.csv": bad_files.course_csv,
        "course.json": bad_files.course_json,
        "part.stl": lambda: bad_files.box_mesh("stl"),
        "ascii.stl": lambda: bad_files.ascii_box("stl"),
        "part.obj": lambda: bad_files.box_mesh("obj"),
        "part.ply": lambda: bad_files.box_mesh("ply"),
        "ascii.ply": lambda: bad_files.ascii_box("ply"),
        "part.glb": lambda: bad_files.box_mesh("glb"),
        "gains.json": lambda: (ROOT / "examples/tuning/pblf_cell.gains.json").read_bytes(),
        "study.toml": lambda: (ROOT / "examples/robustness_study.toml").read_bytes(),
        "scenario.toml": lambda: scenario_toml(_default_scenario()).encode(),
    }
    return seeds[kind]()


def _default_scenario() -> Any:
    from twin.run import Scenario

    return Scenario()


# ---------------------------------------------------------------- courses


def _check_course(data: bytes, name: str) -> None:
    traj = refused_or_loaded(lambda: accept_trajectory(data, name), TrajectoryError, name)
    if traj is not None:
        assert len(traj) >= 2 and np.all(np.isfinite(traj.poses)) and np.all(np.diff(traj.t) > 0)


@FUZZ
@given(data=st.data(), name=st.sampled_from(["course.csv", "course.json"]))
def test_a_broken_course_file_loads_or_is_refused_in_one_line(data: Any, name: str) -> None:
    """The guide's course, as CSV or JSON, with bytes flipped, cut, repeated, dropped or
    inserted and numbers replaced by huge, NaN, negative or overlong ones."""
    _check_course(data.draw(mutated(_seed(name))), name)


_CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from([h.decode() for h in HOSTILE_NUMBERS]),
    st.integers(-(10**30), 10**30).map(str),
)


@FUZZ
@given(
    rows=st.lists(st.lists(_CELL, min_size=7, max_size=7), min_size=0, max_size=12),
    header=st.permutations(["t_s", "x_mm", "y_m", "z_mm", "gamma_deg", "beta_rad", "alpha_deg"]),
)
def test_a_made_up_course_loads_or_is_refused_in_one_line(
    rows: list[list[str]], header: list[str]
) -> None:
    """A CSV of any header order (units mixed on purpose) and any cells, finite or not."""
    text = ",".join(header) + "\n" + "\n".join(",".join(r) for r in rows)
    _check_course(text.encode(), "made.csv")


# ---------------------------------------------------------------- mandrels


def _check_mesh(data: bytes, name: str) -> None:
    loaded = refused_or_loaded(lambda: load_mandrel(data, name, _cell()), MeshError, name)
    if loaded is None:
        return
    mesh = loaded.mandrel.mesh
    v = np.asarray(mesh.vertices)
    assert v.shape[1] == 3 and np.all(np.isfinite(v))
    assert 0 < len(mesh.faces) <= MAX_FACES and len(v) <= MAX_VERTICES
    assert principal_thickness(v)[0] >= MIN_THICKNESS_M


@FUZZ
@given(data=st.data())
@pytest.mark.parametrize(
    "name", ["part.stl", "ascii.stl", "part.obj", "part.ply", "ascii.ply", "part.glb"]
)
def test_a_broken_mesh_file_loads_or_is_refused_in_one_line(data: Any, name: str) -> None:
    """The box in every mesh format, its bytes broken (and, for the text formats, its numbers
    replaced): a mandrel that is one, or one MeshError."""
    binary = name in ("part.stl", "part.ply", "part.glb")
    _check_mesh(data.draw(mutated(_seed(name), numbers=not binary)), name)


@FUZZ
@given(data=st.data())
def test_a_glb_with_a_hostile_layout_loads_or_is_refused_in_one_line(data: Any) -> None:
    """The box as a GLB whose JSON layout has values replaced (counts, indices, node lists
    made huge, negative, of the wrong kind or repeated) and is read as laid out."""
    _check_mesh(data.draw(mutated_glb(_seed("part.glb"))), "part.glb")


# ---------------------------------------------------------------- gains, scenario, study files


def _text(data: bytes) -> str:
    return data.decode("utf-8", "replace")


@FUZZ
@given(data=st.data())
def test_a_broken_gains_file_loads_or_is_refused_in_one_line(data: Any) -> None:
    """A tuning's gains.json broken: gains in their ranges, or one ScenarioError."""
    text = _text(data.draw(mutated(_seed("gains.json"))))
    loaded = refused_or_loaded(
        lambda: gains_from_text(text, "gains.json"), ScenarioError, "gains.json"
    )
    if loaded is not None:
        assert all(np.isfinite(v) for v in vars(loaded.gains).values() if isinstance(v, float))


@FUZZ
@given(data=st.data())
def test_a_broken_scenario_file_loads_or_is_refused_in_one_line(data: Any) -> None:
    """The default scenario.toml broken: a scenario, or one ScenarioError naming the file."""
    text = _text(data.draw(mutated(_seed("scenario.toml"))))
    path = Path("broken/scenario.toml")
    refused_or_loaded(lambda: scenario_file_from_text(text, path), ScenarioError, str(path))


@FUZZ
@given(data=st.data())
def test_a_broken_study_file_loads_or_is_refused_in_one_line(data: Any) -> None:
    """The robustness study broken: a study, or one StudyError naming the file."""
    text = _text(data.draw(mutated(_seed("study.toml"))))
    path = Path("broken/study.toml")
    refused_or_loaded(lambda: study_from_text(text, path), StudyError, str(path))


# ---------------------------------------------------------------- a results folder


@FUZZ
@given(data=st.data(), which=st.sampled_from(["study.json", "results.csv"]))
def test_a_broken_results_folder_is_read_or_refused_in_one_line(data: Any, which: str) -> None:
    """A results folder whose study.json or results.csv is broken: its rows, or one ValueError
    naming the file."""
    files = dict(bad_files.results_folder_files())
    files[which] = data.draw(mutated(files[which]))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, content in files.items():
            (folder / name).write_bytes(content)
        read = refused_or_loaded(lambda: read_results(folder), ValueError, which)
    if read is not None:
        doc, rows = read
        assert isinstance(doc, dict) and isinstance(rows, list)


# ---------------------------------------------------------------- a cell log


@functools.cache
def _log_seed(kind: str) -> bytes:
    import io

    from tests.logs.test_reader import _log
    from twin.logs import log_to_csv
    from twin.logs.writer import log_to_mcap

    log = _log(20)
    if kind == "log.csv":
        return log_to_csv(log).encode()
    out = io.BytesIO()
    log_to_mcap(log, out, block=5)
    return out.getvalue()


@FUZZ
@given(data=st.data(), name=st.sampled_from(["log.csv", "log.mcap"]))
def test_a_broken_cell_log_is_read_or_refused_in_one_line(data: Any, name: str) -> None:
    """A made-up cell log, in the wide CSV layout or as MCAP, its bytes broken (and a CSV's
    numbers made huge, NaN or overlong): a checked log, or one CellLogError naming the file."""
    from twin.logs import CellLogError, log_from_bytes

    broken = data.draw(mutated(_log_seed(name), numbers=name == "log.csv"))
    log = refused_or_loaded(lambda: log_from_bytes(broken, name), CellLogError, name)
    if log is not None:
        assert np.all(np.diff(log.t_s) > 0) and np.all(np.isfinite(log.t_s))
