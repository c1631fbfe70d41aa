"""planner/trajectory_io.py: the file formats of design.md §8, and one clear error for every bad input."""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.courses import semicircle
from planner.trajectory import TrajectoryError, TrajectoryLimits
from planner.trajectory_io import (
    MAX_FILE_BYTES,
    accept_trajectory,
    load_trajectory,
    parse_trajectory,
    save_csv,
    save_json,
)

HEADER = "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg"


def _csv(*rows: str, header: str = HEADER) -> bytes:
    return ("# a comment\n" + header + "\n" + "\n".join(rows) + "\n").encode()


def test_csv_and_json_round_trip(tmp_path: Path) -> None:
    """A built-in course saved as CSV (mm, deg) and JSON (m, rad) loads back to 1e-9."""
    traj = semicircle()
    for fn, save, units in (
        ("a.csv", save_csv, ("mm", "deg")),
        ("a.json", save_json, ("m", "rad")),
    ):
        p = tmp_path / fn
        save(traj, p, *units)
        back = load_trajectory(p)
        np.testing.assert_allclose(back.t, traj.t, atol=1e-9)
        np.testing.assert_allclose(back.poses, traj.poses, atol=1e-8)


def test_units_are_applied() -> None:
    """x_mm and gamma_deg are converted to metres and radians; m and rad are taken as they are."""
    a = parse_trajectory(_csv("0,10,0,250,90,0,0", "1,20,0,250,90,0,0"), "a.csv")
    assert a.poses[0, 0] == pytest.approx(0.01) and a.poses[0, 3] == pytest.approx(math.pi / 2)
    b = parse_trajectory(
        _csv(
            "0,0.01,0,0.25,1,0,0",
            "1,0.02,0,0.25,1,0,0",
            header="t_s,x_m,y_m,z_m,gamma_rad,beta_rad,alpha_rad",
        ),
        "b.csv",
    )
    assert b.poses[0, 0] == pytest.approx(0.01) and b.poses[0, 3] == pytest.approx(1.0)


