"""Trajectory files (design.md §12): CSV and JSON, loaded with one clear message per problem.

CSV: ``#`` lines are comments; one header row; columns ``t_s``, then ``x_mm,y_mm,z_mm`` (or
``x_m,y_m,z_m``) and ``gamma_deg,beta_deg,alpha_deg`` (or ``..._rad``), in any order.

JSON: ``{"units": {"length": "mm"|"m", "angle": "deg"|"rad"}, "t_s": [...],
"pose": [[x, y, z, gamma, beta, alpha], ...]}``.

Every problem raises ``TrajectoryError`` with the file, the line (and column or field) and the fix;
nothing else escapes the loaders (their property tests feed them random and broken input).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from planner.trajectory import RelativeTrajectory, TrajectoryError, TrajectoryLimits
from twin.files import UntrustedFileError, read_bytes
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import overlong_number, shown
from twin.model.ranges import finite_number

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_TIME_S",
    "MAX_ANGLE_RAD",
    "accept_trajectory",
    "load_trajectory",
    "parse_trajectory",
    "parse_csv",
    "parse_json",
    "save_csv",
    "save_json",
]

MAX_FILE_BYTES = 20 * 1024 * 1024
"""Largest trajectory file accepted [bytes] (20 MiB: about 200,000 samples of CSV)."""

_LENGTH = {"mm": 1e-3, "m": 1.0}
_ANGLE = {"deg": math.pi / 180.0, "rad": 1.0}
_AXES_L = ("x", "y", "z")
_AXES_A = ("gamma", "beta", "alpha")


MAX_POSITION_M = 1.0e4
"""Farthest head position from F_ref a file may give [m]: beyond 10 km the numbers are wrong
whatever their unit, and speeds of them overflow (a cell in millimetres read as metres stays
below it, and its speed check says so)."""


MAX_TIME_S = 1.0e10
"""Largest time a file may give, from zero either way [s]: 317 years, beyond any clock's reading
(a course stamped with Unix times stays below it), and the most whose differences a float still
resolves to a microsecond."""
MAX_ANGLE_RAD = 1.0e5
"""Largest angle a file may give [rad]: 16,000 turns, more than a course of the longest kind
turns (and where a float still resolves an angle to 1e-11 rad)."""


def _decode(data: bytes, name: str) -> str:
    if len(data) > MAX_FILE_BYTES:
        raise TrajectoryError(
            f"{name}: file is {len(data) / 2**20:.1f} MiB, over the {MAX_FILE_BYTES // 2**20} MiB limit; "
            "split the course or sample it more coarsely"
        )
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise TrajectoryError(
            f"{name}: the file is UTF-16 text (as some spreadsheet programs save it); save it "
            "as UTF-8 (CSV UTF-8)"
        )
    if b"\x00" in data:
        raise TrajectoryError(
            f"{name}: file contains NUL bytes: it is binary, not a CSV or JSON text file"
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise TrajectoryError(
            f"{name}, line {line}: not valid UTF-8 text (byte 0x{data[e.start]:02x}); save the file as UTF-8"
        ) from None
    return text


def _split_unit(col: str, name: str, line: int, column: int) -> tuple[str, str]:
    base, sep, unit = col.strip().rpartition("_")
    if not sep:
        raise TrajectoryError(
            f"{name}, line {line}, column {column}: header {shown(col)} has no unit; write it as e.g. x_mm, "
            "gamma_deg or t_s"
        )
    return base, unit


def parse_csv(text: str, name: str = "trajectory.csv") -> RelativeTrajectory:
    """A trajectory from CSV text; ``TrajectoryError`` with line and column on any problem."""
    lines = text.splitlines()
    header_line = None
    for i, raw in enumerate(lines, start=1):
        s = raw.strip()
        if s and not s.startswith("#"):
            header_line = i
            break
    if header_line is None:
        raise TrajectoryError(
            f"{name}: no header row; the first non-comment line must name the columns (t_s, x_mm, ...)"
        )
    cols = [c.strip() for c in lines[header_line - 1].split(",")]
    index: dict[str, int] = {}
    scale: dict[str, float] = {}
    for j, col in enumerate(cols, start=1):
        base, unit = _split_unit(col, name, header_line, j)
        if base == "t":
            if unit != "s":
                raise TrajectoryError(
                    f"{name}, line {header_line}, column {j}: time must be in seconds: write t_s"
                )
            factor = 1.0
        elif base in _AXES_L:
            if unit not in _LENGTH:
                raise TrajectoryError(
                    f"{name}, line {header_line}, column {j}: unknown length unit {shown(unit)} in {shown(col)}; use mm or m"
                )
            factor = _LENGTH[unit]
        elif base in _AXES_A:
            if unit not in _ANGLE:
                raise TrajectoryError(
                    f"{name}, line {header_line}, column {j}: unknown angle unit {shown(unit)} in {shown(col)}; use deg or rad"
                )
            factor = _ANGLE[unit]
        else:
            raise TrajectoryError(
                f"{name}, line {header_line}, column {j}: unknown column {shown(col)}; the columns are t_s, x, y, z "
                "(_mm or _m) and gamma, beta, alpha (_deg or _rad)"
            )
        if base in index:
            raise TrajectoryError(
                f"{name}, line {header_line}, column {j}: column {shown(base)} appears twice"
            )
        index[base] = j - 1
        scale[base] = factor
    missing = [c for c in ("t", *_AXES_L, *_AXES_A) if c not in index]
    if missing:
        raise TrajectoryError(
            f"{name}, line {header_line}: missing column(s) {', '.join(missing)}; the header needs t_s, "
            "x, y, z (_mm or _m) and gamma, beta, alpha (_deg or _rad)"
        )
    for axes, kind in ((_AXES_L, "position"), (_AXES_A, "angle")):
        if len({scale[a] for a in axes}) > 1:  # one column in the wrong unit makes the course jump
            named = ", ".join(cols[index[a]] for a in axes)
            raise TrajectoryError(
                f"{name}, line {header_line}: the {kind} columns mix units ({named}); give all "
                "three in one unit"
            )
    order = ["t", *_AXES_L, *_AXES_A]
    rows: list[list[float]] = []
    line_of: list[int] = []
    for i in range(header_line, len(lines)):
        raw = lines[i].strip()
        if not raw or raw.startswith("#"):
            continue
        cells = [c.strip() for c in raw.split(",")]
        if len(cells) != len(cols):
            raise TrajectoryError(
                f"{name}, line {i + 1}: {len(cells)} values where the header has {len(cols)} columns"
            )
        row = []
        for key in order:
            j = index[key]
            try:
                v = float(cells[j])
            except ValueError:
                raise TrajectoryError(
                    f"{name}, line {i + 1}, column {j + 1} ({cols[j]}): {shown(cells[j])} is not a number"
                ) from None
            if not math.isfinite(v):
                raise TrajectoryError(
                    f"{name}, line {i + 1}, column {j + 1} ({cols[j]}): {shown(cells[j])} is not a finite number"
                )
            row.append(v * scale[key])
        rows.append(row)
        line_of.append(i + 1)
    return _build(np.array(rows).reshape(-1, 7), line_of, name, "line")


def parse_json(text: str, name: str = "trajectory.json") -> RelativeTrajectory:
    """A trajectory from JSON text; ``TrajectoryError`` naming the field on any problem."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise TrajectoryError(
            f"{name}, line {e.lineno}, column {e.colno}: invalid JSON ({e.msg})"
        ) from None
    except RecursionError:
        raise TrajectoryError(f"{name}: JSON nested too deeply") from None
    except ValueError:  # an integer too long to convert (not a JSONDecodeError)
        raise TrajectoryError(f"{name}, {overlong_number(text)}; fix the file") from None
    if not isinstance(doc, dict):
        raise TrajectoryError(
            f"{name}: the top level must be an object with fields units, t_s and pose"
        )
    unknown = sorted(set(doc) - {"units", "t_s", "pose", "comment", "name"})
    if unknown:
        raise TrajectoryError(
            f"{name}: unknown field(s) {', '.join(shown(str(u), 30)[1:-1] for u in unknown[:5])}; expected units, t_s, pose"
        )
    units = doc.get("units")
    if not isinstance(units, dict) or "length" not in units or "angle" not in units:
        raise TrajectoryError(
            f'{name}: field "units" is missing or incomplete; write "units": {{"length": "mm", "angle": "deg"}}'
        )
    lu, au = units["length"], units["angle"]
    if not isinstance(lu, str) or lu not in _LENGTH:
        raise TrajectoryError(f'{name}: field "units.length" is {shown(lu)}; use "mm" or "m"')
    if not isinstance(au, str) or au not in _ANGLE:
        raise TrajectoryError(f'{name}: field "units.angle" is {shown(au)}; use "deg" or "rad"')
    t, pose = doc.get("t_s"), doc.get("pose")
    if not isinstance(t, list):
        raise TrajectoryError(f'{name}: field "t_s" must be a list of times in seconds')
    if not isinstance(pose, list):
        raise TrajectoryError(
            f'{name}: field "pose" must be a list of [x, y, z, gamma, beta, alpha] rows'
        )
    if len(t) != len(pose):
        raise TrajectoryError(
            f'{name}: "t_s" has {len(t)} entries but "pose" has {len(pose)}; they must match'
        )
    rows = []
    for i, (ti, pi) in enumerate(zip(t, pose, strict=True)):
        if not isinstance(pi, list) or len(pi) != 6:
            raise TrajectoryError(
                f'{name}: field "pose[{i}]" must be a list of 6 numbers [x, y, z, gamma, beta, alpha]'
            )
        vals = [ti, *pi]
        for j, v in enumerate(vals):
            field = f"t_s[{i}]" if j == 0 else f"pose[{i}][{j - 1}]"
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise TrajectoryError(f'{name}: field "{field}" is {shown(v)}, not a number')
            if not finite_number(v):  # NaN, infinity, or an integer too large for a float
                raise TrajectoryError(f'{name}: field "{field}" is not a finite number')
        l_s, a_s = _LENGTH[lu], _ANGLE[au]
        rows.append(
            [float(ti)] + [float(v) * l_s for v in pi[:3]] + [float(v) * a_s for v in pi[3:]]
        )
    return _build(
        np.array(rows, dtype=float).reshape(-1, 7), list(range(len(rows))), name, "t_s index"
    )


