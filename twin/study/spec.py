"""A study file: headless options swept over a grid and random draws, and the runs it makes.

A study is a TOML file (design.md §15)::

    seeds = [0, 1]                  # every point runs with each seed (default [0])

    [base]                          # headless options by their long names, dashes as underscores
    trajectory = "semicircle"
    methods = ["pblf", "pblf_ff"]   # default: every method
    duration = 6

    [grid]                          # every combination of these values is a point
    calib_error = ["0,0,0", "12,0,0", "24,0,0"]
    latency_ms = [0, 30, 60]

    [random]                        # optional: n points drawn uniformly in [low, high]
    n = 10
    seed = 7                        # the draw's own seed (default 0)
    arm_error = [0.0, 1.0]

Values are what the command line takes (a list for ``methods``; a calibration error as the text
"12,0,0" or the list [12, 0, 0]). Each point, method and seed is one run. With both a grid and
random draws, every grid point is crossed with every draw. Options that take whole numbers or
steps (``latency_ms`` and the other delays: multiples of 10 ms; ``ply``, ``latency``) are drawn
among the allowed values in [low, high]. Every value of every point is checked before anything
runs; a bad one is refused with the file, line, key and the fix (``StudyError``).
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from twin.model.errors import ScenarioError, TwinError, shown, shown_path
from twin.model.ranges import finite_number
from twin.run.option import Option
from twin.run.options import option, options, scenario_from_values, spelled
from twin.run.scenario import Scenario
from twin.run.scenario_file import known_keys_hint, names_file
from twin.run.toml_text import FileSpot, parse_toml, read_toml_text

__all__ = [
    "StudyError",
    "StudySpec",
    "Point",
    "RunTask",
    "load_study",
    "study_from_text",
    "study_tasks",
    "scenario_key",
    "MAX_RUNS",
    "written",
    "read_text",
    "names_file",
    "FileSpot",
    "file_digest",
    "option_label",
]

MAX_RUNS = 100_000
"""Runs one study may ask for (points x methods x seeds)."""


def _step(opt: Option) -> float | None:
    """The step a swept option's values come in (random draws pick among its multiples)."""
    return opt.multiple_of or (1 if opt.kind == "integer" else None)


_TOP_KEYS = frozenset({"seeds", "base", "grid", "random", "record"})


class StudyError(TwinError):
    """A study file is wrong; the message names the file, line and key and says how to fix it."""


@dataclass(frozen=True)
class Point:
    """One point of the study: the swept options' values, as written in the file."""

    id: int
    """Its number, from 0 in the order grid x random."""
    values: dict[str, Any]
    """Swept option -> value (as the file wrote it, or as drawn)."""


@dataclass(frozen=True)
class StudySpec:
    """A parsed study file."""

    path: Path
    """Where it was read from (relative paths in it are relative to its folder)."""
    text: str
    """The file's text."""
    base: dict[str, Any]
    """Options every run shares."""
    grid: dict[str, list[Any]]
    """Swept options and their values."""
    random_n: int
    """Random points drawn (0: none)."""
    random_seed: int
    """Seed of the random draws."""
    random: dict[str, tuple[float, float]]
    """Randomly drawn options and their [low, high]."""
    seeds: tuple[int, ...]
    """Seeds each point runs with."""
    record: bool = False
    """Write every run as a cell log (``record = true``: DIR/logs/, design.md §17)."""

    @property
    def swept(self) -> list[str]:
        """The swept options, grid first, in the file's order."""
        return [*self.grid, *(k for k in self.random if k not in self.grid)]


@dataclass(frozen=True)
class RunTask:
    """One run of a study: a point, a method, a seed and the complete scenario."""

    point: int
    """The point's id."""
    method: str
    """The method's registry key."""
    seed: int
    """The run's seed."""
    scenario: Scenario
    """Everything the run needs (one method)."""
    key: str
    """Hash of the complete scenario: where its result is stored."""


@functools.cache
def option_label(key: str) -> tuple[str, str]:
    """A study option's (label, unit) for plot axes, from the option table
    (``('Measurement latency', 'ms')``; the key itself for an unknown one)."""
    try:
        o = option(key)
    except KeyError:
        return key, ""
    return o.label, o.unit


def _as_toml(value: Any) -> str:
    """A value for a message as the study file writes it (true, 1979-05-27, [1, 2]), not as
    Python shows it (True, datetime.date(1979, 5, 27))."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return shown("[" + ", ".join(_as_toml(v) for v in value) + "]")[1:-1]
    if hasattr(value, "isoformat"):
        return str(value.isoformat())
    return shown(value)


def written(value: Any) -> str:
    """A swept value as a results.csv cell: as the file wrote it (a list joined by commas)."""
    if isinstance(value, list):
        return ",".join(written(v) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


def read_text(path: str | Path) -> str:
    """A study or tuning file's text (``StudyError`` if it cannot be read)."""
    return read_toml_text(path, "study file", StudyError)