def test_columns_may_come_in_any_order() -> None:
    """Columns are found by name, not by position."""
    a = parse_trajectory(
        _csv(
            "0,0,0,0,250,0,10",
            "1,0,0,0,250,0,20",
            header="t_s,gamma_deg,beta_deg,alpha_deg,z_mm,y_mm,x_mm",
        ),
        "a.csv",
    )
    assert a.poses[1, 0] == pytest.approx(0.02)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (
            _csv("0,1,2,3,0,0,0", header="t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg"),
            r"line 2: missing column\(s\) alpha",
        ),
        (
            _csv("0,1,2,3,0,0,0,5", header=HEADER + ",speed_mms"),
            r"line 2, column 8: unknown column 'speed_mms'",
        ),
        (
            _csv("0,1,2,3,0,0,0", header="t_s,x,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg"),
            r"line 2, column 2: header 'x' has no unit",
        ),
        (
            _csv("0,1,2,3,0,0,0", header="t_s,x_in,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg"),
            r"unknown length unit 'in'",
        ),
        (
            _csv("0,1,2,3,0,0,0", header="t_s,x_mm,y_m,z_mm,gamma_deg,beta_deg,alpha_deg"),
            r"line 2: the position columns mix units \(x_mm, y_m, z_mm\); give all three in one",
        ),
        (
            _csv("0,1,2,3,0,0,0", header="t_s,x_mm,y_mm,z_mm,gamma_deg,beta_rad,alpha_deg"),
            r"the angle columns mix units \(gamma_deg, beta_rad, alpha_deg\)",
        ),
        (
            _csv("0,1,2,3,0,0,0", "1,2,abc,3,0,0,0"),
            r"line 4, column 3 \(y_mm\): 'abc' is not a number",
        ),
        (
            _csv("0,1,2,3,0,0,0", "1,2,nan,3,0,0,0"),
            r"line 4, column 3 \(y_mm\): 'nan' is not a finite number",
        ),
        (_csv("0,1,2,3,0,0,0"), r"1 sample\(s\); a trajectory needs at least 2"),
        (_csv("0,1,2,3,0,0,0", "0,2,2,3,0,0,0"), r"line 4: time 0.0 s does not increase"),
        (_csv("0,1,2,3,0,0,0", "1,2,2"), r"line 4: 3 values where the header has 7 columns"),
        (b"\x89PNG\r\n\x1a\n\x00\x00garbage", r"NUL bytes: it is binary"),
        ("t_s,x_mm\n0,\xe9".encode("latin-1"), r"line 2: not valid UTF-8"),
        (b"# only comments\n", r"no header row"),
    ],
)
def test_bad_csv_names_the_problem_and_place(data: bytes, match: str) -> None:
    """Each broken CSV raises TrajectoryError with file, line (and column) and what to fix."""
    with pytest.raises(TrajectoryError, match=match) as e:
        parse_trajectory(data, "bad.csv")
    assert str(e.value).startswith("bad.csv")


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ('{"t_s": [0, 1], "pose": [[0,0,0,0,0,0],[0,0,0,0,0,0]]}', r'"units" is missing'),
        (
            '{"units": {"length": "ft", "angle": "deg"}, "t_s": [0, 1], "pose": []}',
            r'"units.length" is \'ft\'',
        ),
        (
            '{"units": {"length": "mm", "angle": "deg"}, "t_s": [0, 1], "pose": [[0,0,0,0,0,0]]}',
            r'"t_s" has 2 entries but "pose" has 1',
        ),
        (
            '{"units": {"length": "mm", "angle": "deg"}, "t_s": [0, "a"], "pose": [[0,0,0,0,0,0],[0,0,0,0,0,0]]}',
            r'"t_s\[1\]" is \'a\', not a number',
        ),
        (
            '{"units": {"length": "mm", "angle": "deg"}, "t_s": [0, 1], "pose": [[0,0,0,0,0,0],[0,0,0]]}',
            r'"pose\[1\]" must be a list of 6',
        ),
        (
            '{"units": {"length": "mm", "angle": "deg"}, "t_s": [0, 1], "pose": [[0,0,0,0,0,0],[0,0,0,0,0,0]], "speed": 1}',
            r"unknown field\(s\) speed",
        ),
        (
            '{"units": {"length": "mm", "angle": "deg"}, "t_s": [0, 1e999], "pose": [[0,0,0,0,0,0],[0,0,0,0,0,0]]}',
            r'"t_s\[1\]" is not a finite',
        ),
        ('{"units": ', r"line 1, column 11: invalid JSON"),
        ("[1, 2]", r"top level must be an object"),
        (
            '{"units": {"length": "mm", "angle": "deg"}, "t_s": [0, 1'
            + "0" * 400
            + '], "pose": [[0,0,0,0,0,0],[0,0,0,0,0,0]]}',
            r'"t_s\[1\]" is not a finite',
        ),
    ],
)
def test_bad_json_names_the_field(doc: str, match: str) -> None:
    """Each broken JSON raises TrajectoryError naming the field (or line and column) and the fix."""
    with pytest.raises(TrajectoryError, match=match):
        parse_trajectory(doc.encode(), "bad.json")


def test_limits_are_checked_on_load(tmp_path: Path) -> None:
    """Too fast, too sudden or an orientation flip between samples is refused with the time."""
    p = tmp_path / "fast.csv"
    p.write_bytes(_csv("0,0,0,250,0,0,0", "1,500,0,250,0,0,0"))
    with pytest.raises(
        TrajectoryError, match=r"speed 500.0 mm/s at t = 0.000 s exceeds the limit of 100 mm/s"
    ):
        load_trajectory(p)
    p.write_bytes(_csv("0,0,0,250,0,0,0", "1,1,0,250,90,0,0"))
    with pytest.raises(
        TrajectoryError, match=r"orientation jumps 90.0 deg between samples 0 and 1"
    ):
        load_trajectory(p)
    p.write_bytes(_csv("0,0,0,250,0,0,0", "0.03,2.9,0,250,0,0,0", "0.06,2.9,0,250,0,0,0"))
    with pytest.raises(TrajectoryError, match=r"acceleration .* exceeds the limit"):
        load_trajectory(p, TrajectoryLimits(max_accel=1.0))


