"""The Course and mandrel folder: built-in courses and mandrels, uploads of course and mesh files,
the course's speed and length, and a course cut from the mandrel by a section plane.

An upload is parsed here, in the callback (pure Python, no physics), so a bad file is refused with
a notification before the simulation thread sees it, and the course in use stays. Uploaded
mandrels are kept in the Mandrel dropdown (the last few), so choosing another one loses nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import viser

from planner.courses import BUILTIN_TRAJECTORIES
from planner.mandrel_io import MAX_MESH_BYTES, MandrelPlacement, load_mandrel
from planner.mandrels import BUILTIN_MANDRELS, Mandrel
from planner.section_course import course_from_section
from planner.trajectory import RelativeTrajectory
from planner.trajectory_io import MAX_FILE_BYTES, accept_trajectory
from twin.model.errors import TwinError
from twin.run.course import PlannedCourse, scenario_trajectory
from twin.run.options import option
from twin.run.scenario import DEFAULT_SPEED_MM_S, Scenario
from twin.web.panel.apply_folder import ApplyFolder
from twin.web.panel.context import MAX_SHOWN, PanelContext, client_of
from twin.web.panel.words import kept_words, loaded_label
from twin.web.plain_text import plain
from twin.web.session import Session
from twin.web.session_commands import (
    LoadMandrelCmd,
    LoadTrajectoryCmd,
    ReloadBuiltinCmd,
    SettingsCmd,
)
from twin.web.upload_guard import Refusal, UploadGuard

__all__ = ["CourseFolder", "KEPT_UPLOADS"]

KEPT_UPLOADS = 3
"""Uploaded mandrels the Mandrel dropdown keeps (the oldest goes first)."""


class CourseFolder:
    """The Course and mandrel folder's widgets (built inside it) and what they do."""

    def __init__(self, ctx: PanelContext, gui: Any, sc: Scenario, uploads: UploadGuard) -> None:
        self.ctx, self.uploads = ctx, uploads
        self.traj = gui.add_dropdown(
            option("trajectory").label, list(BUILTIN_TRAJECTORIES), initial_value=sc.trajectory
        )
        self.traj_upload = gui.add_upload_button("Upload trajectory (CSV/JSON)", mime_type="*/*")
        self.mandrel = gui.add_dropdown(
            option("mandrel").label, list(BUILTIN_MANDRELS), initial_value=sc.mandrel
        )
        units = option("mandrel_units")
        assert units.choices is not None
        self.mandrel_units = gui.add_dropdown(
            units.label, tuple(units.choices()), initial_value=sc.mandrel_units
        )
        self.mandrel_upload = gui.add_upload_button(
            "Upload mandrel (STL/OBJ/PLY/GLB)", mime_type="*/*"
        )
        self.speed = ApplyFolder(
            ctx,
            gui,
            [option("speed")],
            sc,
            "Apply speed (re-plans a built-in course)",
            option("speed").label,
            self._speed_applied,
            shown_what="the field shows the speed",
        )
        self.length = ApplyFolder(
            ctx,
            gui,
            [option("duration")],
            sc,
            "Apply course length (resets the run)",
            option("duration").label,
            self._length_applied,
            shown_what="the field shows the length",
        )
        self.cut_origin = gui.add_vector3("Section plane point [mm]", (0.0, 0.0, 255.0), step=1.0)
        self.cut_normal = gui.add_vector3("Section plane normal [-]", (0.0, 0.0, 1.0), step=0.1)
        self.cut = gui.add_button("Cut a course from the mandrel")
        self.course_label = gui.add_markdown("course: loading")
        self.uploaded: dict[str, Mandrel] = {}
        """Mandrels uploaded in this session by their dropdown entry, oldest first."""
        self.kept_courses: dict[str, tuple[RelativeTrajectory, Mandrel | None]] = {}
        """Courses uploaded or cut in this session by their dropdown entry, each with the mandrel
        it was planned on, oldest first."""

    # ------------------------------------------------------------------ applied
    def _speed_applied(self, _: Scenario, new: Scenario, client: viser.ClientHandle | None) -> None:
        s = self.ctx.s
        v = new.speed_mm_s or DEFAULT_SPEED_MM_S
        ld = s.latest.planned
        if ld is not None and ld.trajectory.name in BUILTIN_TRAJECTORIES:
            if ld.mandrel is not None and self._is_upload(ld.mandrel):
                # On the uploaded mandrel mounted: the scenario names a built-in one.
                traj = scenario_trajectory(replace(new, trajectory=ld.trajectory.name))
                s.post(LoadTrajectoryCmd(traj, ld.mandrel))
                on = f" {traj.name} on {ld.mandrel.name}"
            else:
                s.post(ReloadBuiltinCmd())
                on = ""
            self.ctx.applied(client, "Course speed applied", f"{v:g} mm/s: re-planning{on}...")
        else:
            self.ctx.applied(
                client,
                "Course speed applied",
                f"{v:g} mm/s for the next built-in course or cut (a file's times set its own)",
            )

    def _length_applied(
        self, _: Scenario, new: Scenario, client: viser.ClientHandle | None
    ) -> None:
        s = self.ctx.s
        s.post(SettingsCmd("course length applied"))
        v = new.duration_s
        ld = s.latest.planned
        whole = ld.trajectory.duration if ld is not None else None
        if not v:
            what = "the whole course runs"
        elif whole is not None and v >= whole:
            what = f"the course is {whole:.1f} s long: the whole course runs"
        else:
            of = f" of the {whole:.1f} s course" if whole is not None else " of each course"
            what = f"the first {v:g} s{of} run (settle and hold still run)"
        self.ctx.applied(client, "Course length applied", what)

    # ------------------------------------------------------------------ callbacks
    def bind(self, s: Session) -> None:
        """Connect the callbacks to a session."""
        ctx = self.ctx

        @self.traj.on_update
        def _(event: Any) -> None:
            if ctx.syncing:
                return
            kept = self.kept_courses.get(str(self.traj.value))
            if kept is not None:  # an upload or cut of this session, on the part it was planned on
                traj, on = kept
                ld = s.latest.planned
                if ld is not None and ld.trajectory is traj and ld.mandrel is on:
                    return
                s.post(LoadTrajectoryCmd(traj, on))
                where = f" on its mandrel {on.name}" if on is not None else ""
                ctx.notify(
                    client_of(event),
                    "Course chosen",
                    f"{traj.name} (loaded earlier){where}: planning...",
                )
                return
            if self.traj.value not in BUILTIN_TRAJECTORIES:
                return
            mandrel = BUILTIN_TRAJECTORIES[self.traj.value][0]
            with s.lock:
                s.settings.scenario = replace(
                    s.settings.scenario, trajectory=self.traj.value, mandrel=mandrel
                )
            s.post(ReloadBuiltinCmd())
            ctx.notify(
                client_of(event),
                "Course chosen",
                f"{self.traj.value} on its mandrel {mandrel}: planning...",
            )

        @self.mandrel.on_update
        def _(event: Any) -> None:
            if ctx.syncing:
                return
            earlier = self.uploaded.get(str(self.mandrel.value))
            if earlier is not None:  # an upload of this session, mounted again as uploaded
                ld = s.latest.planned
                if ld is not None and ld.mandrel is earlier:
                    return
                s.post(LoadMandrelCmd(earlier))
                own = [
                    label
                    for label, (_, on) in self.kept_courses.items()
                    if on is earlier and (ld is None or label != loaded_label(ld.trajectory.name))
                ]
                offered = (
                    f" Its course {own[-1].removeprefix('loaded: ')} is in the Trajectory list."
                    if own
                    else ""
                )
                ctx.notify(
                    client_of(event),
                    "Mandrel chosen",
                    f"{earlier.name} (uploaded earlier): {kept_words(ld)}; planning...{offered}",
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
            s.post(ReloadBuiltinCmd())
            if ld is not None and ld.trajectory.name not in BUILTIN_TRAJECTORIES:
                # Said until it closes, not taken down with the plan as a 'planning...' note.
                body = (
                    f"mandrel {self.mandrel.value}: planning the built-in course {traj} on it; "
                    f"the course {ld.trajectory.name} belongs to its own part and stays in the "
                    "Trajectory list with it"
                )
            else:
                body = f"mandrel {self.mandrel.value} with the built-in course {traj}: planning..."
            ctx.notify(client_of(event), "Course chosen", body)

        def too_big(what: str) -> Callable[[Refusal], None]:
            def refuse(r: Refusal) -> None:
                ctx.notify(
                    r.client,
                    f"{what} refused",
                    f"{r.name}: {r.size_bytes / 2**20:.1f} MiB is over the "
                    f"{r.max_bytes // 2**20} MiB limit; nothing of it was kept",
                    error=True,
                )

            return refuse

        self.uploads.cap(self.traj_upload, MAX_FILE_BYTES, too_big("Trajectory"))
        self.uploads.cap(self.mandrel_upload, MAX_MESH_BYTES, too_big("Mandrel"))

        @self.traj_upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.traj_upload)
            try:
                traj = accept_trajectory(f.content, f.name)
            except TwinError as e:
                self.uploads.hide_upload_note(self.traj_upload, client_of(event))
                ctx.notify(client_of(event), "Trajectory refused", str(e), error=True)
                return
            finally:
                del f  # the upload's bytes go now, whatever happens
            s.post(LoadTrajectoryCmd(traj))
            ctx.tell_others(client_of(event), "Trajectory", f"{traj.name}: planning it")
            ctx.notify(
                client_of(event),
                "Trajectory loaded",
                f"{traj.name}: {len(traj)} samples, {traj.duration:.1f} s, on the mandrel now "
                "loaded; planning...",
            )

        @self.mandrel_upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.mandrel_upload)
            try:
                lm = load_mandrel(
                    f.content, f.name, ctx.cell, MandrelPlacement(units=self.mandrel_units.value)
                )
            except TwinError as e:
                self.uploads.hide_upload_note(self.mandrel_upload, client_of(event))
                ctx.notify(client_of(event), "Mandrel refused", str(e), error=True)
                return
            finally:
                del f
            s.post(LoadMandrelCmd(lm.mandrel))
            self._keep_upload(lm.mandrel)
            ctx.tell_others(client_of(event), "Mandrel", f"{lm.mandrel.name}: mounting it")
            ctx.notify(
                client_of(event),
                "Mandrel loaded",
                f"{lm.mandrel.name}: {len(lm.mandrel.mesh.faces)} triangles; "
                f"{kept_words(s.latest.planned)} (cut a new course from it with the section "
                "plane). " + " ".join(lm.warnings),
            )

        @self.cut.on_click
        def _(event: Any) -> None:
            ld = s.latest.planned
            if ld is None or ld.mandrel is None:
                ctx.notify(client_of(event), "Course not cut", "load a mandrel first", error=True)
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
                    speed=(v or DEFAULT_SPEED_MM_S) * 1e-3,
                    # Where the plane went; the course line adds "on <mandrel>".
                    name=f"section cut through ({through}) mm",
                )
            except TwinError as e:
                ctx.notify(client_of(event), "Course not cut", str(e), error=True)
                return
            s.post(LoadTrajectoryCmd(traj))
            ctx.tell_others(client_of(event), "Trajectory", f"{traj.name}: planning it")
            ctx.notify(
                client_of(event),
                "Course cut",
                f"{traj.name}: {traj.duration:.1f} s; planning...",
            )

    # ------------------------------------------------------------------ shown
    def _keep_upload(self, mandrel: Mandrel) -> None:
        """Keep an uploaded mandrel for the Mandrel dropdown (the last few), so that choosing
        another one does not lose it."""
        kept = dict(self.uploaded)  # a new dict: the simulation thread reads the old one
        kept.pop(loaded_label(mandrel.name), None)
        kept[loaded_label(mandrel.name)] = mandrel
        while len(kept) > KEPT_UPLOADS:
            kept.pop(next(iter(kept)))
        self.uploaded = kept

    def _is_upload(self, mandrel: Mandrel) -> bool:
        """The mandrel is one uploaded in this session (not a built-in)."""
        return any(m is mandrel for m in self.uploaded.values())

    def _keep_course(self, ld: PlannedCourse) -> None:
        """Keep an uploaded or cut course, with its mandrel, for the Trajectory dropdown (the
        last few), so that choosing a built-in one does not lose it."""
        label = loaded_label(ld.trajectory.name)
        kept = dict(self.kept_courses)  # a new dict: the GUI's callbacks read the old one
        kept.pop(label, None)
        kept[label] = (ld.trajectory, ld.mandrel)
        while len(kept) > KEPT_UPLOADS:
            kept.pop(next(iter(kept)))
        self.kept_courses = kept

    def show_course(self, ld: PlannedCourse) -> None:
        """A newly planned course: the dropdowns name what is loaded (uploads and cuts too, and
        those loaded earlier: the Trajectory dropdown lists the courses, the Mandrel dropdown the
        mandrels) and the course line says it. The caller holds ``ctx.synced``."""
        if ld.trajectory.name not in BUILTIN_TRAJECTORIES:
            self._keep_course(ld)
        for dropdown, builtins, name, kept in (
            (self.traj, list(BUILTIN_TRAJECTORIES), ld.trajectory.name, list(self.kept_courses)),
            (
                self.mandrel,
                list(BUILTIN_MANDRELS),
                ld.mandrel.name if ld.mandrel else "none",
                list(self.uploaded),
            ),
        ):
            shown = name if name in builtins else loaded_label(name)
            extra = [*kept, shown] if name not in builtins and shown not in kept else kept
            dropdown.options = [*builtins, *extra]
            dropdown.value = shown
        self.course_label.content = (
            f"course: {plain(ld.description, MAX_SHOWN)} ({ld.trajectory.duration:.1f} s)"
        )