def load_study(path: str | Path) -> StudySpec:
    """Read and check a study file (``StudyError`` for anything wrong with it)."""
    return study_from_text(read_text(path), Path(path))


def study_from_text(text: str, path: Path, tables: frozenset[str] = frozenset()) -> StudySpec:
    """A study from its text (path: where it came from, for messages and relative paths).
    tables: further top-level tables the caller reads itself (a tuning's [tune]). Unknown
    options and bad values are all said at once; a file whose shape is wrong, at its first
    problem."""
    w = FileSpot(path, text, StudyError)
    doc = parse_toml(text, path, "study file", StudyError)
    if not doc:
        raise StudyError(
            f"{path}: the file sets nothing; give at least [base] or [grid] (see the user "
            "guide's Studies page)"
        )
    for k in doc:
        if k not in _TOP_KEYS | tables:
            keys = ", ".join(["seeds", "[base]", "[grid]", "[random]", *(f"[{t}]" for t in tables)])
            w.fail(None, k, f"unknown key; the file may have {keys}")
    known = {o.name: o for o in options()}
    problems: list[str] = []

    def table(name: str) -> dict[str, Any]:
        t = doc.get(name, {})
        if not isinstance(t, dict):
            w.fail(None, name, f"{name} must be a table: write [{name}] on a line of its own")
        return t

    base, grid, rnd = table("base"), table("grid"), table("random")
    for name, t in (("base", base), ("grid", grid)):
        for k in t:
            if k not in known:
                problems.append(w.message(name, k, f"unknown option; {known_keys_hint(k)}"))
    for k in ("seed",):
        if k in base or k in grid or k in rnd:
            where = "base" if k in base else "grid" if k in grid else None
            if where is not None:
                w.fail(where, k, "list the seeds at the top of the file: seeds = [0, 1, 2]")
    for k in ("methods",):
        if k in grid:
            w.fail(
                "grid", k, "every point runs every method: list them in [base] as methods = [...]"
            )
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            w.fail("grid", k, "a grid option maps to a non-empty list of values, e.g. [0, 30, 60]")
        if k in base:
            w.fail("grid", k, "is set in [base] too; keep it in one place")
        if len({repr(v) for v in values}) != len(values):
            w.fail("grid", k, "a value is listed twice (it would run the same point twice)")
    combos = math.prod(len(v) for v in grid.values())
    seeds = doc.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        w.fail(None, "seeds", "seeds must be a non-empty list of whole numbers, e.g. [0, 1, 2]")
    if len(set(seeds)) != len(seeds):
        w.fail(None, "seeds", "a seed is listed twice")
    n: Any = 0
    rseed: Any = 0
    ranges: dict[str, tuple[float, float]] = {}
    if rnd:
        n = rnd.get("n")
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_RUNS:
            w.fail(
                "random", "n", f"n (the points to draw) must be a whole number in [1, {MAX_RUNS}]"
            )
        rseed = rnd.get("seed", 0)
        if not isinstance(rseed, int) or isinstance(rseed, bool) or not 0 <= rseed < 2**32:
            w.fail("random", "seed", "the draw's seed must be a whole number in [0, 4294967295]")
        for k, v in rnd.items():
            if k in ("n", "seed"):
                continue
            if k not in known:
                problems.append(w.message("random", k, f"unknown option; {known_keys_hint(k)}"))
                continue
            if k in base or k in grid:
                w.fail("random", k, "is set in [base] or [grid] too; keep it in one place")
            if known[k].kind not in ("number", "integer"):
                w.fail(
                    "random",
                    k,
                    "[random] draws numbers, and this option takes names or lists of numbers; "
                    "give its values in [grid]",
                )
            if (
                not isinstance(v, list)
                or len(v) != 2
                or not all(finite_number(x) for x in v)
                or v[0] > v[1]
            ):
                w.fail("random", k, "a random option maps to [low, high], two numbers, low <= high")
            step = _step(known[k])
            if step is not None and math.floor(v[1] / step) < math.ceil(v[0] / step):
                w.fail("random", k, f"takes multiples of {step:g}; [low, high] holds none")
            problems += _random_range_problems(w, known[k], float(v[0]), float(v[1]))
            ranges[k] = (float(v[0]), float(v[1]))
        if not ranges and not problems:
            w.fail(None, "random", "[random] draws no option: add one, e.g. arm_error = [0, 1]")
    methods = base.get("methods")
    n_methods = len(methods) if isinstance(methods, list) and methods else len(Scenario().methods)
    if combos * max(int(n), 1) * len(seeds) * n_methods > MAX_RUNS:
        w.fail(None, None, f"asks for over {MAX_RUNS} runs (split the study)")
    record = doc.get("record", False)
    if not isinstance(record, bool):
        w.fail(None, "record", "record is true or false (write every run as a cell log)")
    spec = StudySpec(path, text, dict(base), dict(grid), n, rseed, ranges, tuple(seeds), record)
    # Check every value of the file now, before anything runs (values first, one by one, so a
    # message can name the key; then the combinations as whole scenarios, in study_tasks).
    for name, t in (("base", base), ("grid", grid)):
        for k, v in t.items():
            if k not in known:
                continue
            for value in v if name == "grid" else [v]:
                problem = _value_problem(w, known[k], name, value)
                if problem:
                    problems.append(problem)
                    break
    if problems:  # the file named once, then each problem at its line
        rest = [m.removeprefix(f"{path}, ") for m in problems[1:]]
        raise StudyError("; ".join([problems[0], *rest]))
    return spec