def test_millimetres_given_as_metres_are_suspected_by_name(tmp_path: Path) -> None:
    """A course in mm under x_m headers runs 1000 times too fast: the message names the unit fix
    besides the slowing; a course merely too fast is told only to slow down."""
    p = tmp_path / "mm_as_m.csv"
    header = "t_s,x_m,y_m,z_m,gamma_deg,beta_deg,alpha_deg"
    p.write_bytes(_csv("0,0,0,250,0,0,0", "10,200,0,250,0,0,0", header=header))
    with pytest.raises(TrajectoryError, match=r"200 times the limit is more likely millimetres"):
        load_trajectory(p)
    p.write_bytes(_csv("0,0,0,250,0,0,0", "1,500,0,250,0,0,0"))
    with pytest.raises(TrajectoryError, match=r"100 mm/s; slow the course down") as e:
        load_trajectory(p)
    assert "more likely millimetres" not in str(e.value)


def test_oversize_file_is_refused_before_parsing(tmp_path: Path) -> None:
    """A file over the size cap is refused with the cap in the message."""
    p = tmp_path / "big.csv"
    p.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    with pytest.raises(TrajectoryError, match=r"big.csv holds more than 20 MiB"):
        load_trajectory(p)
    with pytest.raises(TrajectoryError, match=r"over the 20 MiB limit"):
        parse_trajectory(b"#" * (MAX_FILE_BYTES + 1), "big.csv")


def test_unknown_extension_is_refused() -> None:
    """Only .csv and .json are trajectory files."""
    with pytest.raises(TrajectoryError, match=r"unknown trajectory format '.txt'"):
        parse_trajectory(b"t_s\n", "a.txt")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.sampled_from(["x.csv", "x.json"]))
def test_random_bytes_load_or_raise_the_domain_error(data: bytes, name: str) -> None:
    """Any bytes either load or raise TrajectoryError, never another exception."""
    with contextlib.suppress(TrajectoryError):
        parse_trajectory(data, name)


_cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.text(max_size=6),
    st.just(""),
)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.sampled_from(
            ["t_s", "x_mm", "y_mm", "z_mm", "gamma_deg", "beta_deg", "alpha_deg", "x_m", "foo", "t"]
        ),
        min_size=1,
        max_size=8,
    ),
    st.lists(st.lists(_cell, min_size=1, max_size=8), max_size=5),
)
def test_random_csv_loads_or_raises_the_domain_error(
    header: list[str], rows: list[list[str]]
) -> None:
    """Random CSV-shaped text either loads or raises TrajectoryError."""
    text = ",".join(header) + "\n" + "\n".join(",".join(r) for r in rows)
    with contextlib.suppress(TrajectoryError):
        parse_trajectory(text.encode(), "x.csv")


_json_value = st.recursive(
    st.one_of(
        st.none(), st.booleans(), st.floats(), st.integers(-(10**400), 10**400), st.text(max_size=4)
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=4)
    ),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(
    st.fixed_dictionaries(
        {},
        optional={
            "units": st.one_of(
                _json_value,
                st.fixed_dictionaries(
                    {
                        "length": st.one_of(st.sampled_from(["mm", "m", "x"]), _json_value),
                        "angle": st.one_of(st.sampled_from(["deg", "rad", 1]), _json_value),
                    }
                ),
            ),
            "t_s": st.one_of(
                _json_value,
                st.lists(st.one_of(st.floats(), st.integers(-(10**400), 10**400)), max_size=4),
            ),
            "pose": st.one_of(
                _json_value,
                st.lists(
                    st.lists(st.one_of(st.floats(), st.integers()), min_size=5, max_size=7),
                    max_size=4,
                ),
            ),
        },
    )
)
def test_random_json_loads_or_raises_the_domain_error(doc: dict[str, object]) -> None:
    """Random JSON documents (huge integers, NaN, wrong shapes) either load or raise TrajectoryError."""
    try:
        text = json.dumps(doc)
    except (ValueError, OverflowError):
        return
    with contextlib.suppress(TrajectoryError):
        parse_trajectory(text.encode(), "x.json")


@pytest.mark.parametrize("units", [{"length": [], "angle": "deg"}, {"length": "mm", "angle": {}}])
def test_units_of_the_wrong_type_are_a_trajectory_error(units: dict[str, object]) -> None:
    """Non-string units (a list, an object) are refused with the field named, not a TypeError."""
    doc = json.dumps({"units": units, "t_s": [0, 1], "pose": [[0] * 6, [1] * 6]})
    with pytest.raises(TrajectoryError, match=r'field "units\.(length|angle)" is'):
        parse_trajectory(doc.encode(), "u.json")


