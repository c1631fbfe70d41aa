"""The Plan preview folder: the offline plan's stage angle and leader pose against time, a
slider that poses the cell at any sample of the plan, playing the plan at real time, and the
feasibility findings (whose colours the course takes in the scene)."""

from __future__ import annotations

from typing import Any

import numpy as np
from viser import uplot

from twin.run.course import PlannedCourse
from twin.web.panel.context import MAX_SHOWN, PanelContext
from twin.web.panel.plots import fitted_scales, time_plot
from twin.web.plain_text import plain
from twin.web.scene import FINDING_COLORS
from twin.web.session import Session
from twin.web.session_commands import PlayPlanCmd, PreviewCmd, StopPlanCmd
from twin.web.snapshot import PanelSnapshot

__all__ = ["PlanFolder"]


def _cursor(k: int) -> uplot.Series:
    """A series drawn only as a dot at sample k (uPlot's point filter), no line."""
    return uplot.Series(
        label="sample", stroke="#000000", width=0, points={"show": True, "size": 10, "filter": (k,)}
    )


class PlanFolder:
    """The Plan preview folder's widgets (built inside it) and what they show."""

    def __init__(self, ctx: PanelContext, gui: Any) -> None:
        self.ctx = ctx
        self.plot_theta = time_plot(
            gui, "stage plan theta_d [deg]", [("theta_d [deg]", "#9467bd")], 2.4, cursor=True
        )
        self.plot_zp = time_plot(
            gui, "leader plan z_p - z_p(0) [mm]", [("z_p [mm]", "#8c564b")], 2.4, cursor=True
        )
        self.plot_beta = time_plot(
            gui, "leader plan beta_p [deg]", [("beta_p [deg]", "#e377c2")], 2.4, cursor=True
        )
        self.scrub = gui.add_slider(
            "Plan sample (poses the cell)", min=0, max=1, step=1, initial_value=0
        )
        self.play_plan = gui.add_button("Play the plan from this sample (real time)")
        self.stop_plan = gui.add_button("Stop playing")
        self.cut = gui.add_markdown("")
        """Where a course length stops the run within the plan (empty when the whole runs)."""
        self.findings = gui.add_markdown("")
        self._plan_y: tuple[np.ndarray, ...] = ()
        self._cursor_k = -1

    def bind(self, s: Session) -> None:
        """Connect the callbacks to a session."""

        @self.scrub.on_update
        def _(_: Any) -> None:
            if not self.ctx.syncing:
                s.post(PreviewCmd(int(self.scrub.value)))

        self.play_plan.on_click(lambda _: s.post(PlayPlanCmd(int(self.scrub.value))))
        self.stop_plan.on_click(lambda _: s.post(StopPlanCmd()))

    def show_cursor(self, snap: PanelSnapshot) -> None:
        """The plan's curves mark the sample the cell is posed at (the slider follows a playing
        plan)."""
        ld = snap.planned
        assert ld is not None
        n = len(ld.plan.t)
        k = min(max(snap.preview_k, 0), n - 1)
        if self._cursor_k == k:
            return
        previous, self._cursor_k = self._cursor_k, k
        for plot, y in zip(
            (self.plot_theta, self.plot_zp, self.plot_beta), self._plan_y, strict=True
        ):
            plot.series = (*plot.series[:2], _cursor(k))
            plot.data = (ld.plan.t, y, y)
        # The slider follows the player, and goes back to the start with the plant (a reset, a
        # new plan); a sample chosen on it is the one the session poses already.
        back = k == 0 and previous != 0
        if (snap.playing_plan or back) and int(self.scrub.value) != k:
            with self.ctx.synced():
                self.scrub.value = k

    def show_cut(self, ld: PlannedCourse, n_run: int) -> None:
        """Say where the run stops within the plan when a course length cuts it to its first
        ``n_run`` samples (the plan preview shows the whole course), and whether the plan's
        first failure lies beyond."""
        t = ld.plan.t
        if n_run >= len(t):
            text = ""
        else:
            text = (
                f"**Course length**: the run stops at t = {t[n_run - 1]:.2f} s (sample "
                f"{n_run - 1}); the plan goes on to {t[-1]:.2f} s, shown here but not run."
            )
            rep = ld.report
            ff = rep.first_failure if rep is not None else None
            if ff is not None and ff.k >= n_run:
                text += (
                    f" Its first failure (t = {ff.t:.2f} s) lies after the cut: Run does not "
                    "warn of it."
                )
        if self.cut.content != text:
            self.cut.content = text

    def show_plan(self, ld: PlannedCourse) -> None:
        """A newly planned course: its plan's curves, the slider's span, the findings, and the
        course and mandrel in the scene."""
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
            # The time axis fixed to the plan's span: uPlot's own, fitted by the page, kept the
            # share of the data it showed before (a 48 s plan on an axis to 350 s).
            lo, hi = float(np.min(y)), float(np.max(y))
            flat = hi - lo < 1.0
            mid = 0.5 * (lo + hi)
            plot.scales = fitted_scales((plan.t, y), (mid - 0.5, mid + 0.5) if flat else None)
        with self.ctx.synced():
            n = len(plan.t)
            if int(self.scrub.value) > n - 1:
                self.scrub.value = 0
            self.scrub.max = max(1, n - 1)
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
        self.ctx.scene.set_desired_path(ld.trajectory.positions, kind_at)
        if ld.mandrel is not None:
            self.ctx.scene.set_mandrel(ld.mandrel.mesh)