def _random_range_problems(w: FileSpot, opt: Option, lo: float, hi: float) -> list[str]:
    """Both extreme draws of a [random] option must be values the option takes (its range), so
    that whether the file is accepted does not depend on the draw."""
    step = _step(opt)
    ends: list[Any] = [lo, hi]
    if step is not None:
        ends = [math.ceil(lo / step) * step, math.floor(hi / step) * step]
        if float(step).is_integer():
            ends = [int(e) for e in ends]
    for end in ends:
        try:
            scenario_from_values({opt.name: end})
        except ScenarioError as e:
            return [
                w.message(
                    "random",
                    opt.name,
                    f"[low, high] reaches {shown(end)}: {spelled(e, lambda o: o.name)}",
                )
            ]
    return []


def _value_problem(w: FileSpot, opt: Option, table: str, value: Any) -> str:
    """'' when the option takes the value; else the message at its line."""
    try:
        opt.parse(value)
    except ScenarioError as e:
        return w.message(
            table, opt.name, f"value {_as_toml(value)}: {spelled(e, lambda o: o.name)}"
        )
    return ""


def _draws(spec: StudySpec) -> list[dict[str, Any]]:
    """The random points: uniform in [low, high] from the study's own seed, steps honoured."""
    if not spec.random_n:
        return [{}]
    rng = np.random.default_rng(spec.random_seed)
    out = []
    for _ in range(spec.random_n):
        d: dict[str, Any] = {}
        for k, (lo, hi) in spec.random.items():
            step = _step(option(k))
            if step is None:
                d[k] = float(rng.uniform(lo, hi))
            else:
                i = int(rng.integers(math.ceil(lo / step), math.floor(hi / step) + 1))
                d[k] = int(i * step) if float(step).is_integer() else i * step
        out.append(d)
    return out


def _points(spec: StudySpec) -> list[Point]:
    combos = list(itertools.product(*spec.grid.values())) if spec.grid else [()]
    points: list[Point] = []
    for combo in combos:
        for draw in _draws(spec):
            values = dict(zip(spec.grid, combo, strict=True)) | draw
            points.append(Point(len(points), values))
    return points


def _resolve_paths(spec: StudySpec, options: dict[str, Any]) -> dict[str, Any]:
    """Course and mandrel files named relative to the study file's folder."""
    out = dict(options)
    for k in ("trajectory", "mandrel", "gains"):
        v = out.get(k)
        if isinstance(v, str) and names_file(v):
            p = Path(v)
            if not p.is_absolute():
                p = (spec.path.parent / p).resolve()
            out[k] = str(p)
    return out


CHECK_NOTE_POINTS = 5000
"""From this many points on, a study says that it is checking them (it takes seconds)."""


