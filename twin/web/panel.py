"""The web twin's control panel, and the copy of the session's snapshots into the page.

Callbacks only validate input and post commands to the ``Session``; parsing an upload happens in
the callback (pure Python, no physics) so a bad file is refused with a notification before the
simulation thread ever sees it, and the running scenario stays as it was. What the panel shows
comes from ``PanelSnapshot`` and ``SceneSnapshot`` values the session publishes (design.md §14);
the methods, their labels and colours from the registry; the number fields' ranges from the
settings they set. A value outside its range is refused on Apply with a notification, and the
fields go back to the values in use: the page never shows a setting that is not the one running.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray
from viser import uplot

from planner.courses import BUILTIN_TRAJECTORIES
from planner.mandrel_io import MAX_MESH_BYTES, MandrelPlacement, load_mandrel
from planner.mandrels import BUILTIN_MANDRELS, Mandrel
from planner.section_course import course_from_section
from planner.trajectory_io import MAX_FILE_BYTES, accept_trajectory
from twin.control.delay_stability import DelayStability
from twin.control.gains import GAIN_PRESETS, GAIN_RANGE, Gains, gain_names, preset_name
from twin.control.gains_file import MAX_GAINS_BYTES, LoadedGains, gains_from_text
from twin.control.registry import METHODS
from twin.control.stability import StabilityReport, stability_at_home
from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import RangeError, ScenarioError, TwinError
from twin.model.ranges import NumberRange
from twin.model.timing import (
    LATENCY_MS_RANGE,
    PHYSICS_STEP_MS,
    TAU_RANGE_S,
    TIMING_PROFILES,
    TRANSPORT_MS_RANGE,
    DriveResponse,
    TimingProfile,
)
from twin.model.tow import TowSpec, tow_range
from twin.run.course import PlannedCourse
from twin.run.loop_stability import method_stability, stability_warning
from twin.run.scenario import (
    CALIB_AXES,
    DURATION_RANGE,
    MANDREL_UNITS,
    PLY_RANGE,
    Scenario,
    field_range,
)
from twin.web.plain_text import one_line, plain
from twin.web.results_view import results_markdown
from twin.web.scene import FINDING_COLORS, CellScene
from twin.web.session import BUFFER, COMPARE, SPEEDS, Session
from twin.web.snapshot import PanelSnapshot, SceneSnapshot
from twin.web.studies_view import StudiesView
from twin.web.upload_guard import Refusal, UploadGuard

__all__ = ["Panel", "results_markdown", "LABELS"]

Vec = NDArray[np.float64]

Verdicts = tuple[str, list[tuple[str, str, bool]]]
"""The delay check on a timing: the timing in words and, per method, (label, verdict with its
latency margin, unstable)."""
LABELS = {**{k: m.label for k, m in METHODS.items()}, COMPARE: "Compare all methods"}
"""Dropdown label of every method setting."""
MAX_SHOWN = 300
"""Most characters of user-supplied text (names, messages quoting files) shown in the page."""
GAINS_NOTE_CHARS = 700
"""A loaded gains file's notification is cut here (its file name at 80 characters): room for the
four methods' verdicts, the gains filled from a preset and the nine values."""
KEPT_UPLOADS = 3
"""Uploaded mandrels the Mandrel dropdown keeps (the oldest goes first)."""
REFUSAL_CHARS = 700
"""A refusal's notification is cut here: room for every refused field of a folder (the tow's
nine), each with its range and value."""
STATUS_CHARS = 160
"""The status line is cut to this many characters (at most four lines at the panel's width):
room for 'ready', the reason of the last change and most of the course's description."""
EDITED = "edited"
"""Gain preset dropdown entry for gains that match no preset."""
CONFIRM_S = 15.0
"""A second click on Run within this time runs a plan or gains that the first click warned of."""
TOW_FIELDS = {
    "tow_width_mm": ("Tow width [mm]", 0.1),
    "roller_width_mm": ("Roller width [mm]", 0.5),
    "compaction_stroke_mm": ("Compaction stroke [mm]", 0.5),
    "lateral_tol_mm": ("Lateral tolerance +- [mm]", 0.05),
    "fiber_angle_tol_deg": ("Fiber angle tolerance +- [deg]", 0.5),
    "tilt_tol_deg": ("Roller tilt tolerance +- [deg]", 0.5),
    "gap_tol_mm": ("Gap tolerance [mm]", 0.05),
    "overlap_tol_mm": ("Overlap tolerance [mm]", 0.05),
}
"""TowSpec field -> (its field's label on the page, step)."""
COLOUR_BY = {
    "lateral": "lateral_mm",
    "normal (lift-off +, into the part -)": "normal_mm",
    "fiber angle": "fiber_angle_deg",
    "roller tilt": "tilt_deg",
}
"""The tow ribbon's colouring (and the placement plot's quantity) -> the deviation it shows."""
ERROR_FIELDS = {
    "arm_error_mm": "Arm kinematic error",
    "noise_scale": "Sensor noise scale",
    "ply": "Ply courses",
    **{k: v[0].split(" [")[0] for k, v in TOW_FIELDS.items()},
    "latency_ms": "Measurement latency",
    "transport_ms": "Transport delay",
    **{
        f"{k} tau_ms": f"{v} drives' lag tau"
        for k, v in (("arm", "Arm"), ("cranks", "Cranks'"), ("stage", "Stage"))
    },
    "dropout": "Dropout probability",
    "speed_mm_s": "Course speed",
    **{a: f"Base error {a}" for a in CALIB_AXES},
    "duration_s": "Course length",
}
"""Scenario field -> the label of its field on the page (for messages)."""
COURSE_LENGTH_RANGE = NumberRange(0.0, DURATION_RANGE.hi, "s")
"""The page's course length: the scenario's cut (``duration_s``), with 0 for the whole course."""
TIMING_NOTE = (
    "The cell profile: a C-Track-class sensor's latency, an M-20iA on a streaming interface, "
    "drives with a velocity lag and acceleration caps (design.md §5); ideal: none of it. "
    "Delays are multiples of the 10 ms physics step."
)
CELL_VIEW = ((-0.3, -4.0, 2.1), (1.2, -0.85, 0.5))
"""The camera a page starts with (position, look-at point in F_pb) [m]: from the sensor bar's
side, high enough to see over it; mandrel, head, both robots and the bar in view."""

LEGEND = (
    "**Scene.** Reflectors: green = seen by both cameras in the last measurement, red = hidden, "
    "grey = not measured yet. Course (moves with the stage): blue = desired, or the colour of a "
    "feasibility finding (Plan preview); light blue lines = the planned tows' edges. Laid tow "
    "(a ribbon one tow wide on the part, coloured by the deviation chosen in Tow and ply): "
    "green within its tolerance, orange up to twice, red beyond; across a ply, red ticks = gaps "
    "and magenta ticks = overlaps beyond tolerance. Without a mandrel the laid course is a line: "
    "green under 0.2 mm of error, yellow under 1 mm, red above. "
    "Frames: F_pb (world), F_ps (sensor), F_ref (stage), F_se (head tip), the arm's "
    "base as calibrated (thin) and as it truly is (red origin). In Compare, the methods not shown "
    "are translucent heads in their plot colours."
)


def _key(label: str) -> str:
    """The method setting of a dropdown label."""
    return next(k for k, v in LABELS.items() if v == label)


def _range_label(rng: NumberRange) -> str:
    """The range as a field's label shows it, '[0, 0.95]' or '(0, 100]' (the label has the unit)."""
    body = rng.text().split("in ", 1)[1]
    return body[: body.rindex("]") + 1]


def _number(gui: Any, label: str, value: float, rng: NumberRange, step: float) -> Any:
    """A number field showing its documented range; no client-side clamping (refused on Apply),
    and enough decimals that a typed decimal point is never dropped."""
    # A float initial value: viser casts what the page sends to the initial value's type, and
    # an int would silently turn 2.5 into 2.
    h = gui.add_number(f"{label}, {_range_label(rng)}", float(value), step=step, hint=rng.text())
    h.precision = 6
    return h


def _set(handle: Any, value: Any) -> None:
    """Assign a widget's value (viser's setter is typed read-only for some handles)."""
    handle.value = value


def _time_plot(
    gui: Any,
    title: str,
    series: list[tuple[str, str]],
    aspect: float = 1.6,
    y_range: tuple[float, float] | None = None,
    cursor: bool = False,
    y_ticks: tuple[float, ...] | None = None,
) -> viser.GuiUplotHandle:
    """A uPlot of series (label, colour) against simulated time [s] (not clock time); with
    cursor, one more series that repeats the first and marks one sample of it with a dot
    (``_cursor``); y_ticks: the y axis' tick values when uPlot's own would not do. No series may
    hold NaN: uPlot then draws nothing at all."""
    n = len(series) + (1 if cursor else 0)
    empty = tuple(np.zeros(1) for _ in range(n + 1))
    extra = (_cursor(0),) if cursor else ()
    return gui.add_uplot(
        empty,
        (
            uplot.Series(label="t [s]"),
            # No point markers: uPlot draws them on sparse data, so the one sample of an empty
            # plot would show as a measured zero.
            *(
                uplot.Series(label=lb, stroke=c, width=1.5, points={"show": False})
                for lb, c in series
            ),
            *extra,
        ),
        title=title,
        scales=_plot_scales(y_range, empty=True),
        axes=None if y_ticks is None else (uplot.Axis(), uplot.Axis(splits=y_ticks)),
        aspect=aspect,
        padding=(18, 14, 6, 6),
    )


DROPOUT_RANGE = (-0.05, 1.05)
"""The dropout plot's y axis: 0 = measured, 1 = lost."""
EMPTY_PLOT_S = BUFFER * CONTROL_DT
"""The time axis of a plot with nothing in it yet [s]: the span the live plots keep (60 s)."""


PLACEMENT_EMPTY_MM = 100.0
"""The arc-length axis of the placement plot before a course is laid [mm]."""


