"""The web twin's control panel, and the copy of the session's snapshots into the page.

Callbacks only validate input and post commands to the ``Session``; parsing an upload happens in
the callback (pure Python, no physics) so a bad file is refused with a notification before the
simulation thread ever sees it, and the running scenario stays as it was. What the panel shows
comes from ``PanelSnapshot`` and ``SceneSnapshot`` values the session publishes (design.md §14);
the methods, their labels and colours from the registry; the widgets' limits from the ranges of
the settings they set.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import viser
from viser import uplot

from planner.courses import BUILTIN_TRAJECTORIES
from planner.mandrel_io import MAX_MESH_BYTES, MandrelPlacement, load_mandrel
from planner.mandrels import BUILTIN_MANDRELS
from planner.section_course import course_from_section
from planner.trajectory_io import MAX_FILE_BYTES, accept_trajectory
from twin.control.gains import GAIN_PRESETS, GAIN_RANGE, Gains, gain_names, preset_name
from twin.control.registry import METHODS
from twin.control.stability import stability_at_home
from twin.model.cell import Cell
from twin.model.errors import ScenarioError, TwinError
from twin.model.pose_error import AXES
from twin.run.course import PlannedCourse
from twin.run.scenario import MANDREL_UNITS, Scenario, field_range
from twin.web.plain_text import one_line, plain
from twin.web.scene import FINDING_COLORS, CellScene
from twin.web.session import COMPARE, SPEEDS, Session
from twin.web.snapshot import PanelSnapshot, SceneSnapshot
from twin.web.upload_guard import Refusal, UploadGuard

__all__ = ["Panel", "results_markdown"]

LABELS = {**{k: m.label for k, m in METHODS.items()}, COMPARE: "Compare all methods"}
"""Dropdown label of every method setting."""
MAX_SHOWN = 300
"""Most characters of user-supplied text (names, messages quoting files) shown in the page."""


def _key(label: str) -> str:
    """The method setting of a dropdown label."""
    return next(k for k, v in LABELS.items() if v == label)


def _number(gui: Any, label: str, value: float, rng: Any, step: float) -> viser.GuiNumberHandle:
    """A number field whose limits are the setting's documented range."""
    return gui.add_number(label, value, min=rng.lo, max=rng.hi, step=step)


def _time_plot(
    gui: Any, title: str, series: list[tuple[str, str]], aspect: float = 1.6
) -> viser.GuiUplotHandle:
    """A uPlot of series (label, colour) against simulated time [s] (not clock time)."""
    empty = tuple(np.zeros(1) for _ in range(len(series) + 1))
    return gui.add_uplot(
        empty,
        (
            uplot.Series(label="t [s]"),
            *(uplot.Series(label=lb, stroke=c, width=1.5) for lb, c in series),
        ),
        title=title,
        scales={"x": uplot.Scale(time=False)},
        aspect=aspect,
    )