def study_tasks(spec: StudySpec) -> tuple[list[Point], list[RunTask]]:
    """Every point and every run of the study, each run with its complete scenario."""
    w = FileSpot(spec.path, spec.text, StudyError)
    points = _points(spec)
    if len(points) * len(spec.seeds) > MAX_RUNS:
        w.fail(None, None, f"asks for over {MAX_RUNS} runs (split the study)")
    tasks: list[RunTask] = []
    if len(points) >= CHECK_NOTE_POINTS:
        # About 1.3 ms a point here: a study of 100,000 points was silent for minutes.
        print(
            f"checking the study's {len(points)} points before anything runs...",
            file=sys.stderr,
            flush=True,
        )
    for pt in points:
        values = _resolve_paths(spec, spec.base | pt.values)
        try:
            sc = scenario_from_values(values)
        except ScenarioError as e:
            culprit = _culprit(e, spec, pt)
            table = (
                "grid" if culprit in spec.grid else "random" if culprit in spec.random else "base"
            )
            detail = ", ".join(f"{k} = {written(v)}" for k, v in pt.values.items())
            w.fail(
                table,
                culprit,
                f"point {pt.id} ({detail or 'the base'}): {spelled(e, lambda o: o.name)}",
            )
        except TwinError as e:
            w.fail(None, None, f"point {pt.id}: {e}")
        for k in ("trajectory", "mandrel"):
            v = values.get(k)
            if isinstance(v, str) and v != str(getattr(sc, k)):
                continue
            if isinstance(v, str) and names_file(v) and not Path(v).is_file():
                table = "grid" if k in spec.grid else "base"
                w.fail(
                    table,
                    k,
                    f"no file {shown_path(v)} (relative paths start at the study file's folder)",
                )
            if isinstance(v, str) and names_file(v):
                st = Path(v).stat()
                reason = _file_problem(sc, k, (st.st_mtime_ns, st.st_size))
                if reason:
                    w.fail("grid" if k in spec.grid else "base", k, reason)
        for seed in spec.seeds:
            for m in sc.methods:
                try:
                    one = replace(sc, methods=(m,), seed=seed)
                except ScenarioError as e:
                    w.fail(None, "seeds", spelled(e, lambda o: o.name))
                k = scenario_key(one)
                tasks.append(RunTask(pt.id, m, seed, one, k))
        if len(tasks) > MAX_RUNS:
            w.fail(None, None, f"asks for over {MAX_RUNS} runs (split the study)")
    return points, tasks


@functools.lru_cache(maxsize=64)
def _file_problem(sc: Scenario, which: str, stamp: tuple[int, int]) -> str:
    """'' if the scenario's course or mandrel file loads as a run would load it; else why not
    (the runs would all fail on it). Read once per file version (stamp: its mtime and size)."""
    from twin.model.cell import nominal_cell
    from twin.run.course import scenario_mandrel, scenario_trajectory

    try:
        if which == "trajectory":
            scenario_trajectory(sc)
        else:
            scenario_mandrel(sc, nominal_cell())
    except TwinError as e:
        return str(e)
    return ""


def _culprit(e: ScenarioError, spec: StudySpec, pt: Point) -> str | None:
    """The study key a scenario error is about: the option it names, or the best guess from a
    field's name."""
    if e.field in pt.values or e.field in spec.base:
        return e.field
    field = e.field.removesuffix("_mm").removesuffix("_ms").removesuffix("_mm_deg")
    for k in [*pt.values, *spec.base]:
        if k == e.field or k.startswith(field) or field.startswith(k):
            return k
    return None


@functools.cache
def _project_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("afp-twin")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "source"


_DIGESTS: dict[tuple[str, int, int, int], str] = {}
"""file_digest's memory: (resolved path, device and inode, size, mtime in ns) -> SHA-256."""
_MAX_DIGESTS = 64
_MAX_DIGEST_BYTES = 64 << 20
"""Files larger than any loader takes (a mesh's 50 MiB) are not read for their digest: the
loader refuses them by name before anything runs."""


def file_digest(name: str) -> str:
    """SHA-256 of the file a value names ('' for a built-in name, a missing file, one that is
    not a regular file or one larger than any loader reads).

    Read once per version of the file, in blocks: a study of thousands of runs on one 20 MiB
    course asks for it once per run (its key, and the worker's planned-course key), and a changed
    file (another size or modification time) is read again.
    """
    if not names_file(name):
        return ""
    p = Path(name)
    try:
        st = p.stat()
    except OSError:
        return ""
    if not p.is_file() or st.st_size > _MAX_DIGEST_BYTES:
        return ""
    key = (str(p.resolve()), st.st_dev * 2**64 + st.st_ino, st.st_size, st.st_mtime_ns)
    digest = _DIGESTS.get(key)
    if digest is None:
        h = hashlib.sha256()
        try:
            with p.open("rb") as f:
                while block := f.read(1 << 20):
                    h.update(block)
                    if f.tell() > _MAX_DIGEST_BYTES:  # grew while read
                        return ""
        except OSError:
            return ""
        digest = h.hexdigest()
        if len(_DIGESTS) >= _MAX_DIGESTS:
            _DIGESTS.pop(next(iter(_DIGESTS)))
        _DIGESTS[key] = digest
    return digest


def scenario_key(sc: Scenario) -> str:
    """A hash of everything that decides a run's result: the scenario's every field, the
    contents of the files it names and the project's version."""
    doc: dict[str, Any] = {"version": _project_version(), "scenario": asdict(sc)}
    for k in ("trajectory", "mandrel"):
        digest = file_digest(getattr(sc, k))
        if digest:
            doc[f"{k}_sha256"] = digest
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]