def _plot_scales(
    y_range: tuple[float, float] | None, empty: bool, x_span: float = EMPTY_PLOT_S
) -> dict[str, uplot.Scale]:
    """A plot's scales: fixed for an empty plot (x over [0, x_span], y over [-1, 1] or the plot's
    own range), not uPlot's 0-100 for its one sample; fitted to the data once there is some."""
    x = (
        uplot.Scale(time=False, auto=False, range=(0.0, x_span))
        if empty
        else uplot.Scale(time=False)
    )
    if y_range is not None:
        return {"x": x, "y": uplot.Scale(auto=False, range=y_range)}
    return {"x": x, "y": uplot.Scale(auto=False, range=(-1.0, 1.0)) if empty else uplot.Scale()}


def _stepped_span(lo: float, hi: float, pad: float = 0.0) -> tuple[float, float]:
    """[lo, hi] (widened by ``pad`` of its width) rounded outward to a fifth of the 1-2-5 width
    just above its own: a growing curve moves its axis in a few steps (a run's 30 s of time
    plots in some twenty), not at every update."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return (-1.0, 1.0)
    if hi - lo < 1e-9:
        return (lo - 1.0, hi + 1.0)
    w = hi - lo
    lo, hi = lo - pad * w, hi + pad * w
    decade = 10.0 ** math.floor(math.log10(hi - lo))
    nice = next(m * decade for m in (1.0, 2.0, 5.0, 10.0) if m * decade >= hi - lo)
    step = nice / 5.0
    return (
        float(f"{math.floor(lo / step) * step:.12g}"),
        float(f"{math.ceil(hi / step) * step:.12g}"),
    )


def _fitted_scales(
    data: tuple[Vec, ...], y_range: tuple[float, float] | None
) -> dict[str, uplot.Scale]:
    """A plot's scales for its data: x over the data's extent and y over its values (or its own
    fixed range), both as fixed ranges in steps (``_stepped_span``).

    Fixed, because the page's own fitting of a plot whose data grows is not to be trusted: viser
    keeps an auto x axis at the share of the data it showed before, and that share drifted at
    every rebuild of the plot, so a page that watched a run ended with its placement plot on the
    course's first millimetres and its time plots twice as wide as their data, while a page
    opened afterwards drew them right."""
    x = data[0]
    x_span = _stepped_span(float(x[0]), float(x[-1])) if len(x) else (0.0, 1.0)
    if y_range is None:
        ys = np.concatenate([np.asarray(y, float) for y in data[1:]])
        ys = ys[np.isfinite(ys)]
        y_range = _stepped_span(float(ys.min()), float(ys.max()), 0.01) if len(ys) else None
    return {
        "x": uplot.Scale(time=False, auto=False, range=x_span),
        "y": uplot.Scale(auto=False, range=y_range or (-1.0, 1.0)),
    }


def _top_speed_mm_s(planned: PlannedCourse) -> float:
    """The course's top speed [mm/s] (a built-in's or a cut's cruise speed): what runs, whatever
    the speed field says (a file's times set its own; a cut keeps the speed it was cut at)."""
    traj = planned.trajectory
    return float(np.max(traj.speed())) * 1e3 if len(traj) > 1 else 0.0


def _margin_words(r: DelayStability) -> str:
    """A latency margin as a reader takes it: the latency up to which the loop stays stable (not
    headroom left over the latency set)."""
    m = r.latency_margin_ms
    if m is None:
        return "stable at any latency up to 1 s"
    if m == 0 and not r.stable:
        return "unstable even without latency"
    return f"{'' if r.stable else 'stable only '}up to {m} ms of latency"


def _kept_words(ld: PlannedCourse | None) -> str:
    """What a newly mounted mandrel does with the course loaded before it."""
    return f"the course {ld.trajectory.name} is kept on it" if ld else "no course yet"


def _loaded_label(name: str) -> str:
    """A dropdown entry for an uploaded or cut file, short: a longer option pushes viser's
    dropdown chevron out (it then looks like a text box)."""
    return f"loaded: {one_line(name, 36)}"


def _placement_series(label: str) -> uplot.Series:
    """The placement plot's deviation series (no point markers, as ``_time_plot``'s)."""
    return uplot.Series(label=label, stroke="#1f77b4", width=1.5, points={"show": False})


def _cursor(k: int) -> uplot.Series:
    """A series drawn only as a dot at sample k (uPlot's point filter), no line."""
    return uplot.Series(
        label="sample", stroke="#000000", width=0, points={"show": True, "size": 10, "filter": (k,)}
    )


def stability_words(r: StabilityReport, speed_mm_s: float | None = None) -> str:
    """The stability check in words a newcomer can read (PBLF's follower law at the arm's home);
    the lag at the course's top speed (20 mm/s, the built-ins' default, before a course is
    planned)."""
    if r.recursion_stable:
        verdict = (
            f"**stable**: its error recursion's spectral radius is {r.spectral_radius:.3f} < 1"
        )
    else:
        verdict = (
            f"**UNSTABLE**: its error recursion's spectral radius is {r.spectral_radius:.3f} >= 1, "
            "the error grows"
        )
    paper = (
        "The paper's sufficient conditions (Eq. 45-51) hold too."
        if r.paper_conditions_hold
        else "The paper's sufficient conditions (Eq. 45-51) are not met here: they are stricter "
        f"than needed (margins {r.mu2_margin:.2f}, {r.mu4_margin:.2f}), so this is no fault."
    )
    v = 20.0 if speed_mm_s is None else speed_mm_s
    return (
        f"PBLF's follower law with these gains is {verdict}. {paper} Without PBLF-FF's "
        f"feedforward the head lags {r.lag_per_speed_s * v:.1f} mm behind at {v:.3g} mm/s"
        + (" (the course's top speed)." if speed_mm_s is not None else ".")
    )


APPLY_LABELS = {
    "errors": "Apply errors (resets the run)",
    "timing": "Apply timing (resets the run)",
    "tow": "Apply tow and ply (resets the run)",
    "speed": "Apply speed (re-plans a built-in course)",
    "length": "Apply course length (resets the run)",
}
"""The Apply buttons' own labels."""
UNAPPLIED = "values typed, not applied yet"
"""Added to an Apply button's label while its folder holds values typed but not applied."""
DEFAULT_SPEED_MM_S = 20.0
"""The course speed field's value while the scenario sets none (the built-ins' own) [mm/s]."""

RESHOW_GAP_S = 0.2
"""Between a field's passing empty value and its own when it is shown again
(``Panel._reshow``) [s]: long enough for the page to draw the empty one."""


def _take_down(note: viser.NotificationHandle | None) -> None:
    """Remove a notification from its page, if there is one to remove."""
    if note is not None:
        with contextlib.suppress(Exception):  # the page may have closed it already
            note.remove()


class FieldsRefusedError(ScenarioError):
    """Several fields refused at once; the message names each (in the page's words)."""

    def __init__(self, message: str) -> None:
        super().__init__("fields", message)


def _one_changed(in_use: tuple[float, ...], typed: list[float]) -> list[tuple[float, ...]]:
    """The tuples in use with one component at a time set to its typed value."""
    return [
        tuple(typed[i] if j == i else v for j, v in enumerate(in_use)) for i in range(len(typed))
    ]


class Panel:
    """All GUI elements of the twin, and the two publish hooks the session calls."""

    def __init__(
        self,
        server: viser.ViserServer,
        cell: Cell,
        scene: CellScene,
        defaults: Scenario,
        studies_root: Path | None = None,
    ) -> None:
        """defaults: the scenario the session starts with (the widgets show its values);
        studies_root: the folder the Studies folder opens results from (default: the working
        folder)."""
        self.server = server
        self.cell = cell
        self.scene = scene
        self.session: Session | None = None
        self._syncing = False  # True while the panel itself sets widget values
        gui = server.gui
        gui.add_markdown(
            "**AFP cell digital twin**: PBLF coordination (Zhang et al. 2023) in a simulated "
            "two-robot cell. The simulation runs on the server; every page shows the same one "
            "and shares this panel: a value typed on one page shows on the others, and Apply on "
            "any page applies what the fields hold."
        )
        with gui.add_folder("Run"):
            self.method = gui.add_dropdown(
                "Method", list(LABELS.values()), initial_value=LABELS["pblf"]
            )
            self.compare_shown = gui.add_dropdown(
                "Shown in Compare",
                [LABELS[m] for m in METHODS],
                initial_value=LABELS["pblf"],
                visible=False,
            )
            self.speed = gui.add_dropdown("Speed", list(SPEEDS), initial_value="real time")
            self.run = gui.add_button("Run", color="green")
            self.pause = gui.add_button("Pause")
            self.step = gui.add_button("Step")
            self.reset = gui.add_button("Reset")
            self.status = gui.add_markdown("status: loading")
            self.scenario_line = gui.add_markdown("")
        with gui.add_folder("Plots"):
            xyz = ("#d62728", "#2ca02c", "#1f77b4")
            self.plot_pos = _time_plot(
                gui,
                "relative position error [mm]",
                [(f"{a} [mm]", c) for a, c in zip("xyz", xyz, strict=True)],
            )
            self.plot_drop = _time_plot(
                gui,
                "measurement lost [1 = lost, 0 = measured]",
                [("platform", "#000000"), ("head", "#9467bd")],
                aspect=4.0,
                y_range=DROPOUT_RANGE,
                y_ticks=(0.0, 1.0),  # too short a plot for uPlot's own ticks to reach 1
            )
            self.plot_ang = _time_plot(
                gui,
                "relative orientation error [deg]",
                [(f"{a} [deg]", c) for a, c in zip(("gamma", "beta", "alpha"), xyz, strict=True)],
            )
            self.plot_leader = _time_plot(
                gui,
                "leader position error [mm]",
                [(f"{a} [mm]", c) for a, c in zip("xyz", xyz, strict=True)],
            )
            self.plot_cmp = _time_plot(
                gui,
                "Compare: |relative position error| [mm]",
                [(m.label, m.color) for m in METHODS.values()],
            )
            self.plot_cmp.visible = False
            self._live_plots: list[tuple[viser.GuiUplotHandle, tuple[float, float] | None]] = [
                (self.plot_pos, None),
                (self.plot_drop, DROPOUT_RANGE),
                (self.plot_ang, None),
                (self.plot_leader, None),
                (self.plot_cmp, None),
            ]
            """The live plots and their fixed y ranges (None: fitted to the data)."""
            self._plot_titles = [
                (plot, plot.title or "")
                for plot in (self.plot_pos, self.plot_drop, self.plot_ang, self.plot_leader)
            ]
            """The single-method plots and their titles (Compare appends the shown method)."""
            self._plots_whose = ""
            self.plot_place = gui.add_uplot(
                tuple(np.zeros(1) for _ in range(4)),
                (
                    uplot.Series(label="arc length [mm]"),
                    _placement_series("lateral [mm]"),
                    *(
                        uplot.Series(
                            label=f"{sign}tolerance",
                            stroke="#2ca02c",
                            width=1,
                            dash=(4.0, 4.0),
                            points={"show": False},
                        )
                        for sign in "+-"
                    ),
                ),
                title="placement: lateral deviation along the course",
                scales=_plot_scales(None, empty=True, x_span=PLACEMENT_EMPTY_MM),
                aspect=1.6,
                padding=(18, 14, 6, 6),
            )
        with gui.add_folder("Results"):
            self.results = gui.add_markdown("Run a course to the end to see the results.")
            self.dl_summary = gui.add_button("Download summary.json", disabled=True)
            self.dl_csv = gui.add_button("Download CSVs (zip)", disabled=True)
        with gui.add_folder("Course and mandrel", expand_by_default=False):
            self.traj = gui.add_dropdown(
                "Trajectory", list(BUILTIN_TRAJECTORIES), initial_value=defaults.trajectory
            )
            self.traj_upload = gui.add_upload_button(
                "Upload trajectory (CSV/JSON)", mime_type="*/*"
            )
            self.mandrel = gui.add_dropdown(
                "Mandrel", list(BUILTIN_MANDRELS), initial_value=defaults.mandrel
            )
            self.mandrel_units = gui.add_dropdown(
                "Mandrel file units", MANDREL_UNITS, initial_value=defaults.mandrel_units
            )
            self.mandrel_upload = gui.add_upload_button(
                "Upload mandrel (STL/OBJ/PLY/GLB)", mime_type="*/*"
            )
            self.speed_mm_s = _number(
                gui,
                "Course speed [mm/s] (built-in and cut courses)",
                defaults.speed_mm_s or 20.0,
                field_range("speed_mm_s"),
                1.0,
            )
            self.apply_speed = gui.add_button(APPLY_LABELS["speed"])
            self.course_length = _number(
                gui,
                "Course length [s] (0: the whole course)",
                defaults.duration_s or 0.0,
                COURSE_LENGTH_RANGE,
                1.0,
            )
            self.apply_length = gui.add_button(APPLY_LABELS["length"])
            self.cut_origin = gui.add_vector3(
                "Section plane point [mm]", (0.0, 0.0, 255.0), step=1.0
            )
            self.cut_normal = gui.add_vector3("Section plane normal [-]", (0.0, 0.0, 1.0), step=0.1)
            self.cut = gui.add_button("Cut a course from the mandrel")
            self.course_label = gui.add_markdown("course: loading")
        with gui.add_folder("Injected errors", expand_by_default=False):
            c = np.asarray(defaults.calib_error_mm_deg, dtype=float)
            self.calib_t = gui.add_vector3(
                "Base error dx, dy, dz [mm], each in [-500, 500]", c[:3], step=0.5
            )
            self.calib_r = gui.add_vector3(
                "Base error rx, ry, rz [deg], each in [-30, 30]", c[3:], step=0.05
            )
            self.arm_err = _number(
                gui,
                "Arm kinematic error [mm]",
                defaults.arm_error_mm,
                field_range("arm_error_mm"),
                0.05,
            )
            self.noise = _number(
                gui, "Sensor noise scale [-]", defaults.noise_scale, field_range("noise_scale"), 0.1
            )
            self.dropout = _number(
                gui, "Dropout probability [-]", defaults.dropout, field_range("dropout"), 0.05
            )
            self.apply = gui.add_button(APPLY_LABELS["errors"])
        with gui.add_folder("Tow and ply", expand_by_default=False):
            self.ply = _number(gui, "Ply courses [-]", defaults.ply, PLY_RANGE, 1)
            self.tow_fields = {
                name: _number(gui, label, getattr(defaults.tow, name), tow_range(name), step)
                for name, (label, step) in TOW_FIELDS.items()
            }
            self.apply_tow = gui.add_button(APPLY_LABELS["tow"])
            self.colour_by = gui.add_dropdown(
                "Colour the tow by", list(COLOUR_BY), initial_value="lateral"
            )
            gui.add_markdown(
                "The laid tow is drawn on the part, one tow wide: green within tolerance, "
                "orange up to twice it, red beyond; a ply's gaps beyond tolerance are marked red "
                "across them, overlaps magenta (design.md §10)."
            )
        with gui.add_folder("Timing", expand_by_default=False):
            tm = defaults.timing
            self.timing_profile = gui.add_dropdown(
                "Profile", [*TIMING_PROFILES, "custom"], initial_value=tm.name
            )
            self.latency = _number(
                gui, "Measurement latency [ms]", tm.latency_ms, LATENCY_MS_RANGE, PHYSICS_STEP_MS
            )
            self.transport = _number(
                gui, "Transport delay [ms]", tm.transport_ms, TRANSPORT_MS_RANGE, PHYSICS_STEP_MS
            )
            tau_ms = NumberRange(0, TAU_RANGE_S.hi * 1e3, "ms")
            self.taus = {
                field: _number(
                    gui, f"{label} drives' lag tau [ms]", getattr(tm, field).tau_s * 1e3, tau_ms, 1
                )
                for field, label in (("arm", "Arm"), ("cranks", "Cranks'"), ("stage", "Stage"))
            }
            self._timing_base: str | None = tm.name if tm.name in TIMING_PROFILES else None
            """The profile the Timing fields were filled from (Apply changes it by the typed
            figures); None: the timing in use."""
            self.timing_note = gui.add_markdown(TIMING_NOTE)
            self.apply_timing = gui.add_button(APPLY_LABELS["timing"])
        with gui.add_folder("Gains", expand_by_default=False):
            g = defaults.gains
            self.gain_preset = gui.add_dropdown(
                "Preset", [*GAIN_PRESETS, EDITED], initial_value=preset_name(g) or EDITED
            )
            self.gain_fields: dict[str, Any] = {}
            for name in gain_names():
                h = gui.add_number(
                    f"{name} [-], {_range_label(GAIN_RANGE)}",
                    getattr(g, name),
                    step=0.01,
                    hint=f"{Gains.help(name)} Per sample, {GAIN_RANGE.text()}.",
                )
                h.precision = 6
                self.gain_fields[name] = h
            self.apply_gains = gui.add_button("Apply gains (resets the run)")
            self.gains_upload = gui.add_upload_button(
                "Load gains (gains.json of a tuning)", mime_type="*/*"
            )
            self.stability = gui.add_markdown("")
        with gui.add_folder("Plan preview", expand_by_default=False):
            self.plot_theta = _time_plot(
                gui, "stage plan theta_d [deg]", [("theta_d [deg]", "#9467bd")], 2.4, cursor=True
            )
            self.plot_zp = _time_plot(
                gui, "leader plan z_p - z_p(0) [mm]", [("z_p [mm]", "#8c564b")], 2.4, cursor=True
            )
            self.plot_beta = _time_plot(
                gui, "leader plan beta_p [deg]", [("beta_p [deg]", "#e377c2")], 2.4, cursor=True
            )
            self.scrub = gui.add_slider(
                "Plan sample (poses the cell)", min=0, max=1, step=1, initial_value=0
            )
            self.play_plan = gui.add_button("Play the plan from this sample (real time)")
            self.stop_plan = gui.add_button("Stop playing")
            self.findings = gui.add_markdown("")
        with gui.add_folder("Studies", expand_by_default=False):
            self.studies = StudiesView(gui, self._notify, self._notify_others, studies_root)
        with gui.add_folder("View", expand_by_default=False):
            self.look_mandrel = gui.add_button("Look at the mandrel (this page)")
            self.look_cell = gui.add_button("Look at the whole cell (this page)")
            self.show_names = gui.add_checkbox("Show part names", True)
            self.show_frames = gui.add_checkbox(
                "Show frames F_ps, F_pb, F_sb (nominal and true), F_ref, F_se", True
            )
            gui.add_markdown(LEGEND)
        self.uploads = UploadGuard(server)
        self._notes: dict[tuple[int, str], viser.NotificationHandle] = {}
        self._planning_notes: set[tuple[int, str]] = set()
        """The notes above that say 'planning...' (closed once the plan is shown)."""
        self._uploaded: dict[str, Mandrel] = {}
        """Mandrels uploaded in this session by their dropdown entry, oldest first."""
        self._notes_lock = threading.Lock()
        self._gains_file: tuple[str, Gains] | None = None
        """The last gains file loaded and its gains (the scenario line names it while they are
        the gains in use)."""
        self._armed_until = 0.0
        self._step_armed_until = 0.0
        self._shown_results: object = None
        self._shown_plan: object = None
        self._shown_ply: object = None
        self._placement_shown: object = None
        self._shown_settings: tuple[Scenario, str, PlannedCourse | None] | None = None
        self._place_title = ""
        self._apply_lock = threading.Lock()
        """Held by an Apply handler until its fields are shown again (``_reshowing``)."""
        self._plot_fit: dict[int, object] = {}
        """Per live plot (by id): the axis ranges last sent to the page."""
        self._had_plots = False
        self._plan_y: tuple[np.ndarray, ...] = ()
        self._cursor_k = -1

    # ------------------------------------------------------------------ wiring
    def bind(self, session: Session) -> None:
        """Connect the callbacks to a session."""
        self.session = session
        s = session

        def poster(cmd: str) -> Callable[[Any], None]:
            return lambda _: s.post(cmd)

        for button, cmd in ((self.pause, "pause"), (self.reset, "reset")):
            button.on_click(poster(cmd))

        @self.step.on_click
        def _(event: Any) -> None:
            # After a finished run, one sample more is a new run that clears the finished one:
            # asked first, as Run asks before an unstable loop.
            now = time.monotonic()
            if s.finished and s.summary is not None and now > self._step_armed_until:
                self._step_armed_until = now + CONFIRM_S
                self._notify(
                    event.client,
                    "Step starts a new run",
                    "the finished run's plots, results and downloads will be cleared; click Step "
                    f"again within {CONFIRM_S:.0f} s to start it",
                    error=True,
                )
                return
            self._step_armed_until = 0.0
            s.post("step")

        @self.run.on_click
        def _(event: Any) -> None:
            warning = self._run_warning(s)
            now = time.monotonic()
            if warning and now > self._armed_until:
                self._armed_until = now + CONFIRM_S
                self._notify(
                    event.client,
                    "Run warning",
                    f"{warning} Click Run again within {CONFIRM_S:.0f} s to run anyway.",
                    error=True,
                )
                return
            self._armed_until = 0.0
            s.post("run")

        @self.method.on_update
        def _(event: Any) -> None:
            if self._syncing:
                return
            key = _key(self.method.value)
            with s.lock:
                s.settings.method = key
            self.compare_shown.visible = key == COMPARE
            self.plot_cmp.visible = key == COMPARE
            s.post("settings", f"method changed to {LABELS[key]}")
            if event.client is not None:
                self._notify_others(
                    event.client, "Method chosen on another page", f"{LABELS[key]} runs next"
                )

        @self.compare_shown.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.compare_shown = _key(self.compare_shown.value)

        @self.speed.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.speed = self.speed.value

        @self.traj.on_update
        def _(event: Any) -> None:
            if self._syncing or self.traj.value not in BUILTIN_TRAJECTORIES:
                return
            mandrel = BUILTIN_TRAJECTORIES[self.traj.value][0]
            with s.lock:
                s.settings.scenario = replace(
                    s.settings.scenario, trajectory=self.traj.value, mandrel=mandrel
                )
            s.post("builtin")
            self._notify(
                event.client,
                "Course chosen",
                f"{self.traj.value} on its mandrel {mandrel}: planning...",
            )

        @self.mandrel.on_update
        def _(event: Any) -> None:
            if self._syncing:
                return
            earlier = self._uploaded.get(str(self.mandrel.value))
            if earlier is not None:  # an upload of this session, mounted again as uploaded
                ld = s.latest.planned
                if ld is not None and ld.mandrel is earlier:
                    return
                s.post("mandrel", earlier)
                kept = _kept_words(ld)
                self._notify(
                    event.client,
                    "Mandrel chosen",
                    f"{earlier.name} (uploaded earlier): {kept}; planning...",
                )
                return
            if self.mandrel.value not in BUILTIN_MANDRELS:
                return
            ld = s.latest.planned
            mounted = ld.mandrel.name if ld is not None and ld.mandrel is not None else None
            with s.lock:
                # An upload leaves the scenario's built-in name as it was: compare what is mounted.
                if s.settings.scenario.mandrel == self.mandrel.value == mounted:
                    return
                s.settings.scenario = replace(s.settings.scenario, mandrel=self.mandrel.value)
                traj = s.settings.scenario.trajectory
            s.post("builtin")
            self._notify(
                event.client,
                "Course chosen",
                f"mandrel {self.mandrel.value} with the built-in course {traj} (an uploaded or "
                "cut course belongs to its own part and is not carried over): planning...",
            )

        def too_big(what: str) -> Callable[[Refusal], None]:
            def refuse(r: Refusal) -> None:
                self._notify(
                    r.client,
                    f"{what} refused",
                    f"{r.name}: {r.size_bytes / 2**20:.1f} MiB is over the "
                    f"{r.max_bytes // 2**20} MiB limit; nothing of it was kept",
                    error=True,
                )

            return refuse

        self.uploads.cap(self.traj_upload, MAX_FILE_BYTES, too_big("Trajectory"))
        self.uploads.cap(self.mandrel_upload, MAX_MESH_BYTES, too_big("Mandrel"))
        self.uploads.cap(self.gains_upload, MAX_GAINS_BYTES, too_big("Gains"))

        @self.gains_upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.gains_upload)
            name = f.name
            try:
                text = f.content.decode("utf-8")
                loaded = gains_from_text(text, name)
            except (UnicodeDecodeError, TwinError) as e:
                why = (
                    f"{name}: not UTF-8 text (byte {e.start})"
                    if isinstance(e, UnicodeDecodeError)
                    else str(e)
                )
                with s.lock:
                    g_in_use = s.settings.scenario.gains
                self._show_gains(g_in_use)  # a gain typed but not applied is not in use either
                self._notify(
                    event.client,
                    "Gains refused",
                    f"{why}; the gains in use stay as they were, and the fields show them",
                    error=True,
                )
                return
            finally:
                del f
            g = loaded.gains
            stopped = s.running  # the new gains stop a run in progress
            with s.lock:
                s.settings.scenario = replace(s.settings.scenario, gains=g)
                in_use = s.settings.method
            self._gains_file = (name, g)
            checked = self._show_settings(s.settings.scenario)
            s.post("settings", "gains loaded")
            self._close_note(event.client, "Run")  # a warning about the gains replaced
            title, body, red = self._gains_loaded_words(name, loaded, in_use, checked, stopped)
            self._notify(event.client, title, body, red, max_len=GAINS_NOTE_CHARS)
            self._tell_others(
                event.client, "Gains", f"{one_line(name, 80)}: the gain fields show its gains"
            )

        @self.traj_upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.traj_upload)
            try:
                traj = accept_trajectory(f.content, f.name)
            except TwinError as e:
                self._notify(event.client, "Trajectory refused", str(e), error=True)
                return
            finally:
                del f  # the upload's bytes go now, whatever happens
            s.post("trajectory", traj)
            self._tell_others(event.client, "Trajectory", f"{traj.name}: planning it")
            self._notify(
                event.client,
                "Trajectory loaded",
                f"{traj.name}: {len(traj)} samples, {traj.duration:.1f} s, on the mandrel now "
                "loaded; planning...",
            )

        @self.mandrel_upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.mandrel_upload)
            try:
                lm = load_mandrel(
                    f.content, f.name, self.cell, MandrelPlacement(units=self.mandrel_units.value)
                )
            except TwinError as e:
                self._notify(event.client, "Mandrel refused", str(e), error=True)
                return
            finally:
                del f
            s.post("mandrel", lm.mandrel)
            self._keep_upload(lm.mandrel)
            self._tell_others(event.client, "Mandrel", f"{lm.mandrel.name}: mounting it")
            ld = s.latest.planned
            kept = _kept_words(ld)
            self._notify(
                event.client,
                "Mandrel loaded",
                f"{lm.mandrel.name}: {len(lm.mandrel.mesh.faces)} triangles; {kept} (cut a new "
                "course from it with the section plane). " + " ".join(lm.warnings),
            )

        @self.cut.on_click
        def _(event: Any) -> None:
            ld = s.latest.planned
            if ld is None or ld.mandrel is None:
                self._notify(event.client, "Course not cut", "load a mandrel first", error=True)
                return
            try:
                with s.lock:
                    v = s.settings.scenario.speed_mm_s
                origin_mm = np.asarray(self.cut_origin.value, dtype=float)
                through = ", ".join(f"{c:g}" for c in np.round(origin_mm, 1))
                traj = course_from_section(
                    ld.mandrel.mesh,
                    origin_mm / 1e3,
                    self.cut_normal.value,
                    speed=(v or 20.0) * 1e-3,
                    # Where the plane went; the course line adds "on <mandrel>".
                    name=f"section cut through ({through}) mm",
                )
            except TwinError as e:
                self._notify(event.client, "Course not cut", str(e), error=True)
                return
            s.post("trajectory", traj)
            self._tell_others(event.client, "Trajectory", f"{traj.name}: planning it")
            self._notify(
                event.client, "Course cut", f"{traj.name}: {traj.duration:.1f} s; planning..."
            )

        @self.apply_tow.on_click
        @self._reshowing(lambda: (self.ply, *self.tow_fields.values()))
        def _(event: Any) -> None:
            try:
                with s.lock:
                    old = s.settings.scenario
                    tow = TowSpec(**{n: float(h.value) for n, h in self.tow_fields.items()})
                    ply = float(self.ply.value)
                    PLY_RANGE.check("ply", ply)
                    new = replace(old, tow=tow, ply=int(ply))
                    s.settings.scenario = new
            except ScenarioError as e:
                typed = {n: float(h.value) for n, h in self.tow_fields.items()}
                in_use = asdict(old.tow)
                # In the folder's order: the ply's courses first.
                probes: list[Callable[[], object]] = [
                    functools.partial(PLY_RANGE.check, "ply", float(self.ply.value))
                ]
                probes += [functools.partial(TowSpec, **{**in_use, n: v}) for n, v in typed.items()]
                self._show_tow(old)
                self._refuse(event.client, "Tow", self._every_refusal(e, probes))
                return
            ld = s.latest.planned
            replan = (new.ply, new.tow.tow_width_mm) != (old.ply, old.tow.tow_width_mm)
            if replan and ld is not None and (new.ply > 1 or old.ply > 1):
                s.post("trajectory", ld.trajectory)  # the ply's courses are planned anew
                what = f"a ply of {new.ply} course(s): planning..."
            else:
                s.post("settings", "tow applied")
                what = "the next run is judged with these figures"
            self._applied(
                event.client,
                "Tow applied",
                f"{tow.tow_width_mm:g} mm tow, lateral +-{tow.lateral_tol_mm:g} mm, normal "
                f"+-{tow.normal_tol_mm:g} mm, fiber +-{tow.fiber_angle_tol_deg:g} deg; {what}",
            )

        @self.colour_by.on_update
        def _(_: Any) -> None:
            self.scene.set_tow_colouring(COLOUR_BY[self.colour_by.value])
            self._placement_shown = None  # the plot follows

        @self.apply_speed.on_click
        @self._reshowing(lambda: (self.speed_mm_s,))
        def _(event: Any) -> None:
            v = float(self.speed_mm_s.value)
            try:
                with s.lock:
                    s.settings.scenario = replace(s.settings.scenario, speed_mm_s=v)
            except ScenarioError as e:
                with s.lock:
                    old = s.settings.scenario.speed_mm_s
                self.speed_mm_s.value = old or DEFAULT_SPEED_MM_S
                self._refuse(
                    event.client,
                    "Course speed",
                    self._field_message(e),
                    "the field shows the speed",
                )
                return
            ld = s.latest.planned
            if ld is not None and ld.trajectory.name in BUILTIN_TRAJECTORIES:
                s.post("builtin")
                self._applied(event.client, "Course speed applied", f"{v:g} mm/s: re-planning...")
            else:
                self._applied(
                    event.client,
                    "Course speed applied",
                    f"{v:g} mm/s for the next built-in course or cut (a file's times set its own)",
                )

        @self.apply_length.on_click
        @self._reshowing(lambda: (self.course_length,))
        def _(event: Any) -> None:
            v = float(self.course_length.value)
            try:
                COURSE_LENGTH_RANGE.check("duration_s", v)
                with s.lock:
                    s.settings.scenario = replace(s.settings.scenario, duration_s=v or None)
            except ScenarioError as e:
                self._show_settings(s.settings.scenario)
                self._refuse(
                    event.client,
                    "Course length",
                    self._field_message(e),
                    "the field shows the length",
                )
                return
            s.post("settings", "course length applied")
            ld = s.latest.planned
            whole = ld.trajectory.duration if ld is not None else None
            if not v:
                what = "the whole course runs"
            elif whole is not None and v >= whole:
                what = f"the course is {whole:.1f} s long: the whole course runs"
            else:
                of = f" of the {whole:.1f} s course" if whole is not None else " of each course"
                what = f"the first {v:g} s{of} run (settle and hold still run)"
            self._applied(event.client, "Course length applied", what)

        @self.apply.on_click
        @self._reshowing(
            lambda: (self.calib_t, self.calib_r, self.arm_err, self.noise, self.dropout)
        )
        def _(event: Any) -> None:
            cal = (*self.calib_t.value, *self.calib_r.value)
            try:
                with s.lock:
                    s.settings.scenario = sc = replace(
                        s.settings.scenario,
                        calib_error_mm_deg=tuple(float(v) for v in cal),
                        arm_error_mm=float(self.arm_err.value),
                        noise_scale=float(self.noise.value),
                        dropout=float(self.dropout.value),
                    )
            except ScenarioError as e:
                old = s.settings.scenario
                one = {
                    "arm_error_mm": float(self.arm_err.value),
                    "noise_scale": float(self.noise.value),
                    "dropout": float(self.dropout.value),
                }
                probes = [
                    functools.partial(replace, old, calib_error_mm_deg=c)
                    for c in _one_changed(old.calib_error_mm_deg, [float(v) for v in cal])
                ] + [functools.partial(replace, old, **{k: v}) for k, v in one.items()]
                self._show_settings(old)
                self._refuse(event.client, "Errors", self._every_refusal(e, probes))
                return
            s.post("settings", "errors applied")
            self._applied(event.client, "Errors applied", self._errors_text(sc))

        @self.timing_profile.on_update
        def _(_: Any) -> None:
            if self._syncing or self.timing_profile.value not in TIMING_PROFILES:
                return
            t = TIMING_PROFILES[self.timing_profile.value]
            self._timing_base = t.name
            self._syncing = True
            try:
                self.latency.value = float(t.latency_ms)
                self.transport.value = float(t.transport_ms)
                for field, h in self.taus.items():
                    h.value = getattr(t, field).tau_s * 1e3
            finally:
                self._syncing = False

        @self.apply_timing.on_click
        @self._reshowing(lambda: (self.latency, self.transport, *self.taus.values()))
        def _(event: Any) -> None:
            try:
                with s.lock:
                    base = self._timing_base_profile(s.settings.scenario.timing)
                    t = self._timing_from_fields(base)
                    s.settings.scenario = replace(s.settings.scenario, timing=t)
            except TwinError as e:
                self._show_settings(s.settings.scenario)
                why = (
                    self._field_message(e)
                    if isinstance(e, ScenarioError) and not isinstance(e, FieldsRefusedError)
                    else str(e)
                )
                self._refuse(event.client, "Timing", why, "the fields show the timing")
                return
            self._syncing = True
            try:
                _set(self.timing_profile, t.name)  # 'custom' once a figure differs
                self._timing_base = t.name if t.name in TIMING_PROFILES else None
            finally:
                self._syncing = False
            self._update_stability()
            s.post("settings", "timing applied")
            self._applied(
                event.client,
                "Timing applied",
                f"{t.name}: latency {t.latency_ms} ms, transport {t.transport_ms} ms, drive lags "
                f"{t.arm.tau_s * 1e3:g} / {t.cranks.tau_s * 1e3:g} / {t.stage.tau_s * 1e3:g} ms",
            )

        @self.gain_preset.on_update
        def _(_: Any) -> None:
            if self._syncing or self.gain_preset.value not in GAIN_PRESETS:
                return
            g = GAIN_PRESETS[self.gain_preset.value]
            self._syncing = True
            try:
                for name, h in self.gain_fields.items():
                    h.value = getattr(g, name)
            finally:
                self._syncing = False
            self._update_stability()

        @self.apply_gains.on_click
        @self._reshowing(lambda: tuple(self.gain_fields.values()))
        def _(event: Any) -> None:
            typed = {name: float(h.value) for name, h in self.gain_fields.items()}
            try:
                g = Gains(**typed)
            except TwinError as e:
                in_use = s.settings.scenario.gains.as_dict()
                probes = [functools.partial(Gains, **{**in_use, n: v}) for n, v in typed.items()]
                self._show_settings(s.settings.scenario)
                why = self._every_refusal(e, probes, plain_words=True)
                self._refuse(event.client, "Gains", why, "the fields show the gains")
                return
            with s.lock:
                s.settings.scenario = replace(s.settings.scenario, gains=g)
            self._update_stability()
            s.post("settings", "gains applied")
            self._applied(
                event.client,
                "Gains applied",
                f"{preset_name(g) or 'edited'}: "
                + ", ".join(f"{k} {v:g}" for k, v in g.as_dict().items()),
            )

        def gains_edited(_: Any) -> None:
            if self._syncing:
                return
            self._update_stability()
            try:
                g = Gains(**{name: float(h.value) for name, h in self.gain_fields.items()})
                name = preset_name(g) or EDITED
            except TwinError:
                name = EDITED
            self._syncing = True
            try:
                _set(self.gain_preset, name)
            finally:
                self._syncing = False

        for h in self.gain_fields.values():
            h.on_update(gains_edited)

        def timing_edited(_: Any) -> None:
            """The Profile shows 'custom' as soon as a typed figure leaves it (as the gain
            preset shows 'edited'), and the profile again when the figures are its own."""
            if self._syncing:
                return
            with s.lock:
                base = self._timing_base_profile(s.settings.scenario.timing)
            typed = (
                float(self.latency.value),
                float(self.transport.value),
                *(float(h.value) * 1e-3 for h in self.taus.values()),
            )
            own = (
                float(base.latency_ms),
                float(base.transport_ms),
                *(getattr(base, f).tau_s for f in self.taus),
            )
            same = all(
                abs(a - b) <= 1e-9 * max(1.0, abs(b)) for a, b in zip(typed, own, strict=True)
            )
            self._syncing = True
            try:
                _set(self.timing_profile, base.name if same else "custom")
            finally:
                self._syncing = False

        for h in (self.latency, self.transport, *self.taus.values()):
            h.on_update(timing_edited)

        def typed(_: Any) -> None:
            if not self._syncing:
                self._mark_unapplied()

        for h in (
            self.calib_t, self.calib_r, self.arm_err, self.noise, self.dropout,
            self.latency, self.transport, *self.taus.values(),
            self.ply, *self.tow_fields.values(), self.speed_mm_s, self.course_length,
        ):  # fmt: skip
            h.on_update(typed)

        @self.scrub.on_update
        def _(_: Any) -> None:
            if not self._syncing:
                s.post("preview", int(self.scrub.value))

        @self.play_plan.on_click
        def _(_: Any) -> None:
            s.post("play_plan", int(self.scrub.value))

        @self.stop_plan.on_click
        def _(_: Any) -> None:
            s.post("stop_plan")

        @self.dl_summary.on_click
        def _(event: Any) -> None:
            data = s.latest.downloads.get("summary.json")
            if data:
                event.client.send_file_download("summary.json", data, save_immediately=True)

        @self.dl_csv.on_click
        def _(event: Any) -> None:
            data = s.latest.downloads.get("runs.zip")
            if data:
                event.client.send_file_download("runs.zip", data, save_immediately=True)

        @self.show_frames.on_update
        def _(_: Any) -> None:
            for h in self.scene.frames.values():
                h.visible = self.show_frames.value

        @self.show_names.on_update
        def _(_: Any) -> None:
            for h in self.scene.part_labels:
                h.visible = self.show_names.value

        def look(event: Any, position: tuple[float, ...], look_at: tuple[float, ...]) -> None:
            if event.client is None:
                return
            cam = event.client.camera
            with event.client.atomic():
                cam.up_direction = (0.0, 0.0, 1.0)
                cam.position = position
                cam.look_at = look_at

        @self.look_mandrel.on_click
        def _(event: Any) -> None:
            # From the sensor bar's side as the whole-cell view, 1.4 m from the mandrel's middle.
            target = np.array([0.0, 0.0, self.cell.leader.home_height_m + 0.25])
            back = np.subtract(CELL_VIEW[0], CELL_VIEW[1])
            eye = target + 1.4 * back / np.linalg.norm(back)
            look(event, tuple(eye.tolist()), tuple(target.tolist()))

        @self.look_cell.on_click
        def _(event: Any) -> None:
            look(event, *CELL_VIEW)

        self._update_stability()

    # ------------------------------------------------------------------ helpers
    def _run_warning(self, s: Session) -> str:
        """Why a Run should be confirmed ('' if it need not): a plan that is not feasible, or
        gains with which PBLF's loop is unstable."""
        out = []
        ld = s.latest.planned
        rep = ld.report if ld is not None else None
        if rep is not None and not rep.feasible and rep.first_failure is not None:
            ff = rep.first_failure
            out.append(
                f"The plan is NOT feasible (first at sample {ff.k}, t = {ff.t:.2f} s, "
                f"{ff.kind.value}: {ff.detail})."
            )
        with s.lock:
            method, sc = s.settings.method, s.settings.scenario
        gains = sc.gains
        if method in ("pblf", "pblf_ff", COMPARE):
            r = stability_at_home(self.cell, gains)
            if not r.recursion_stable:
                out.append(
                    f"With these gains PBLF's loop is UNSTABLE (spectral radius "
                    f"{r.spectral_radius:.2f} >= 1): its error will grow."
                )
        for m in METHODS if method == COMPARE else (method,):
            d = method_stability(m, gains, sc.timing, sc.noise_scale, sc.assumed_latency_ms)
            w = stability_warning(METHODS[m].label, d, sc.timing.latency_ms)
            if w is not None:
                out.append(w)
        return " ".join(out)

    def _timing_from_fields(self, base: TimingProfile) -> TimingProfile:
        """The timing the Timing fields describe, over a profile; refused by name and range."""
        # Each field on its own (its range, then the profile with it alone): every bad field is
        # named, not only the first.
        changes: dict[str, Any] = {}
        failed: list[str] = []

        def take(name: str, check: Callable[[], Any]) -> None:
            try:
                value = check()
                base.with_changes(**{name: value})
            except ScenarioError as e:
                failed.append(self._field_message(e))
            else:
                changes[name] = value

        def delay(name: str, h: Any, rng: NumberRange) -> Callable[[], Any]:
            def value() -> float:
                v = float(h.value)
                rng.check(name, v)
                return int(v) if v.is_integer() else v

            return value

        def lag(field: str, h: Any) -> Callable[[], Any]:
            def value() -> DriveResponse:
                tau = float(h.value)
                NumberRange(0, TAU_RANGE_S.hi * 1e3, "ms").check(f"{field} tau_ms", tau)
                return DriveResponse(tau * 1e-3, getattr(base, field).accel_max)

            return value

        take("latency_ms", delay("latency_ms", self.latency, LATENCY_MS_RANGE))
        take("transport_ms", delay("transport_ms", self.transport, TRANSPORT_MS_RANGE))
        for field, h in self.taus.items():
            take(field, lag(field, h))
        if failed:
            raise FieldsRefusedError("; ".join(failed))
        return base.with_changes(**changes)

    @staticmethod
    def _field_message(e: ScenarioError) -> str:
        """A scenario error in the page's words (the field's label for the setting's name)."""
        label = ERROR_FIELDS.get(e.field)
        if isinstance(e, RangeError) and label is not None:
            return f"{label} must be {e.range_text}, got {e.value_text}"
        if label is not None and str(e).startswith(f"{e.field} "):
            return label + str(e)[len(e.field) :]
        return str(e)

    def _every_refusal(
        self, first: TwinError, probes: Sequence[Callable[[], object]], plain_words: bool = False
    ) -> str:
        """Every refused field, not only the first: each probe builds the thing with one typed
        value and the others as in use; the message of each that fails (``first``'s when none
        fails alone, i.e. only the combination is refused). plain_words: the errors' own text,
        not the field labels'."""

        def say(e: TwinError) -> str:
            if plain_words or not isinstance(e, ScenarioError):
                return str(e)
            return self._field_message(e)

        said = []
        for probe in probes:
            try:
                probe()
            except TwinError as e:
                said.append(say(e))
        return "; ".join(dict.fromkeys(said)) or say(first)

    @staticmethod
    def _errors_text(sc: Scenario) -> str:
        c = sc.calib_error_mm_deg
        return (
            f"base error ({c[0]:g}, {c[1]:g}, {c[2]:g}) mm, ({c[3]:g}, {c[4]:g}, {c[5]:g}) deg; "
            f"arm error {sc.arm_error_mm:g} mm; noise x{sc.noise_scale:g}; dropout {sc.dropout:g}"
        )

    def _show_settings(self, sc: Scenario) -> Verdicts | None:
        """Put the scenario's values back into the error, tow and gain fields; the gains' delay
        check (``_update_stability``)."""
        self._show_tow(sc)
        self._syncing = True
        try:
            c = np.asarray(sc.calib_error_mm_deg, dtype=float)
            _set(self.calib_t, (float(c[0]), float(c[1]), float(c[2])))
            _set(self.calib_r, (float(c[3]), float(c[4]), float(c[5])))
            self.arm_err.value = sc.arm_error_mm
            self.noise.value = sc.noise_scale
            t = sc.timing
            _set(self.timing_profile, t.name)
            self._timing_base = t.name if t.name in TIMING_PROFILES else None
            self.latency.value = float(t.latency_ms)
            self.transport.value = float(t.transport_ms)
            for field, h in self.taus.items():
                h.value = getattr(t, field).tau_s * 1e3
            self.dropout.value = sc.dropout
            self.course_length.value = sc.duration_s or 0.0
        finally:
            self._syncing = False
        return self._show_gains(sc.gains)

    def _show_gains(self, g: Gains) -> Verdicts | None:
        """Put gains g into the gain fields and the preset dropdown (a typed, unapplied gain
        goes); their delay check (``_update_stability``)."""
        self._syncing = True
        try:
            for name, h in self.gain_fields.items():
                h.value = getattr(g, name)
            _set(self.gain_preset, preset_name(g) or EDITED)
        finally:
            self._syncing = False
        return self._update_stability()

    def _refuse(
        self,
        client: viser.ClientHandle | None,
        topic: str,
        why: str,
        shown: str = "the fields show the values",
    ) -> None:
        """The red '<topic> refused' notice of a value not applied: why, and that the fields
        went back (``shown``: what they show) to what is in use."""
        self._notify(
            client,
            f"{topic} refused",
            f"{why}; nothing was applied and {shown} in use again",
            error=True,
            max_len=REFUSAL_CHARS,
        )

    def _notify(
        self,
        client: viser.ClientHandle | None,
        title: str,
        body: str,
        error: bool = False,
        max_len: int = MAX_SHOWN,
    ) -> None:
        """Show a notification on one page (all pages if None). It replaces the page's previous
        notification on the same subject (the title's first word: Trajectory, Mandrel, Course,
        Errors, Gains, Run), so the latest result is always the one in view; green ones close
        after 6 s, red ones after 30 s or when replaced."""
        targets = [client] if client is not None else list(self.server.get_clients().values())
        topic = title.split(" ", 1)[0]
        for c in targets:
            handle = c.add_notification(
                one_line(title, MAX_SHOWN),
                one_line(body, max_len),
                color="red" if error else "green",
                auto_close_seconds=30.0 if error else 6.0,
            )
            with self._notes_lock:
                old = self._notes.pop((c.client_id, topic), None)
                self._notes[(c.client_id, topic)] = handle
                if not error and body.rstrip().endswith("planning..."):
                    self._planning_notes.add((c.client_id, topic))
                else:
                    self._planning_notes.discard((c.client_id, topic))
            _take_down(old)

    def _close_planning_notes(self) -> None:
        """Take down the 'planning...' notifications: the course they announce is planned."""
        with self._notes_lock:
            handles = [self._notes.pop(key, None) for key in self._planning_notes]
            self._planning_notes.clear()
        for h in handles:
            _take_down(h)

    def _notify_others(
        self, client: viser.ClientHandle, title: str, body: str, error: bool = False
    ) -> None:
        """``_notify`` on every page but client's (news of a change that one page made)."""
        for c in self.server.get_clients().values():
            if c.client_id != client.client_id:
                self._notify(c, title, body, error)

    def _folders(self, sc: Scenario) -> list[tuple[Any, str, list[Any], list[float]]]:
        """Per folder with an Apply button: the button, its own label, the fields' typed values
        and the values in use, flat (the gains have their own text, ``_update_stability``)."""
        t = sc.timing
        return [
            (
                self.apply,
                APPLY_LABELS["errors"],
                [
                    *self.calib_t.value,
                    *self.calib_r.value,
                    self.arm_err.value,
                    self.noise.value,
                    self.dropout.value,
                ],
                [*sc.calib_error_mm_deg, sc.arm_error_mm, sc.noise_scale, sc.dropout],
            ),  # fmt: skip
            (
                self.apply_timing,
                APPLY_LABELS["timing"],
                [self.latency.value, self.transport.value, *(h.value for h in self.taus.values())],
                [t.latency_ms, t.transport_ms, *(getattr(t, f).tau_s * 1e3 for f in self.taus)],
            ),
            (
                self.apply_tow,
                APPLY_LABELS["tow"],
                [self.ply.value, *(h.value for h in self.tow_fields.values())],
                [sc.ply, *(getattr(sc.tow, n) for n in self.tow_fields)],
            ),
            (
                self.apply_speed,
                APPLY_LABELS["speed"],
                [self.speed_mm_s.value],
                [sc.speed_mm_s or DEFAULT_SPEED_MM_S],
            ),
            (
                self.apply_length,
                APPLY_LABELS["length"],
                [self.course_length.value],
                [sc.duration_s or 0.0],
            ),
        ]

    def _mark_unapplied(self) -> None:
        """Each Apply button says when its folder holds values typed but not applied (they
        show on every page, and the next run would not use them)."""
        if self.session is None:
            return
        sc = self.session.settings.scenario  # one read of an immutable value: no lock needed
        for button, label, typed, in_use in self._folders(sc):
            same = np.allclose(
                np.asarray(typed, float), np.asarray(in_use, float), rtol=1e-9, atol=1e-9
            )
            want = label if same else f"{label}: {UNAPPLIED}"
            if button.label != want:
                button.label = want

    def _reshowing(
        self, fields: Callable[[], Sequence[Any]]
    ) -> Callable[[Callable[[Any], None]], Callable[[Any], None]]:
        """An Apply handler that shows its folder's fields again when it is done, applied or
        refused (``_reshow``); one Apply at a time, so none reads a field's passing value."""

        def wrap(handler: Callable[[Any], None]) -> Callable[[Any], None]:
            @functools.wraps(handler)
            def reshown(event: Any) -> None:
                with self._apply_lock:
                    try:
                        handler(event)
                    finally:
                        self._reshow(fields())

            return reshown

        return wrap

    def _reshow(self, fields: Sequence[Any]) -> None:
        """Send each field's value to the pages again. A number field emptied, or given letters,
        on a page sends nothing, so the server keeps the last number: Apply used that value
        while the page showed a blank field. Each value goes out anew (viser sends only a
        changed value, so by way of no number first: a number near the value would be shown
        rounded and echoed back as the value), and the blank shows what was used. A field typed
        in meanwhile keeps what was typed."""
        values = [h.value for h in fields]
        with self._synced():
            for h, v in zip(fields, values, strict=True):
                h.value = tuple(math.nan for _ in v) if isinstance(v, tuple) else math.nan
        # Apart from the values that follow: viser merges a field's updates in one message, and
        # the page takes those of one frame together.
        self.server.flush()
        time.sleep(RESHOW_GAP_S)
        with self._synced():
            for h, v in zip(fields, values, strict=True):
                # Not typed in meanwhile: still the passing value, or v echoed by the page.
                now = np.asarray(h.value, float)
                if np.all(np.isnan(now) | np.isclose(now, v, rtol=1e-9, atol=1e-12)):
                    h.value = v
        self._mark_unapplied()

    @contextlib.contextmanager
    def _synced(self) -> Iterator[None]:
        """Fields set by the panel itself: their update callbacks do nothing meanwhile."""
        self._syncing = True
        try:
            yield
        finally:
            self._syncing = False

    def _applied(self, client: viser.ClientHandle | None, title: str, body: str) -> None:
        """``_notify`` client's page of what it applied, and the other pages that it was
        applied there: the panel is shared, so their fields and their next run changed too."""
        self._notify(client, title, body)
        if client is not None:
            self._notify_others(client, f"{title} on another page", body)

    def _tell_others(self, client: viser.ClientHandle | None, what: str, body: str) -> None:
        """Tell the other pages that client's page loaded a file (the panel is shared)."""
        if client is not None:
            self._notify_others(client, f"{what} loaded on another page", body)

    def _gains_loaded_words(
        self,
        name: str,
        loaded: LoadedGains,
        in_use: str,
        checked: Verdicts | None,
        stopped: bool = False,
    ) -> tuple[str, str, bool]:
        """The notification for a loaded gains file (title, plain-text body, whether red): the
        file, whether a run in progress was stopped, the method it was tuned for against the one
        in use, the delay check on the scenario's timing (``checked``, the method in use first),
        the gains its base preset filled in."""
        g = loaded.gains
        tuned = loaded.document.get("method")
        label = LABELS[in_use]
        parts = [f"{one_line(name, 80)}:"]
        if stopped:
            parts.append("the run in progress was stopped (Run starts it again with these gains);")
        one = in_use in METHODS  # else every method runs (Compare)
        if isinstance(tuned, str):
            same = tuned == in_use or not one
            parts.append(
                f"tuned for {LABELS[tuned]}"
                + ("." if same else f", but the method in use is {label} (Run folder).")
            )
        unstable = False
        if checked is not None:
            words, verdicts = checked
            verdicts.sort(key=lambda v: v[0] != label)  # the method in use first
            unstable = verdicts[0][2] if one else any(v[2] for v in verdicts)
            parts.append(
                f"With {words}: " + "; ".join(f"{lab} {v}" for lab, v, _ in verdicts) + "."
            )
        filled = [k for k in gain_names() if k not in loaded.document["gains"]]
        if filled:
            base = loaded.document.get("base", "sim")
            parts.append(f"{', '.join(filled)} from the {base} preset.")
        parts.append("Gains: " + ", ".join(f"{k} {v:.4g}" for k, v in g.as_dict().items()))
        which = label if one else "a method"
        title = f"Gains loaded: {which} UNSTABLE on this timing" if unstable else "Gains loaded"
        return title, " ".join(parts), unstable

    def _timing_verdicts(self, g: Gains) -> Verdicts | None:
        """The delay check of every method with gains g on the scenario's timing: the timing in
        words and, per method, (label, 'stable (up to M ms of latency)' or the like, unstable)."""
        sc = self.session.settings.scenario if self.session is not None else None
        if sc is None:
            return None
        t = sc.timing
        out = []
        for m, info in METHODS.items():
            r = method_stability(m, g, t, sc.noise_scale, sc.assumed_latency_ms)
            verdict = (
                "at the edge of stability" if r.at_edge else ("stable" if r.stable else "UNSTABLE")
            )
            out.append((info.label, f"{verdict} ({_margin_words(r)})", not r.stable))
        words = (
            f"the {t.name} timing ({t.latency_ms} ms latency, {t.transport_ms} ms transport, "
            "drive lags)"
        )
        return words, out

    def _close_note(self, client: viser.ClientHandle | None, topic: str) -> None:
        """Close the page's notification on this subject, if one is open."""
        if client is None:
            return
        with self._notes_lock:
            old = self._notes.pop((client.client_id, topic), None)
        _take_down(old)

    def _update_stability(self) -> Verdicts | None:
        """Show the gains fields' stability checks; the delay check's verdicts (None when the
        fields are not valid gains or there is no scenario yet)."""
        try:
            g = Gains(**{name: float(h.value) for name, h in self.gain_fields.items()})
        except TwinError as e:
            self.stability.content = f"invalid gains: {plain(str(e), MAX_SHOWN)}"
            return None
        planned = self.session.latest.planned if self.session is not None else None
        speed = _top_speed_mm_s(planned) if planned is not None else None
        text = stability_words(stability_at_home(self.cell, g), speed)
        sc = self.session.settings.scenario if self.session is not None else None
        if sc is not None and g != sc.gains:
            text = "**The gains typed, not applied yet** (Apply gains uses them): " + text
        checked = self._timing_verdicts(g)
        if checked is not None:
            words, verdicts = checked
            parts = [f"{label} {v.replace('UNSTABLE', '**UNSTABLE**')}" for label, v, _ in verdicts]
            text += f"\n\nWith {words}: " + "; ".join(parts) + "."
        self.stability.content = text
        return checked

    # ------------------------------------------------------------------ publish hooks (simulation thread)
    def on_scene(self, snap: SceneSnapshot) -> None:
        """Copy a scene snapshot into the 3D scene (called by the simulation thread)."""
        self.scene.update(snap)

    def on_panel(self, snap: PanelSnapshot) -> None:
        """Status, plots, plan and results from a panel snapshot (10 Hz, simulation thread)."""
        a = snap.plots
        n_plotted = 0 if a is None else len(a.t)
        self._name_shown_method(snap.method == COMPARE and a is not None, a.method if a else "")
        self.status.content = (
            f"status: {plain(snap.status, STATUS_CHARS)} | plotted samples: {n_plotted}"
        )
        if a is not None:
            self._had_plots = True
            t, e, el = a.t, a.relative_mm_deg, a.leader_mm_deg
            d = a.dropout.astype(float)
            cols = []
            for m in METHODS:  # zeros for a method not run (the plot shows only in Compare)
                v = a.norm_mm.get(m)
                cols.append(v if v is not None and len(v) == len(t) else np.zeros(len(t)))
            data = (
                (t, e[:, 0], e[:, 1], e[:, 2]),
                (t, d[:, 0], d[:, 1]),
                (t, e[:, 3], e[:, 4], e[:, 5]),
                (t, el[:, 0], el[:, 1], el[:, 2]),
                (t, *cols),
            )
            for (plot, y_range), values in zip(self._live_plots, data, strict=True):
                self._show_data(plot, values, y_range)
        elif self._had_plots:  # a reset, a new course or new settings: no stale curves
            self._had_plots = False
            # Back to the one-sample data the plots start with: uPlot given zero-length data
            # never draws again (its scales stay empty), so every later run showed blank plots.
            for plot, y_range in self._live_plots:
                plot.data = tuple(np.zeros(1) for _ in plot.data)
                plot.scales = _plot_scales(y_range, empty=True)
                self._plot_fit.pop(id(plot), None)
        if snap.planned is not None and self._shown_plan is not snap.planned:
            self._shown_plan = snap.planned
            self._show_plan(snap.planned)
            self._close_planning_notes()
            self._update_stability()  # its lag is at the new course's speed
        ply_key = (id(snap.planned), *(id(p) for p in snap.ply_planned))
        if ply_key != self._shown_ply:
            self._shown_ply = ply_key
            courses = [] if snap.planned is None else [snap.planned, *snap.ply_planned]
            self.scene.set_planned_tows(
                [c.trajectory for c in courses if c.mandrel is not None],
                snap.scenario.tow.tow_width_mm * 1e-3,
            )
        self._show_placement(snap)
        if snap.planned is not None:
            self._show_cursor(snap)
        # The planned course by identity: its trajectories' arrays have no truth value.
        shown = self._shown_settings
        if (
            shown is None
            or (snap.scenario, snap.method) != shown[:2]
            or snap.planned is not shown[2]
        ):
            self._shown_settings = (snap.scenario, snap.method, snap.planned)
            self.scenario_line.content = self._scenario_markdown(snap)
            self._mark_unapplied()  # applied on another page, or restored
        if snap.summary is not None and self._shown_results is not snap.summary:
            self._shown_results = snap.summary
            self.results.content = results_markdown(snap.summary)
            self.dl_summary.disabled = False
            self.dl_csv.disabled = False
        elif snap.summary is None and self._shown_results is not None:
            self._shown_results = None
            self.results.content = "Run a course to the end to see the results."
            self.dl_summary.disabled = True
            self.dl_csv.disabled = True

    def _show_data(
        self, plot: viser.GuiUplotHandle, data: tuple[Vec, ...], y_range: tuple[float, float] | None
    ) -> None:
        """New data for a plot, and new scales when the data have outgrown its axes (a change of
        scales rebuilds the plot on the page, so only then)."""
        plot.data = data
        scales = _fitted_scales(data, y_range)
        key = (scales["x"].get("range"), scales["y"].get("range"))
        if self._plot_fit.get(id(plot)) != key:
            self._plot_fit[id(plot)] = key
            plot.scales = scales

    def _show_placement(self, snap: PanelSnapshot) -> None:
        """The placement plot: the chosen deviation of the shown method along the course being
        laid, with its tolerance band (cleared when nothing is placed)."""
        pp = snap.placement
        if pp is self._placement_shown:
            return
        self._placement_shown = pp
        q = COLOUR_BY[self.colour_by.value]
        label = next(k for k, v in COLOUR_BY.items() if v == q).split(" (")[0]
        unit = q.rsplit("_", 1)[1]
        if pp is None or len(pp.arc_mm) < 2:
            self.plot_place.data = tuple(np.zeros(1) for _ in range(4))
            if self._plot_fit.pop(id(self.plot_place), None) is not None:  # it held a course
                self.plot_place.scales = _plot_scales(None, empty=True, x_span=PLACEMENT_EMPTY_MM)
            return
        v = np.nan_to_num(pp.values[q])
        tol = pp.tolerances.get(q)
        band = np.full(len(v), tol if tol is not None else 0.0)
        course = f" (course {pp.course})" if pp.course > 1 or snap.ply_planned else ""
        whose = f", {LABELS[pp.method]}" if snap.method == COMPARE and pp.method in LABELS else ""
        title = f"placement: {label} [{unit}] along the course{course}{whose}"
        # Only on a change: a new title or series makes the page build the plot anew, and a
        # plot rebuilt at every update lost its x range (it stayed on the first mm of the course).
        if title != self._place_title:
            self._place_title = title
            self.plot_place.title = title
            self.plot_place.series = (
                uplot.Series(label="arc length [mm]"),
                _placement_series(f"{label} [{unit}]"),
                *self.plot_place.series[2:],
            )
        self._show_data(self.plot_place, (pp.arc_mm, v, band, -band), None)

    def _name_shown_method(self, comparing: bool, method: str) -> None:
        """In Compare the single-method plots say whose they are (``Shown in Compare``); the
        titles change only when that does (a new title makes the page build the plot anew)."""
        whose = f", {LABELS[method]}" if comparing and method in LABELS else ""
        if whose == self._plots_whose:
            return
        self._plots_whose = whose
        for plot, title in self._plot_titles:
            plot.title = title + whose

    def _show_tow(self, sc: Scenario) -> None:
        """Put the scenario's tow and ply back into their fields."""
        self._syncing = True
        try:
            self.ply.value = float(sc.ply)
            for name, h in self.tow_fields.items():
                h.value = float(getattr(sc.tow, name))
        finally:
            self._syncing = False

    def _scenario_markdown(self, snap: PanelSnapshot) -> str:
        """The line under Run: what the next run will be, folder by folder."""
        sc = snap.scenario
        c = sc.calib_error_mm_deg
        if any(c):
            err = (
                f"serial base off by ({c[0]:g}, {c[1]:g}, {c[2]:g}) mm and "
                f"({c[3]:g}, {c[4]:g}, {c[5]:g}) deg"
            )
        else:
            err = "no base calibration error"
        errors = [err]
        if sc.arm_error_mm:
            errors.append(f"arm error {sc.arm_error_mm:g} mm")
        if sc.dropout:
            errors.append(f"dropout {sc.dropout:g}")
        if sc.noise_scale != 1.0:
            errors.append(f"noise x{sc.noise_scale:g}")
        t = sc.timing
        timing = (
            f"timing {t.name} ({t.latency_ms} ms latency, {t.transport_ms} ms transport)"
            if t.name != "ideal"
            else "ideal timing"
        )
        loaded = self._gains_file
        gains = preset_name(sc.gains) or (
            f"from {plain(loaded[0], 60)}"
            if loaded is not None and loaded[1] == sc.gains
            else "edited"
        )
        ld = snap.planned
        # Each name cut on its own: a long course name must not push out the mandrel's.
        course = (
            f"{plain(ld.trajectory.name, 60)} on "
            f"{plain(ld.mandrel.name if ld.mandrel else 'no mandrel', 40)} "
            f"(up to {_top_speed_mm_s(ld):.3g} mm/s)"
            if ld
            else "loading"
        )
        if sc.ply > 1:
            course += f", a ply of {sc.ply} courses"
        if sc.duration_s is not None:
            course += f", {'each ' if sc.ply > 1 else ''}cut after {sc.duration_s:g} s"
        preset = f"{sc.preset}: " if sc.preset else ""
        return (
            f"Scenario: {preset}{', '.join(errors)}; {timing}; gains {gains}; "
            f"{LABELS[snap.method]}; course {course}; tow {sc.tow.tow_width_mm:g} mm. To change "
            "it, use the folders Injected errors, Timing, Gains, Course and mandrel, and Tow and "
            "ply."
        )

    def _show_cursor(self, snap: PanelSnapshot) -> None:
        ld = snap.planned
        assert ld is not None
        n = len(ld.plan.t)
        k = min(max(snap.preview_k, 0), n - 1)
        if self._cursor_k == k:
            return
        self._cursor_k = k
        for plot, y in zip(
            (self.plot_theta, self.plot_zp, self.plot_beta), self._plan_y, strict=True
        ):
            plot.series = (*plot.series[:2], _cursor(k))
            plot.data = (ld.plan.t, y, y)
        if snap.playing_plan and int(self.scrub.value) != k:  # the slider follows the player
            self._syncing = True
            try:
                _set(self.scrub, k)
            finally:
                self._syncing = False

    def _show_plan(self, ld: PlannedCourse) -> None:
        plan = ld.plan
        self._plan_y = (
            np.degrees(plan.theta_d),
            (plan.p_dp[:, 2] - plan.p_dp[0, 2]) * 1e3,
            np.degrees(plan.p_dp[:, 4]),
        )
        self._cursor_k = -1
        for plot, y in zip(
            (self.plot_theta, self.plot_zp, self.plot_beta), self._plan_y, strict=True
        ):
            # A plan has data from now on; a nearly flat one gets a unit-wide y axis (uPlot's own
            # would label a span of 1e-6 with ticks that all read 0).
            lo, hi = float(np.min(y)), float(np.max(y))
            flat = hi - lo < 1.0
            mid = 0.5 * (lo + hi)
            plot.scales = _plot_scales((mid - 0.5, mid + 0.5) if flat else None, empty=False)
        self._syncing = True
        try:
            n = len(plan.t)
            if int(self.scrub.value) > n - 1:
                _set(self.scrub, 0)
            self.scrub.max = max(1, n - 1)
            self._sync_course_dropdowns(ld)
        finally:
            self._syncing = False
        self.course_label.content = (
            f"course: {plain(ld.description, MAX_SHOWN)} ({ld.trajectory.duration:.1f} s)"
        )
        rep = ld.report
        kind_at: list[Any] = [None] * len(plan.t)
        if rep is None or not rep.findings:
            self.findings.content = "Feasibility: **all samples pass** (leader workspace, arm reach and limits, singularity, clearance, reflectors in view)."
        else:
            kinds: dict[Any, list[int]] = {}
            for f in rep.findings:
                kinds.setdefault(f.kind, []).append(f.k)
                if kind_at[f.k] is None or f.kind.is_error:  # an error outranks a warning
                    kind_at[f.k] = f.kind
            legend = ", ".join(
                f"{k.value.replace('_', ' ')} {c[0]}" for k, c in FINDING_COLORS.items()
            )
            lines = [
                f"Feasibility: **{'feasible' if rep.feasible else 'NOT feasible'}** (path colours: {legend})"
            ]
            for kind, ks in kinds.items():
                lines.append(
                    f"- {plain(kind.value)}: {len(ks)} samples, first at {ks[0]} "
                    f"(t = {plan.t[ks[0]]:.2f} s)"
                )
            ff = rep.first_failure
            if ff is not None:
                lines.append(f"- first failure: {plain(ff.detail, MAX_SHOWN)}")
            self.findings.content = "\n".join(lines)
        self.scene.set_desired_path(ld.trajectory.positions, kind_at)
        if ld.mandrel is not None:
            self.scene.set_mandrel(ld.mandrel.mesh)

    def _timing_base_profile(self, in_use: TimingProfile) -> TimingProfile:
        """The profile the Timing fields came from (what Apply changes by the typed figures),
        or the timing in use when they came from none."""
        return TIMING_PROFILES.get(self._timing_base or "", in_use)

    def _keep_upload(self, mandrel: Mandrel) -> None:
        """Keep an uploaded mandrel for the Mandrel dropdown (the last few), so that choosing
        another one does not lose it."""
        kept = dict(self._uploaded)  # a new dict: the simulation thread reads the old one
        kept.pop(_loaded_label(mandrel.name), None)
        kept[_loaded_label(mandrel.name)] = mandrel
        while len(kept) > KEPT_UPLOADS:
            kept.pop(next(iter(kept)))
        self._uploaded = kept

    def _sync_course_dropdowns(self, ld: PlannedCourse) -> None:
        """Make the Trajectory and Mandrel dropdowns name what is loaded (uploads and cuts too);
        the Mandrel dropdown also lists the mandrels uploaded earlier."""
        for dropdown, builtins, name, kept in (
            (self.traj, list(BUILTIN_TRAJECTORIES), ld.trajectory.name, []),
            (
                self.mandrel,
                list(BUILTIN_MANDRELS),
                ld.mandrel.name if ld.mandrel else "none",
                list(self._uploaded),
            ),
        ):
            shown = name if name in builtins else _loaded_label(name)
            extra = [*kept, shown] if name not in builtins and shown not in kept else kept
            dropdown.options = [*builtins, *extra]
            _set(dropdown, shown)
