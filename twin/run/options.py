"""The scenario's options, each described once: the table every face reads (design.md §12).

From this table come the command line's options and their checks (``twin.run.cli``), the keys of
scenario, study and tuning files (parsed to values directly), the page's fields (``twin.web``),
the plots' and CSVs' labels, scenario.toml and summary.json's scenario block. Adding an option is
its entry here plus the code that uses what it sets. ``scenario_from_values`` applies values in the
table's order (the preset first, a timing profile before its single figures), so the order a user
wrote them in never matters. Each ``Option`` is described in ``twin.run.option``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import replace
from typing import Any

from planner.courses import BUILTIN_TRAJECTORIES
from planner.mandrels import BUILTIN_MANDRELS
from twin.control.gains import GAIN_PRESETS, preset_name
from twin.control.registry import METHODS
from twin.model.control_interval import JOINT_MOTIONS
from twin.model.errors import RangeError, ScenarioError
from twin.model.injection import ARM_ERROR_MM, CALIB_SHIFT_MM, CALIB_TURN_DEG
from twin.model.ranges import NumberRange
from twin.model.timing import (
    LATENCY_MS_RANGE,
    PHYSICS_STEP_MS,
    TAU_RANGE_S,
    TIMING_PROFILES,
    TRANSPORT_MS_RANGE,
)
from twin.model.tow import tow_range
from twin.run.loop import HOLD_RANGE, SETTLE_RANGE
from twin.run.option import GROUPS, Option
from twin.run.option_values import (
    DRIVES,
    gains_value,
    get_tau,
    plain_field,
    put_accel_scale,
    put_latency_samples,
    put_tau,
    put_trajectory,
    timing_table,
    timing_value,
    tow_field,
    whole_ms,
    with_timing,
)
from twin.run.scenario import (
    CALIB_AXES,
    DEFAULT_SPEED_MM_S,
    DURATION_RANGE,
    MANDREL_UNITS,
    PLY_RANGE,
    PRESETS,
    SEED_RANGE,
    SPEED_RANGE,
    Scenario,
)
from twin.sensing.sensor import DROPOUT_RANGE, NOISE_SCALE_RANGE

__all__ = [
    "Option",
    "GROUPS",
    "options",
    "option",
    "option_for_field",
    "extra_option",
    "scenario_from_values",
    "scenario_values",
    "spelled",
]

_TOW_LABELS = {
    "tow_width_mm": (
        "tow_width",
        "Tow width",
        0.1,
        "width of the tow; a ply's courses lie this far apart",
    ),
    "roller_width_mm": ("roller_width", "Roller width", 0.5, "width of the compaction roller"),
    "compaction_stroke_mm": (
        "compaction_stroke",
        "Compaction stroke",
        0.5,
        "travel of the roller's actuator: normal deviations within half of it are absorbed",
    ),
    "lateral_tol_mm": (
        "lateral_tol",
        "Lateral tolerance +-",
        0.05,
        "allowed lateral deviation of the tow's centre line, each way",
    ),
    "fiber_angle_tol_deg": (
        "fiber_angle_tol",
        "Fiber angle tolerance +-",
        0.5,
        "allowed deviation of the fibre direction about the surface normal, each way",
    ),
    "tilt_tol_deg": (
        "tilt_tol",
        "Roller tilt tolerance +-",
        0.5,
        "allowed roller tilt about the course direction, each way",
    ),
    "gap_tol_mm": (
        "gap_tol",
        "Gap tolerance",
        0.05,
        "largest allowed gap between neighbouring tows of a ply",
    ),
    "overlap_tol_mm": (
        "overlap_tol",
        "Overlap tolerance",
        0.05,
        "largest allowed overlap of neighbouring tows of a ply",
    ),
}
"""TowSpec field -> (option name, label, page step, help)."""


def _table() -> list[Option]:
    """The options in the order they are applied."""
    tau_ms = NumberRange(0.0, TAU_RANGE_S.hi * 1e3, "ms")
    out = [
        Option(
            "preset",
            "Preset",
            "start from a preset of the paper (explicit options override it)",
            "run",
            "choice",
            lambda sc: sc.preset,
            lambda sc, v, _: sc,  # the base of the others: see scenario_from_values
            choices=lambda: sorted(PRESETS),
            field="preset",
        ),
        Option(
            "trajectory",
            "Trajectory",
            "a built-in course or a course file (CSV or JSON); a built-in course brings its own "
            "mandrel unless one is given",
            "course",
            "name",
            lambda sc: sc.trajectory,
            put_trajectory,
            choices=lambda: tuple(BUILTIN_TRAJECTORIES),
            metavar="NAME|PATH.csv|PATH.json",
            field="trajectory",
        ),
        Option(
            "mandrel",
            "Mandrel",
            "a built-in mandrel, none, or a mesh file (STL, OBJ, PLY or GLB)",
            "course",
            "name",
            *plain_field("mandrel"),
            choices=lambda: (*BUILTIN_MANDRELS, "none"),
            metavar="NAME|none|PATH.stl",
            field="mandrel",
        ),
        Option(
            "mandrel_units",
            "Mandrel file units",
            "length unit of a mandrel file",
            "course",
            "choice",
            *plain_field("mandrel_units"),
            choices=lambda: MANDREL_UNITS,
            field="mandrel_units",
        ),
        Option(
            "speed",
            "Course speed",
            "speed of a built-in or section course (default: the course's own, 20 mm/s)",
            "course",
            "number",
            *plain_field("speed_mm_s"),
            unit="mm/s",
            range=SPEED_RANGE,
            step=1.0,
            page=True,
            field="speed_mm_s",
            page_unset=DEFAULT_SPEED_MM_S,
        ),
        Option(
            "duration",
            "Course length",
            "cut the course after this long (settle and hold still run; default: all of it)",
            "course",
            "number",
            *plain_field("duration_s"),
            unit="s",
            range=DURATION_RANGE,
            step=1.0,
            page=True,
            field="duration_s",
            zero_means="the whole course",
        ),
        Option(
            "methods",
            "Methods",
            "the methods to run, in order (default: all of them)",
            "run",
            "names",
            *plain_field("methods"),
            choices=lambda: tuple(METHODS),
            metavar="NAME,NAME",
            field="methods",
        ),
        Option(
            "calib_error",
            "Base error",
            "the serial base's calibration error dx, dy, dz [mm] and rx, ry, rz [deg] (three "
            "numbers: translation only)",
            "errors",
            "numbers",
            *plain_field("calib_error_mm_deg"),
            parts=tuple(
                (a, CALIB_SHIFT_MM if i < 3 else CALIB_TURN_DEG) for i, a in enumerate(CALIB_AXES)
            ),
            unit="mm, deg",
            metavar="DX,DY,DZ[,RX,RY,RZ]",
            part_steps=(0.5, 0.5, 0.5, 0.05, 0.05, 0.05),
            page=True,
            report=lambda sc: dict(
                zip(_CALIB_KEYS, map(float, sc.calib_error_mm_deg), strict=True)
            ),
            field="calib_error_mm_deg",
        ),
        Option(
            "arm_error",
            "Arm kinematic error",
            "scale of the serial arm's kinematic error (0: none)",
            "errors",
            "number",
            *plain_field("arm_error_mm"),
            unit="mm",
            range=ARM_ERROR_MM,
            step=0.05,
            page=True,
            field="arm_error_mm",
        ),
        Option(
            "noise_scale",
            "Sensor noise scale",
            "multiplies the photogrammetry pixel noise",
            "errors",
            "number",
            *plain_field("noise_scale"),
            unit="-",
            range=NOISE_SCALE_RANGE,
            step=0.1,
            page=True,
            field="noise_scale",
        ),
        Option(
            "dropout",
            "Dropout probability",
            "probability of losing an object's measurement per sample",
            "errors",
            "number",
            *plain_field("dropout"),
            unit="-",
            range=DROPOUT_RANGE,
            step=0.05,
            page=True,
            field="dropout",
        ),
        Option(
            "ply",
            "Ply courses",
            "lay this many courses side by side, each one tow width across from the last",
            "tow",
            "integer",
            *plain_field("ply"),
            metavar="N",
            range=PLY_RANGE,
            page=True,
            field="ply",
        ),
        *(
            Option(
                name,
                label,
                help_,
                "tow",
                "number",
                *tow_field(f),
                unit=f.rsplit("_", 1)[1],
                range=tow_range(f),
                step=step,
                page=True,
                field=f"tow.{f}",
            )
            for f, (name, label, step, help_) in _TOW_LABELS.items()
        ),
        Option(
            "seed",
            "Seed",
            "seed of every random draw",
            "run",
            "integer",
            *plain_field("seed"),
            range=SEED_RANGE,
            field="seed",
        ),
        Option(
            "gains",
            "Gains",
            f"a gain preset ({' | '.join(sorted(GAIN_PRESETS))}; default sim) or a gains file, "
            "e.g. the gains.json of a tuning",
            "run",
            "name",
            lambda sc: preset_name(sc.gains) or sc.gains.as_dict(),
            lambda sc, v, _: replace(sc, gains=gains_value(v)),
            choices=lambda: tuple(GAIN_PRESETS),
            metavar="PRESET|PATH.json",
            report=lambda sc: {"preset": preset_name(sc.gains), "values": sc.gains.as_dict()},
            field="gains",
        ),
        Option(
            "joint_motion",
            "Joint motion",
            "how the plant's physics steps move the joints: kinematic (by their velocities) or "
            "pybullet (its velocity motors and solver, within 1e-5 rad of it)",
            "run",
            "choice",
            *plain_field("joint_motion"),
            choices=lambda: JOINT_MOTIONS,
            field="joint_motion",
        ),
        Option(
            "settle",
            "Settle phase",
            "time the cell holds its start pose before the course",
            "run",
            "number",
            *plain_field("settle_s"),
            unit="s",
            range=SETTLE_RANGE,
            field="settle_s",
        ),
        Option(
            "hold",
            "Hold phase",
            "time the cell holds the course's end; its last second gives the steady error",
            "run",
            "number",
            *plain_field("hold_s"),
            unit="s",
            range=HOLD_RANGE,
            field="hold_s",
        ),
        Option(
            "timing",
            "Timing profile",
            "the cell's timing: cell (a real cell's latency, transport and drives) or ideal "
            "(none of it); the options below change single figures of it",
            "timing",
            "choice",
            lambda sc: (
                sc.timing.name if sc.timing.name in TIMING_PROFILES else timing_table(sc.timing)
            ),
            lambda sc, v, _: replace(sc, timing=timing_value(v)),
            choices=lambda: tuple(TIMING_PROFILES),
            report=lambda sc: sc.timing.as_dict(),
            field="timing",
        ),
        Option(
            "latency",
            "Measurement latency",
            "photogrammetry latency in samples of 30 ms (latency N is latency_ms 30N)",
            "timing",
            "integer",
            lambda sc: sc.timing.latency_ms // 30,
            put_latency_samples,
            unit="samples",
            range=NumberRange(0, int(LATENCY_MS_RANGE.hi // 30), "samples", integer=True),
            saved=False,
            field="",
        ),
        Option(
            "latency_ms",
            "Measurement latency",
            "photogrammetry latency, exposure to controller",
            "timing",
            "number",
            lambda sc: sc.timing.latency_ms,
            lambda sc, v, _: with_timing(sc, latency_ms=whole_ms(v)),
            unit="ms",
            range=LATENCY_MS_RANGE,
            multiple_of=PHYSICS_STEP_MS,
            multiple_is="physics step",
            page=True,
            saved=False,
            field="timing.latency_ms",
        ),
        Option(
            "transport_ms",
            "Transport delay",
            "controller-to-drives delay",
            "timing",
            "number",
            lambda sc: sc.timing.transport_ms,
            lambda sc, v, _: with_timing(sc, transport_ms=whole_ms(v)),
            unit="ms",
            range=TRANSPORT_MS_RANGE,
            multiple_of=PHYSICS_STEP_MS,
            multiple_is="physics step",
            page=True,
            saved=False,
            field="timing.transport_ms",
        ),
        *(
            Option(
                f"{who}_tau_ms",
                f"{label} drives' lag tau",
                f"time constant of the {who} drives' velocity lag (0: none)",
                "timing",
                "number",
                get_tau(f),
                put_tau(f),
                unit="ms",
                range=tau_ms,
                step=1.0,
                page=True,
                saved=False,
                field=f"timing.{f}",
            )
            for (who, f), label in zip(DRIVES, ("Arm", "Cranks'", "Stage"), strict=True)
        ),
        Option(
            "accel_scale",
            "Acceleration scale",
            "multiplies every drive's acceleration cap of the timing profile",
            "timing",
            "number",
            lambda sc: 1.0,
            put_accel_scale,
            unit="-",
            range=NumberRange(0.0, 100.0, lo_open=True),
            saved=False,
            field="",
        ),
        Option(
            "controller_latency_ms",
            "Controllers' latency",
            "the latency the controllers are configured for (default: the true one)",
            "timing",
            "number",
            lambda sc: sc.controller_latency_ms,
            lambda sc, v, _: replace(sc, controller_latency_ms=whole_ms(v)),
            unit="ms",
            range=LATENCY_MS_RANGE,
            multiple_of=PHYSICS_STEP_MS,
            multiple_is="physics step",
            field="controller_latency_ms",
        ),
    ]
    return out


_CALIB_KEYS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
"""summary.json's keys of the serial-base error (the scenario's dx, dy, dz, rx, ry, rz)."""

_OPTIONS: dict[str, Option] = {o.name: o for o in _table()}


def options() -> tuple[Option, ...]:
    """Every option, in the order they are applied."""
    return tuple(_OPTIONS.values())


def option(name: str) -> Option:
    """The option of a name (``KeyError`` when there is none)."""
    return _OPTIONS[name]


def option_for_field(field_name: str) -> Option | None:
    """The option that sets a Scenario field (or a part's field: ``tow_width_mm``,
    ``latency_ms``), for saying a scenario's error as the option's; None when none does."""
    for o in _OPTIONS.values():
        if o.field and (o.field == field_name or o.field.rsplit(".", 1)[-1] == field_name):
            return o
        if any(p == field_name for p, _ in o.parts):
            return o
    return _OPTIONS.get(field_name)


@contextlib.contextmanager
def extra_option(opt: Option, before: str | None = None) -> Iterator[Option]:
    """The table with one more option while the block runs (a plug-in's, a test's), applied
    before the option ``before`` (default: after every other)."""
    global _OPTIONS
    if opt.name in _OPTIONS:
        raise ValueError(f"an option {opt.name} exists already")
    saved = _OPTIONS
    items = list(saved.items())
    at = next((i for i, (k, _) in enumerate(items) if k == before), len(items))
    _OPTIONS = dict(items[:at] + [(opt.name, opt)] + items[at:])
    try:
        yield opt
    finally:
        _OPTIONS = saved


# ---------------------------------------------------------------------------- scenarios
def scenario_from_values(values: Mapping[str, Any], base: Scenario | None = None) -> Scenario:
    """The scenario that option values describe, applied in the table's order over ``base``
    (default: the named ``preset``'s scenario, or the default one). Values may be raw (text,
    TOML values); each is parsed by its option. ``ScenarioError`` for an unknown name or a bad
    value (field: the option's name) or a scenario that cannot be (field: the option's name
    where one sets the field at fault)."""
    unknown = [k for k in values if k not in _OPTIONS]
    if unknown:
        raise ScenarioError(unknown[0], f"{unknown[0]} is not an option")
    parsed = {k: _OPTIONS[k].parse(v) for k, v in values.items()}
    if base is None:
        preset = parsed.get("preset")
        base = Scenario.from_preset(preset) if preset else Scenario()
    sc = base
    pending_tow: dict[str, Any] = {}
    try:
        for opt in _OPTIONS.values():
            if opt.name not in parsed or opt.name == "preset":
                continue
            if opt.field.startswith("tow."):
                pending_tow[opt.field[4:]] = parsed[opt.name]
                continue
            sc = opt.put(sc, parsed[opt.name], parsed)
        if pending_tow:  # together: one tow's width and its roller's are checked as a pair
            sc = replace(sc, tow=replace(sc.tow, **pending_tow))
    except RangeError as e:
        o = option_for_field(e.field)
        if o is None or o.name == e.field:
            raise
        raise RangeError(o.name, e.range_text, e.value_text) from None
    except ScenarioError as e:
        o = option_for_field(e.field)
        if o is None or o.name == e.field:
            raise
        raise ScenarioError(o.name, _renamed(str(e), e.field, o.name)) from None
    return sc


def _renamed(text: str, old: str, new: str) -> str:
    """A message that starts with a field's name, starting with an option's instead."""
    for prefix in (f"{old} ", f"{old}: "):
        if text.startswith(prefix):
            return new + text[len(old) :]
    return f"{new}: {text}"


def scenario_values(sc: Scenario, *, reported: bool = False) -> dict[str, Any]:
    """Every saved option's value in ``sc``, in the table's order: what scenario.toml writes
    (``reported``: what summary.json's scenario block writes). Unset values (None) are left out
    of scenario.toml and written as null in summary.json."""
    out: dict[str, Any] = {}
    for opt in _OPTIONS.values():
        if not opt.saved:
            continue
        fn = opt.report if (reported and opt.report is not None) else opt.get
        v = fn(sc)
        if v is None and not reported:
            continue
        out[opt.name] = list(v) if isinstance(v, tuple) else v
    return out


def spelled(e: ScenarioError, spell: Callable[[Option], str]) -> str:
    """A scenario error in a face's words: the option's name at its start replaced by
    ``spell(option)`` (a command line's ``--arm-error``, a page's field label)."""
    o = _OPTIONS.get(e.field)
    if o is None:
        o = option_for_field(e.field)
    if o is None:
        return str(e)
    name = spell(o)
    if isinstance(e, RangeError):
        part = e.field if any(e.field == p for p, _ in o.parts) else ""
        return f"{name}{' ' + part if part else ''} must be {e.range_text}, got {e.value_text}"
    text = str(e)
    for old in (o.name, e.field):
        for prefix in (f"{old} ", f"{old}: "):
            if text.startswith(prefix):
                return name + text[len(old) :]
    return text if text.startswith(name) else f"{name}: {text}"
