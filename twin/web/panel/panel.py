"""The web twin's control panel: its folders, and the copy of the session's snapshots into them.

Callbacks only validate input and post commands to the ``Session``; what the panel shows comes
from the ``PanelSnapshot`` and ``SceneSnapshot`` values the session publishes (design.md §14).
Each folder is a class of its own module; the fields of scenario options come from the option
table (``twin.run.options``) through one ``ApplyFolder``, which refuses a value outside its range
on Apply with a notification and shows the values in use again: the page never shows a setting
that is not the one running. With ``app.py serve --shadow`` the Shadow folder follows a cell's
stream (``bind_shadow``, ``on_shadow``); without it, it is one collapsed line on how to start it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import viser

from twin.control.gains import preset_name
from twin.model.cell import Cell
from twin.run.scenario import Scenario
from twin.web.panel.context import PanelContext
from twin.web.panel.course_folder import CourseFolder
from twin.web.panel.gains_folder import GainsFolder
from twin.web.panel.log_folder import LogFolder
from twin.web.panel.option_folders import ErrorsFolder, TimingFolder, TowFolder
from twin.web.panel.plan_folder import PlanFolder
from twin.web.panel.plots import PlotsFolder
from twin.web.panel.run_folder import RunFolder, same_settings
from twin.web.panel.scenario_files import ScenarioFiles
from twin.web.panel.shadow_folder import SHADOW_OFF, ShadowFolder
from twin.web.panel.view_folder import ViewFolder
from twin.web.panel.words import preset_words, top_speed_mm_s
from twin.web.plain_text import plain
from twin.web.results_view import results_markdown
from twin.web.run_logs import LOGS_ZIP
from twin.web.scene import CellScene
from twin.web.session import COMPARE, Session
from twin.web.snapshot import PanelSnapshot, SceneSnapshot
from twin.web.studies_view import StudiesView
from twin.web.upload_guard import UploadGuard

if TYPE_CHECKING:
    from twin.web.host import Host

if TYPE_CHECKING:
    from twin.shadow.runner import ShadowSession
    from twin.shadow.tracker import ShadowSnapshot

__all__ = ["Panel", "STATUS_CHARS", "NO_RESULTS"]

STATUS_CHARS = 160
"""The status line is cut to this many characters (at most four lines at the panel's width):
room for 'ready', the reason of the last change and most of the course's description."""
NO_RESULTS = "Run a course to the end to see the results."


class Panel:
    """All GUI elements of the twin, and the two publish hooks the session calls."""

    def __init__(
        self,
        host: Host,
        cell: Cell,
        scene: CellScene,
        defaults: Scenario,
        studies_root: Path | None = None,
        method: str = "pblf",
    ) -> None:
        """defaults: the scenario the session starts with (the widgets show its values);
        studies_root: the folder the Studies folder opens results from (default: the working
        folder); method: the method setting the session starts with."""
        self.server = host
        self.ctx = ctx = PanelContext(host, cell, scene)
        self.scene = scene
        gui = host.gui
        if not host.own_page:
            who = (
                "every page shows the same one and shares this panel: a value typed on one page "
                "shows on the others, and Apply on any page applies what the fields hold."
            )
        elif host.shared_scene:
            who = (
                "every page shows the same one; the presenter's page changes it, the others "
                "watch (each change names the page that made it)."
            )
        else:
            who = "this twin is yours: nothing you do here shows on another page."
        gui.add_markdown(
            "**AFP cell digital twin**: PBLF coordination (Zhang et al. 2023) in a simulated "
            f"two-robot cell. The simulation runs on the server; {who}"
        )
        self.uploads = UploadGuard(host.server, client=host.client)
        with gui.add_folder("Run"):
            self.run = RunFolder(ctx, gui, method)
            self.files = ScenarioFiles(ctx, gui)
        with gui.add_folder("Plots") as self._plots_folder:
            self.plots = PlotsFolder(gui, self.run.labels)
        with gui.add_folder("Results"):
            self.results = gui.add_markdown(NO_RESULTS)
            self.dl_summary = gui.add_button("Download summary.json", disabled=True)
            self.dl_csv = gui.add_button("Download CSVs (zip)", disabled=True)
            self.dl_logs = gui.add_button("Download the cell logs (MCAP, zip)", disabled=True)
        with gui.add_folder("Course and mandrel", expand_by_default=False):
            self.course = CourseFolder(ctx, gui, defaults, self.uploads)
        with gui.add_folder("Injected errors", expand_by_default=False):
            self.errors = ErrorsFolder(ctx, gui, defaults)
        with gui.add_folder("Tow and ply", expand_by_default=False):
            self.tow = TowFolder(ctx, gui, defaults, self.plots)
        with gui.add_folder("Timing", expand_by_default=False):
            self.timing = TimingFolder(ctx, gui, defaults, lambda: self.gains.update_stability())
        with gui.add_folder("Gains", expand_by_default=False):
            self.gains = GainsFolder(ctx, gui, defaults.gains, self.run.labels)
        with gui.add_folder("Plan preview", expand_by_default=False):
            self.plan = PlanFolder(ctx, gui)
        with gui.add_folder("Cell log", expand_by_default=False):
            self.log = LogFolder(ctx, gui)
        with gui.add_folder("Shadow", expand_by_default=False) as self._shadow_off:
            gui.add_markdown(SHADOW_OFF)
        self.shadow: ShadowFolder | None = None
        """The Shadow folder once a shadow session is bound (``bind_shadow``)."""
        with gui.add_folder("Studies", expand_by_default=False):
            self.studies = StudiesView(gui, ctx.notify, ctx.notify_others, studies_root)
        with gui.add_folder("View", expand_by_default=False):
            self.view = ViewFolder(ctx, gui)
        self.run.on_method.append(lambda key: self.plots.set_compare(key == COMPARE))
        self._shown_results: object = None
        self._shown_plan: object = None
        self._shown_ply: object = None
        self._shown_settings: tuple[Scenario, str, object] | None = None

    @property
    def session(self) -> Session | None:
        """The session the panel is bound to."""
        return self.ctx.session

    def bind(self, session: Session) -> None:
        """Connect the callbacks to a session."""
        self.ctx.session = s = session
        self.run.bind(s)
        self.course.bind(s)
        self.gains.bind(s, self.uploads)
        self.plan.bind(s)
        self.files.bind(s, self.uploads, self.show_all)
        self.log.bind(s, self.uploads)

        @self.dl_summary.on_click
        def _(event: viser.GuiEvent) -> None:
            data = s.latest.downloads.get("summary.json")
            if data and event.client is not None:
                event.client.send_file_download("summary.json", data, save_immediately=True)

        @self.dl_csv.on_click
        def _(event: viser.GuiEvent) -> None:
            data = s.latest.downloads.get("runs.zip")
            if data and event.client is not None:
                event.client.send_file_download("runs.zip", data, save_immediately=True)

        @self.dl_logs.on_click
        def _(event: viser.GuiEvent) -> None:
            data = s.latest.downloads.get(LOGS_ZIP)
            if data and event.client is not None:
                event.client.send_file_download(LOGS_ZIP, data, save_immediately=True)

        self.gains.update_stability()

    def adopt(self, old: Panel) -> None:
        """Take over, for a reloaded page, what its old panel held that no snapshot carries: the
        uploaded mandrels and the uploaded or cut courses its dropdowns keep, the name of the
        gains file loaded, the cell log replayed (or still replaying), the mandrel file units
        chosen; and show the session's run settings (speed, recording, the method shown in
        Compare). Call it before ``bind``: nothing is posted."""
        self.course.uploaded = dict(old.course.uploaded)
        self.course.kept_courses = dict(old.course.kept_courses)
        self.gains.file = old.gains.file
        self.gains.offer_file()
        self.log.adopt(old.log)
        s = old.session
        with self.ctx.synced():
            self.course.mandrel_units.value = old.course.mandrel_units.value
            if s is not None:
                self.run.speed.value = s.settings.speed
                self.run.record.value = s.settings.record
                self.run.compare_shown.value = self.run.labels[s.settings.compare_shown]
        if s is not None:
            self.run.show_method(s.settings.method)

    def close(self) -> None:
        """The page went: stop what plays on it by itself (the cell log's playback)."""
        self.log.stop_playing()

    def bind_shadow(self, shadow: ShadowSession) -> None:
        """Follow a shadow session: the collapsed Shadow line gives way to the Shadow folder,
        open, under Run (the page was started to watch the cell)."""
        self._shadow_off.remove()
        gui = self.server.gui
        with gui.add_folder("Shadow", order=self._plots_folder.order - 0.5):
            self.shadow = ShadowFolder(self.ctx, gui, shadow)

    def show_all(self, sc: Scenario) -> None:
        """Every folder's fields show the scenario (one loaded from a file), and the Method
        dropdown the session's method setting (a file's methods may have set it)."""
        if self.session is not None:
            self.run.show_method(self.session.settings.method)
        for folder in (self.errors.fields, self.tow.fields, self.course.speed, self.course.length):
            folder.show(sc)
        self.timing.show(sc)
        self.gains.show(sc.gains)
        self.ctx.mark_unapplied()

    # ------------------------------------------------------------------ publish hooks (simulation thread)
    def on_scene(self, snap: SceneSnapshot) -> None:
        """Copy a scene snapshot into the 3D scene (called by the simulation thread)."""
        self.scene.update(snap)

    def on_shadow(self, snap: ShadowSnapshot) -> None:
        """Copy a shadow snapshot into the Shadow folder (up to 20 Hz, the shadow thread; before
        ``bind_shadow`` there is nowhere to show it). Never raises."""
        folder = self.shadow
        if folder is not None:
            folder.show(snap)

    def on_panel(self, snap: PanelSnapshot) -> None:
        """Status, plots, plan and results from a panel snapshot (10 Hz, simulation thread)."""
        n_plotted = 0 if snap.plots is None else len(snap.plots.t)
        self.run.show_running(snap.running)
        self.run.status.content = (
            f"status: {plain(snap.status, STATUS_CHARS)} | plotted samples: {n_plotted}"
        )
        self.plots.show(snap)
        self.ctx.take_down_planned()
        if snap.planned is not None and self._shown_plan is not snap.planned:
            self._shown_plan = snap.planned
            self.plan.show_plan(snap.planned)
            with self.ctx.synced():
                self.course.show_course(snap.planned)
            self.ctx.close_planning_notes()
            self.gains.update_stability()  # its lag is at the new course's speed
        ply_key = (id(snap.planned), *(id(p) for p in snap.ply_planned))
        if ply_key != self._shown_ply:
            self._shown_ply = ply_key
            courses = [] if snap.planned is None else [snap.planned, *snap.ply_planned]
            self.scene.set_planned_tows(
                [c.trajectory for c in courses if c.mandrel is not None],
                snap.scenario.tow.tow_width_mm * 1e-3,
            )
        if snap.planned is not None:
            self.plan.show_cursor(snap)
            self.plan.show_cut(
                snap.planned, snap.scenario.course_samples(len(snap.planned.trajectory))
            )
        now = (snap.scenario, snap.method, snap.planned)
        shown = self._shown_settings
        if not same_settings(shown, now):
            if shown is not None:  # a Run warning shown of the old ones would mislead
                self.run.warning_stale(now)
            self._shown_settings = now
            self.run.scenario_line.content = self.scenario_markdown(snap)
            self.ctx.mark_unapplied()  # applied on another page, or restored
        if snap.summary is not None and self._shown_results is not snap.summary:
            self._shown_results = snap.summary
            self.results.content = results_markdown(snap.summary)
            self.dl_summary.disabled = False
            self.dl_csv.disabled = False
            self.dl_logs.disabled = LOGS_ZIP not in snap.downloads
        elif snap.summary is None and self._shown_results is not None:
            self._shown_results = None
            self.results.content = NO_RESULTS
            self.dl_summary.disabled = True
            self.dl_csv.disabled = True
            self.dl_logs.disabled = True

    def scenario_markdown(self, snap: PanelSnapshot) -> str:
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
        loaded = self.gains.file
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
            f"(up to {top_speed_mm_s(ld):.3g} mm/s)"
            if ld
            else "loading"
        )
        if sc.ply > 1:
            course += f", a ply of {sc.ply} courses"
        if sc.duration_s is not None:
            course += f", {'each ' if sc.ply > 1 else ''}cut after {sc.duration_s:g} s"
        return (
            f"Scenario: {preset_words(sc)}: {', '.join(errors)}; {timing}; gains {gains}; "
            f"{self.run.labels[snap.method]}; course {course}; tow {sc.tow.tow_width_mm:g} mm. To "
            "change it, use the folders Injected errors, Timing, Gains, Course and mandrel, and "
            "Tow and ply."
        )