class Panel:
    """All GUI elements of the twin, and the two publish hooks the session calls."""

    def __init__(
        self, server: viser.ViserServer, cell: Cell, scene: CellScene, defaults: Scenario
    ) -> None:
        """defaults: the scenario the session starts with (the widgets show its values)."""
        self.server = server
        self.cell = cell
        self.scene = scene
        self.session: Session | None = None
        gui = server.gui
        gui.add_markdown(
            "**AFP cell digital twin** (PBLF, Zhang et al. 2023). Sim runs server-side; all pages share it."
        )
        self.status = gui.add_markdown("status: loading")
        with gui.add_folder("Run"):
            self.method = gui.add_dropdown(
                "Method", list(LABELS.values()), initial_value=LABELS["pblf"]
            )
            self.compare_shown = gui.add_dropdown(
                "Shown in Compare", [LABELS[m] for m in METHODS], initial_value=LABELS["pblf"]
            )
            self.speed = gui.add_dropdown("Speed", list(SPEEDS), initial_value="real time")
            self.run = gui.add_button("Run", color="green")
            self.pause = gui.add_button("Pause")
            self.step = gui.add_button("Step")
            self.reset = gui.add_button("Reset")
        with gui.add_folder("Plots"):
            xyz = ("#d62728", "#2ca02c", "#1f77b4")
            self.plot_pos = _time_plot(
                gui,
                "relative position error [mm]",
                [(f"{a} [mm]", c) for a, c in zip("xyz", xyz, strict=True)],
            )
            self.plot_drop = _time_plot(
                gui,
                "measurement dropouts [1 = lost]",
                [("platform lost", "#000000"), ("head lost", "#9467bd")],
                aspect=4.0,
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
            self.cut_origin = gui.add_vector3(
                "Section plane point [m]", (0.0, 0.0, 0.255), step=0.005
            )
            self.cut_normal = gui.add_vector3("Section plane normal", (0.0, 0.0, 1.0), step=0.1)
            self.cut = gui.add_button("Cut a course from the mandrel")
            self.course_label = gui.add_markdown("course: loading")
        with gui.add_folder("Injected errors", expand_by_default=False):
            c = np.asarray(defaults.calib_error_mm_deg, dtype=float)
            self.calib_t = gui.add_vector3("Base error dx, dy, dz [mm]", c[:3], step=0.5)
            self.calib_r = gui.add_vector3("Base error rx, ry, rz [deg]", c[3:], step=0.05)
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
            self.latency = _number(
                gui,
                "Sensor latency [samples]",
                defaults.latency_samples,
                field_range("latency_samples"),
                1,
            )
            self.dropout = _number(
                gui, "Dropout probability [-]", defaults.dropout, field_range("dropout"), 0.05
            )
            self.apply = gui.add_button("Apply errors (resets the run)")
        with gui.add_folder("Gains", expand_by_default=False):
            g = defaults.gains
            self.gain_preset = gui.add_dropdown(
                "Preset", list(GAIN_PRESETS), initial_value=preset_name(g) or "sim"
            )
            self.gain_fields = {
                name: _number(gui, f"{name} [-]", getattr(g, name), GAIN_RANGE, 0.01)
                for name in gain_names()
            }
            self.apply_gains = gui.add_button("Apply gains (resets the run)")
            self.stability = gui.add_markdown("")
        with gui.add_folder("Plan preview", expand_by_default=False):
            self.plot_plan = _time_plot(
                gui,
                "OTP plan",
                [
                    ("theta_d [deg]", "#9467bd"),
                    ("z_p - z_0 [mm]", "#8c564b"),
                    ("beta_p [deg x 10]", "#e377c2"),
                ],
            )
            self.scrub = gui.add_slider(
                "Scrub plan [sample]", min=0, max=1, step=1, initial_value=0
            )
            self.play_plan = gui.add_button("Play the plan (kinematic, real time)")
            self.findings = gui.add_markdown("")
        with gui.add_folder("View", expand_by_default=False):
            self.show_frames = gui.add_checkbox(
                "Show frames F_ps, F_pb, F_sb (nominal and true), F_ref, F_se", True
            )
        self.uploads = UploadGuard(server)
        self._notes: dict[tuple[int, str], viser.NotificationHandle] = {}
        self._notes_lock = threading.Lock()
        self._shown_results: object = None
        self._shown_plan: object = None
        self._laid_n = -1

    # ------------------------------------------------------------------ wiring
    def bind(self, session: Session) -> None:
        """Connect the callbacks to a session."""
        self.session = session
        s = session

        def poster(cmd: str) -> Callable[[Any], None]:
            return lambda _: s.post(cmd)

        for button, cmd in (
            (self.run, "run"),
            (self.pause, "pause"),
            (self.step, "step"),
            (self.reset, "reset"),
        ):
            button.on_click(poster(cmd))

        @self.method.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.method = _key(self.method.value)
            s.post("settings")

        @self.compare_shown.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.compare_shown = _key(self.compare_shown.value)

        @self.speed.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.speed = self.speed.value

        @self.traj.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.scenario = replace(
                    s.settings.scenario,
                    trajectory=self.traj.value,
                    mandrel=BUILTIN_TRAJECTORIES[self.traj.value][0],
                )
            self.mandrel.value = BUILTIN_TRAJECTORIES[self.traj.value][0]  # type: ignore[misc]  # viser's setter is untyped
            s.post("builtin")

        @self.mandrel.on_update
        def _(_: Any) -> None:
            with s.lock:
                if s.settings.scenario.mandrel == self.mandrel.value:
                    return
                s.settings.scenario = replace(s.settings.scenario, mandrel=self.mandrel.value)
            s.post("builtin")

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
            self._notify(
                event.client,
                "Trajectory loaded",
                f"{traj.name}: {len(traj)} samples, {traj.duration:.1f} s; planning...",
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
            self._notify(
                event.client,
                "Mandrel loaded",
                f"{lm.mandrel.name}: {len(lm.mandrel.mesh.faces)} triangles. "
                + " ".join(lm.warnings),
            )

        @self.cut.on_click
        def _(event: Any) -> None:
            ld = s.latest.planned
            if ld is None or ld.mandrel is None:
                self._notify(event.client, "Course not cut", "load a mandrel first", error=True)
                return
            try:
                traj = course_from_section(
                    ld.mandrel.mesh,
                    self.cut_origin.value,
                    self.cut_normal.value,
                    name=f"section of {ld.mandrel.name}",
                )
            except TwinError as e:
                self._notify(event.client, "Course not cut", str(e), error=True)
                return
            s.post("trajectory", traj)

        @self.apply.on_click
        def _(event: Any) -> None:
            cal = (*self.calib_t.value, *self.calib_r.value)
            try:
                with s.lock:
                    s.settings.scenario = replace(
                        s.settings.scenario,
                        calib_error_mm_deg=tuple(float(v) for v in cal),
                        arm_error_mm=float(self.arm_err.value),
                        noise_scale=float(self.noise.value),
                        latency_samples=self.latency.value,
                        dropout=float(self.dropout.value),
                    )
            except ScenarioError as e:
                self._notify(event.client, "Errors refused", str(e), error=True)
                return
            s.post("settings")

        @self.gain_preset.on_update
        def _(_: Any) -> None:
            g = GAIN_PRESETS[self.gain_preset.value]
            for name, h in self.gain_fields.items():
                h.value = getattr(g, name)  # type: ignore[misc]  # viser's setter is untyped
            self._update_stability()

        @self.apply_gains.on_click
        def _(event: Any) -> None:
            try:
                g = Gains(**{name: float(h.value) for name, h in self.gain_fields.items()})
            except TwinError as e:
                self._notify(event.client, "Gains refused", str(e), error=True)
                return
            with s.lock:
                s.settings.scenario = replace(s.settings.scenario, gains=g)
            self._update_stability()
            s.post("settings")

        for h in self.gain_fields.values():
            h.on_update(lambda _: self._update_stability())

        @self.scrub.on_update
        def _(_: Any) -> None:
            s.post("preview", int(self.scrub.value))

        @self.play_plan.on_click
        def _(_: Any) -> None:
            s.post("play_plan")

        @self.dl_summary.on_click
        def _(event: Any) -> None:
            data = s.latest.downloads.get("summary.json")
            if data:
                event.client.send_file_download("summary.json", data)

        @self.dl_csv.on_click
        def _(event: Any) -> None:
            data = s.latest.downloads.get("runs.zip")
            if data:
                event.client.send_file_download("runs.zip", data)

        @self.show_frames.on_update
        def _(_: Any) -> None:
            for h in self.scene.frames.values():
                h.visible = self.show_frames.value

        self._update_stability()

    def _notify(
        self, client: viser.ClientHandle | None, title: str, body: str, error: bool = False
    ) -> None:
        """Show a notification on one page (all pages if None). It replaces the page's previous
        notification on the same subject (the title's first word: Trajectory, Mandrel, Course,
        Errors, Gains), so the latest result is always the one in view."""
        targets = [client] if client is not None else list(self.server.get_clients().values())
        topic = title.split(" ", 1)[0]
        for c in targets:
            handle = c.add_notification(
                one_line(title, MAX_SHOWN),
                one_line(body, MAX_SHOWN),
                color="red" if error else "green",
                auto_close_seconds=None if error else 6.0,
            )
            with self._notes_lock:
                old = self._notes.pop((c.client_id, topic), None)
                self._notes[(c.client_id, topic)] = handle
            if old is not None:
                with contextlib.suppress(Exception):  # the page may have closed it already
                    old.remove()

    def _update_stability(self) -> None:
        try:
            g = Gains(**{name: float(h.value) for name, h in self.gain_fields.items()})
        except TwinError as e:
            self.stability.content = f"invalid gains: {plain(str(e), MAX_SHOWN)}"
            return
        r = stability_at_home(self.cell, g)
        verdict = "stable" if r.recursion_stable else "**UNSTABLE**"
        paper = "hold" if r.paper_conditions_hold else "do not hold"
        self.stability.content = (
            f"Real error recursion: spectral radius **{r.spectral_radius:.3f}** ({verdict}). "
            f"Paper's conditions (Eq. 45-51) {paper} (margins {r.mu2_margin:.2f}, {r.mu4_margin:.2f}). "
            f"Unfed frame motion lags {r.lag_per_speed_s * 20:.1f} mm at 20 mm/s."
        )

    # ------------------------------------------------------------------ publish hooks (simulation thread)
    def on_scene(self, snap: SceneSnapshot) -> None:
        """Copy a scene snapshot into the 3D scene (called by the simulation thread)."""
        self.scene.update(snap)

    def on_panel(self, snap: PanelSnapshot) -> None:
        """Status, plots, plan and results from a panel snapshot (10 Hz, simulation thread)."""
        a = snap.plots
        n_plotted = 0 if a is None else len(a.t)
        self.status.content = (
            f"status: {plain(snap.status, MAX_SHOWN)} | plotted samples: {n_plotted}"
        )
        if a is not None:
            t, e, el = a.t, a.relative_mm_deg, a.leader_mm_deg
            self.plot_pos.data = (t, e[:, 0], e[:, 1], e[:, 2])
            d = a.dropout.astype(float)
            self.plot_drop.data = (t, d[:, 0], d[:, 1])
            self.plot_ang.data = (t, e[:, 3], e[:, 4], e[:, 5])
            self.plot_leader.data = (t, el[:, 0], el[:, 1], el[:, 2])
            cols = []
            for m in METHODS:
                v = a.norm_mm.get(m)
                cols.append(v if v is not None and len(v) == len(t) else np.full(len(t), np.nan))
            self.plot_cmp.data = (t, *cols)
        if snap.planned is not None and self._shown_plan is not snap.planned:
            self._shown_plan = snap.planned
            self._show_plan(snap.planned)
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

    def _show_plan(self, ld: PlannedCourse) -> None:
        plan = ld.plan
        self.plot_plan.data = (
            plan.t,
            np.degrees(plan.theta_d),
            (plan.p_dp[:, 2] - plan.p_dp[0, 2]) * 1e3,
            np.degrees(plan.p_dp[:, 4]) * 10,
        )
        self.scrub.max = max(1, len(plan.t) - 1)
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


def results_markdown(summary: dict[str, Any]) -> str:
    """Tables like the paper's 2-4: per method, MAE / RMSE / steady per axis; reductions vs Non-C."""
    lines = [
        "**Relative error (true)**, course MAE / RMSE and steady (last second of the hold):",
        "",
    ]
    lines.append("| method | " + " | ".join(AXES) + " |")
    lines.append("|---|" + "---|" * len(AXES))
    for m, d in summary["methods"].items():
        rel = d["relative"]
        for st in ("mae", "rmse", "steady"):
            lines.append(
                f"| {METHODS[m].label} {st} | "
                + " | ".join(f"{rel[st][a]:.3f}" for a in AXES)
                + " |"
            )
    red = summary.get("reduction_vs_nonc_pct") or {}
    if red:
        lines += [
            "",
            "**Reduction vs Non-C** (mean of per-axis 1 - m/m_NonC):",
            "",
            "| method | MAE pos | MAE ori | RMSE pos | RMSE ori |",
            "|---|---|---|---|---|",
        ]
        for m, r in red.items():
            lines.append(
                f"| {METHODS[m].label} | {r['mae_position']:.1f} % | {r['mae_orientation']:.1f} % | {r['rmse_position']:.1f} % | {r['rmse_orientation']:.1f} % |"
            )
    lines.append("")
    lines.append("SOTS is our reconstruction of the method (its paper is not available to us).")
    return "\n".join(lines)