def test_a_huge_cell_gives_a_short_message() -> None:
    """A CSV cell of 5,000,000 digits is quoted cut short: the message stays under 200 characters."""
    cell = "9" * 5_000_000 + "x"
    data = f"t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n0,{cell},0,0,0,0,0\n".encode()
    with pytest.raises(TrajectoryError, match="line 2, column 2") as e:
        parse_trajectory(data, "big.csv")
    assert len(str(e.value)) < 200


def test_a_utf16_csv_is_told_to_be_saved_as_utf8() -> None:
    """A spreadsheet's UTF-16 CSV (NUL bytes between the letters) is named as UTF-16, not as a
    binary file."""
    data = "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n0,0,0,0,0,0,0\n".encode("utf-16")
    with pytest.raises(TrajectoryError, match="is UTF-16 text .*; save it as UTF-8"):
        parse_trajectory(data, "sheet.csv")


def test_a_position_far_outside_any_cell_is_refused_by_line_before_any_speed() -> None:
    """1e308 mm overflowed the speed check (a numpy warning, then 'speed inf mm/s ... more likely
    millimetres'); a head over 10 km from F_ref is refused by its line instead."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning on the way
        with pytest.raises(TrajectoryError, match=r"a\.csv, line 4: the head at 1e\+305 m .* far"):
            parse_trajectory(_csv("0,10,0,250,0,0,0", "1,1e308,0,250,0,0,0"), "a.csv")


def test_a_course_shorter_than_one_control_interval_says_so() -> None:
    """Two samples 1e-12 s apart make one sample at 30 ms: said as the course's length, not as
    'got 1 sample' of a file that has two."""
    with pytest.raises(TrajectoryError, match=r"lasts 1e-12 s, less than one 30 ms control"):
        accept_trajectory(_csv("0,10,0,250,0,0,0", "1e-12,10,0,250,0,0,0"), "a.csv")


# ---------------------------------------------------------------- issue 35: untrusted course files


@pytest.mark.parametrize(
    ("data", "name", "message"),
    [
        (
            _csv("0,60,0,255,0,0,0", "1e308,61,0,255,0,0,0"),
            "late.csv",
            "late.csv, line 4: time 1e+308 s is beyond any clock (over 1e+10 s from zero); "
            "give the times in seconds, e.g. from the course's start",
        ),
        (
            b'{"units": {"length": "mm", "angle": "deg"}, "t_s": [-1e308, 1e308], '
            b'"pose": [[0, 0, 250, 0, 0, 0], [1, 0, 250, 0, 0, 0]]}',
            "late.json",
            "late.json, t_s index 0: time -1e+308 s is beyond any clock",
        ),
        (
            _csv("0,60,0,255,0,0,0", "1,61,0,255,1e300,0,0"),
            "wound.csv",
            "wound.csv, line 4: an angle of 1.75e+298 rad, over 1e+05 rad (16,000 turns)",
        ),
    ],
)
def test_times_and_angles_no_float_can_span_are_refused_by_line(
    data: bytes, name: str, message: str
) -> None:
    """A time of 1e308 s (an OverflowError escaped from the sample count) or an angle of 1e300
    deg is one TrajectoryError naming the line or index."""
    with pytest.raises(TrajectoryError) as e:
        accept_trajectory(data, name)
    assert str(e.value).startswith(message)


@pytest.mark.parametrize("target", ["/dev/zero", "fifo"])
def test_a_course_path_to_a_device_or_fifo_is_refused_unread(tmp_path: Path, target: str) -> None:
    """course.csv linking to /dev/zero (read until memory ran out) or a FIFO (it hung) is one
    TrajectoryError, at once."""
    import os
    import time

    p = tmp_path / "course.csv"
    if target == "fifo":
        os.mkfifo(p)
    else:
        p.symlink_to(target)
    t0 = time.perf_counter()
    kind = "a FIFO" if target == "fifo" else "a device"
    with pytest.raises(TrajectoryError, match=rf"course.csv is {kind}, not a regular file"):
        load_trajectory(p)
    assert time.perf_counter() - t0 < 1.0