def _build(arr: np.ndarray, where: list[int], name: str, unit: str) -> RelativeTrajectory:
    if len(arr) < 2:
        raise TrajectoryError(f"{name}: {len(arr)} sample(s); a trajectory needs at least 2")
    late = np.flatnonzero(np.abs(arr[:, 0]) > MAX_TIME_S)
    if len(late):
        i = int(late[0])
        raise TrajectoryError(
            f"{name}, {unit} {where[i]}: time {arr[i, 0]:.3g} s is beyond any clock (over "
            f"{MAX_TIME_S:.0e} s from zero); give the times in seconds, e.g. from the course's start"
        )
    wound = np.flatnonzero(np.any(np.abs(arr[:, 4:]) > MAX_ANGLE_RAD, axis=1))
    if len(wound):
        i = int(wound[0])
        raise TrajectoryError(
            f"{name}, {unit} {where[i]}: an angle of {np.abs(arr[i, 4:]).max():.3g} rad, over "
            f"{MAX_ANGLE_RAD:.0e} rad (16,000 turns); check the values and their units"
        )
    bad = np.flatnonzero(np.diff(arr[:, 0]) <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        raise TrajectoryError(
            f"{name}, {unit} {where[i]}: time {arr[i, 0]} s does not increase (previous {arr[i - 1, 0]} s); "
            "times must be strictly increasing"
        )
    far = np.flatnonzero(np.any(np.abs(arr[:, 1:4]) > MAX_POSITION_M, axis=1))
    if len(far):
        i = int(far[0])
        raise TrajectoryError(
            f"{name}, {unit} {where[i]}: the head at {np.abs(arr[i, 1:4]).max():.3g} m from the "
            f"mandrel's frame is far outside any cell (over {MAX_POSITION_M:g} m); check the "
            "values and their units"
        )
    return RelativeTrajectory(arr[:, 0], arr[:, 1:], name)


def parse_trajectory(data: bytes, name: str) -> RelativeTrajectory:
    """Parse file bytes by the name's extension (.csv or .json)."""
    text = _decode(data, name)
    suffix = Path(name).suffix.lower()
    if suffix == ".csv":
        return parse_csv(text, name)
    if suffix == ".json":
        return parse_json(text, name)
    raise TrajectoryError(
        f"{name}: unknown trajectory format {shown(suffix)}; use a .csv or .json file"
    )


def accept_trajectory(
    data: bytes, name: str, limits: TrajectoryLimits | None = None, dt: float = CONTROL_DT
) -> RelativeTrajectory:
    """The one routine every trajectory file and upload goes through: parse the bytes (format by
    the name's extension), check them against the limits and resample them to dt [s]."""
    traj = parse_trajectory(data, name)
    traj.check_limits(limits or TrajectoryLimits(), dt)
    return traj.resample(dt)


def load_trajectory(
    path: str | Path, limits: TrajectoryLimits | None = None, dt: float = CONTROL_DT
) -> RelativeTrajectory:
    """``accept_trajectory`` on a file path, read as an untrusted file: a regular file (a FIFO
    or a device is refused before a byte is read) of at most ``MAX_FILE_BYTES``, counted while
    read."""
    p = Path(path)
    try:
        data = read_bytes(p, MAX_FILE_BYTES)
    except UntrustedFileError as e:
        raise TrajectoryError(f"{e} (a course file)") from None
    except OSError as e:
        raise TrajectoryError(f"{p}: cannot read the file ({e.strerror})") from None
    return accept_trajectory(data, str(p), limits, dt)


def _to_units(traj: RelativeTrajectory, length: str, angle: str) -> np.ndarray:
    if length not in _LENGTH or angle not in _ANGLE:
        raise TrajectoryError(f"units must be mm|m and deg|rad, got {length}, {angle}")
    out = traj.poses.copy()
    out[:, :3] /= _LENGTH[length]
    out[:, 3:] /= _ANGLE[angle]
    return out


def save_csv(
    traj: RelativeTrajectory, path: str | Path, length: str = "mm", angle: str = "deg"
) -> None:
    """Write a trajectory as CSV (design.md §12) in the given units."""
    vals = _to_units(traj, length, angle)
    head = ["t_s"] + [f"{a}_{length}" for a in _AXES_L] + [f"{a}_{angle}" for a in _AXES_A]
    lines = [f"# {traj.name}: head tip pose in F_ref", ",".join(head)]
    lines += [",".join(f"{v:.9g}" for v in (t, *row)) for t, row in zip(traj.t, vals, strict=True)]
    Path(path).write_text("\n".join(lines) + "\n")


def save_json(
    traj: RelativeTrajectory, path: str | Path, length: str = "mm", angle: str = "deg"
) -> None:
    """Write a trajectory as JSON (design.md §12) in the given units."""
    vals = _to_units(traj, length, angle)
    doc = {
        "units": {"length": length, "angle": angle},
        "t_s": [round(float(t), 9) for t in traj.t],
        "pose": [[round(float(v), 9) for v in row] for row in vals],
    }
    Path(path).write_text(json.dumps(doc))
