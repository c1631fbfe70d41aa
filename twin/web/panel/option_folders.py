"""The folders whose fields are scenario options and nothing else around them much: Injected
errors, Tow and ply, Timing. Each takes its fields from the option table's group of the same
name (the options with a page field) and applies them through ``ApplyFolder``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import viser

from twin.model.timing import TIMING_PROFILES, TimingProfile
from twin.run.option import Option
from twin.run.options import options
from twin.run.scenario import Scenario
from twin.web.panel.apply_folder import ApplyFolder
from twin.web.panel.context import PanelContext
from twin.web.panel.plots import COLOUR_BY, PlotsFolder
from twin.web.session_commands import LoadTrajectoryCmd, SettingsCmd

__all__ = ["ErrorsFolder", "TowFolder", "TimingFolder", "page_options", "TIMING_NOTE"]

TIMING_NOTE = (
    "The cell profile: a C-Track-class sensor's latency, an M-20iA on a streaming interface, "
    "drives with a velocity lag and acceleration caps (the project's docs, design §5); ideal: "
    "none of it. "
    "Delays are multiples of the 10 ms physics step."
)


def page_options(group: str) -> list[Option]:
    """The options of a group that have a page field, in the table's order."""
    return [o for o in options() if o.group == group and o.page]


def errors_text(sc: Scenario) -> str:
    """The injected errors in a line."""
    c = sc.calib_error_mm_deg
    return (
        f"base error ({c[0]:g}, {c[1]:g}, {c[2]:g}) mm, ({c[3]:g}, {c[4]:g}, {c[5]:g}) deg; "
        f"arm error {sc.arm_error_mm:g} mm; noise x{sc.noise_scale:g}; dropout {sc.dropout:g}"
    )


class ErrorsFolder:
    """Injected errors: the serial base's calibration error, the arm's kinematic error, the
    sensor's noise and dropout."""

    def __init__(self, ctx: PanelContext, gui: Any, sc: Scenario) -> None:
        self.ctx = ctx
        self.fields = ApplyFolder(
            ctx,
            gui,
            page_options("errors"),
            sc,
            "Apply errors (resets the run)",
            "Errors",
            self._applied,
        )

    def _applied(self, _: Scenario, new: Scenario, client: viser.ClientHandle | None) -> None:
        self.ctx.s.post(SettingsCmd("errors applied"))
        self.ctx.applied(client, "Errors applied", errors_text(new))


class TowFolder:
    """Tow and ply: the tow, roller and tolerances, the courses of a ply, and what the laid tow
    is coloured by."""

    def __init__(self, ctx: PanelContext, gui: Any, sc: Scenario, plots: PlotsFolder) -> None:
        self.ctx, self.plots = ctx, plots
        self.fields = ApplyFolder(
            ctx,
            gui,
            page_options("tow"),
            sc,
            "Apply tow and ply (resets the run)",
            "Tow",
            self._applied,
        )
        self.colour_by = gui.add_dropdown(
            "Colour the tow by", list(COLOUR_BY), initial_value="lateral"
        )
        gui.add_markdown(
            "The laid tow is drawn on the part, one tow wide: green within tolerance, "
            "orange up to twice it, red beyond; a ply's gaps beyond tolerance are marked red "
            "across them, overlaps magenta (the project's docs, design §10)."
        )

        @self.colour_by.on_update
        def _(_: Any) -> None:
            ctx.scene.set_tow_colouring(COLOUR_BY[self.colour_by.value])
            plots.colour_by = self.colour_by.value
            plots.placement_changed()  # the plot follows

    def _applied(self, old: Scenario, new: Scenario, client: viser.ClientHandle | None) -> None:
        s = self.ctx.s
        ld = s.latest.planned
        replan = (new.ply, new.tow.tow_width_mm) != (old.ply, old.tow.tow_width_mm)
        if replan and ld is not None and (new.ply > 1 or old.ply > 1):
            s.post(LoadTrajectoryCmd(ld.trajectory))  # the ply's courses are planned anew
            what = f"a ply of {new.ply} course(s): planning..."
        else:
            s.post(SettingsCmd("tow applied"))
            what = "the next run is judged with these figures"
        tow = new.tow
        self.ctx.applied(
            client,
            "Tow applied",
            f"{tow.tow_width_mm:g} mm tow, lateral +-{tow.lateral_tol_mm:g} mm, normal "
            f"+-{tow.normal_tol_mm:g} mm, fiber +-{tow.fiber_angle_tol_deg:g} deg; {what}",
        )


class _TimingFields(ApplyFolder):
    """The Timing folder's fields: a refusal also shows the profile in use again."""

    folder: TimingFolder

    def refused(self, sc: Scenario) -> None:
        self.folder.show_profile(sc.timing)


class TimingFolder:
    """Timing: a profile (cell, ideal) and its figures; a changed figure makes it 'custom'."""

    def __init__(
        self, ctx: PanelContext, gui: Any, sc: Scenario, on_timing: Callable[[], object]
    ) -> None:
        """on_timing: what else follows a new timing (the Gains folder's delay check)."""
        self.ctx, self.on_timing = ctx, on_timing
        tm = sc.timing
        self.profile = gui.add_dropdown(
            "Profile", [*TIMING_PROFILES, "custom"], initial_value=tm.name
        )
        self._base: str | None = tm.name if tm.name in TIMING_PROFILES else None
        """The profile the fields were filled from (Apply changes it by the typed figures);
        None: the timing in use."""
        self.fields = _TimingFields(
            ctx,
            gui,
            page_options("timing"),
            sc,
            "Apply timing (resets the run)",
            "Timing",
            self._applied,
            base=lambda sc: replace(sc, timing=self.base_profile(sc.timing)),
            shown_what="the fields show the timing",
            before_button=lambda: gui.add_markdown(TIMING_NOTE),
        )
        self.fields.folder = self

        @self.profile.on_update
        def _(_: Any) -> None:
            if ctx.syncing or self.profile.value not in TIMING_PROFILES:
                return
            t = TIMING_PROFILES[self.profile.value]
            self._base = t.name
            self.fields.show(replace(ctx.s.settings.scenario, timing=t))

        for h in self.fields.handles():
            h.on_update(self._edited)

    def base_profile(self, in_use: TimingProfile) -> TimingProfile:
        """The profile the fields came from (what Apply changes by the typed figures), or the
        timing in use when they came from none."""
        return TIMING_PROFILES.get(self._base or "", in_use)

    def show_profile(self, t: TimingProfile) -> None:
        """The dropdown names the timing in use ('custom' once a figure differs)."""
        with self.ctx.synced():
            self.profile.value = t.name
            self._base = t.name if t.name in TIMING_PROFILES else None

    def show(self, sc: Scenario) -> None:
        """The timing in use, in the dropdown and the fields."""
        self.show_profile(sc.timing)
        self.fields.show(sc)

    def _edited(self, _: Any) -> None:
        """The Profile shows 'custom' as soon as a typed figure leaves it (as the gain preset
        shows 'edited'), and the profile again when the figures are its own."""
        if self.ctx.syncing:
            return
        s = self.ctx.s
        with s.lock:
            base = replace(
                s.settings.scenario, timing=self.base_profile(s.settings.scenario.timing)
            )
        same = not self.fields.unapplied(base)
        with self.ctx.synced():
            self.profile.value = base.timing.name if same else "custom"

    def _applied(self, _: Scenario, new: Scenario, client: viser.ClientHandle | None) -> None:
        t = new.timing
        self.show_profile(t)
        self.on_timing()
        self.ctx.s.post(SettingsCmd("timing applied"))
        self.ctx.applied(
            client,
            "Timing applied",
            f"{t.name}: latency {t.latency_ms} ms, transport {t.transport_ms} ms, drive lags "
            f"{t.arm.tau_s * 1e3:g} / {t.cranks.tau_s * 1e3:g} / {t.stage.tau_s * 1e3:g} ms",
        )
