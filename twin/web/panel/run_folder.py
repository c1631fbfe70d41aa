"""The Run folder: the method (or Compare), the simulation speed, Run / Pause / Step / Reset, the
status line and the line that says what the next run will be.

Run asks for a second click when the plan is not feasible or a loop would be unstable with the
configured latency; Step asks for one when it would clear a finished run. The methods and their
labels come from the registry when the panel is built (a method registered before appears).
"""

from __future__ import annotations

from typing import Any

from twin.control.registry import METHODS
from twin.control.stability import stability_at_home
from twin.run.loop_stability import method_stability, stability_warning
from twin.web.panel.confirm import CONFIRM_S, ConfirmTwice
from twin.web.panel.context import REFUSAL_CHARS, PanelContext, client_of
from twin.web.plain_text import one_line
from twin.web.session import COMPARE, SPEEDS, Session
from twin.web.session_commands import PauseCmd, ResetCmd, RunCmd, SettingsCmd, StepCmd

__all__ = [
    "RunFolder",
    "method_labels",
    "methods_line",
    "RUN_WARNING_CHARS",
    "RUNNING",
    "RUN_ANYWAY",
    "STEP_ANYWAY",
    "same_settings",
]

RUN_WARNING_CHARS = REFUSAL_CHARS
"""The Run warning's notification is cut here, its instruction kept whole: room for a plan NOT
feasible and every method's unstable loop (Compare), each with its figures."""


RUNNING = "Running (Pause stops it)"
"""The Run button's label while a run runs (it is disabled then: Pause does the work); "Run"
again once it is paused, finished or reset."""
RUN_ANYWAY = "Run anyway (see the warning)"
"""The Run button's label while a second click would run despite the Run warning (for
``CONFIRM_S`` after the first click, until the settings it judged change)."""
STEP_ANYWAY = "Step anyway (clears the run)"
"""The Step button's label while a second click would clear the finished run."""


def methods_line() -> str:
    """The one line above the Method dropdown that names every method to compare (a newcomer saw
    only PBLF, the dropdown's first entry)."""
    names = [m.label.split(" (", 1)[0] for m in METHODS.values()]
    return (
        f"Methods to compare: {', '.join(names[:-1])} and {names[-1]}, one at a time or all "
        "side by side (Compare all methods)."
    )


def method_labels() -> dict[str, str]:
    """Every method setting's dropdown label: each registered method's, then Compare's."""
    return {**{k: m.label for k, m in METHODS.items()}, COMPARE: "Compare all methods"}


def same_settings(a: tuple[Any, ...] | None, b: tuple[Any, ...]) -> bool:
    """Two (scenario, method, planned course) the same: equal settings and the very same planned
    course (by identity: its trajectories' arrays have no truth value)."""
    return a is not None and a[:2] == b[:2] and a[2] is b[2]


class RunFolder:
    """The Run folder's widgets (built inside it) and what they do."""

    def __init__(self, ctx: PanelContext, gui: Any, method: str) -> None:
        """method: the method setting the session starts with."""
        self.ctx = ctx
        self.labels = method_labels()
        gui.add_markdown(methods_line())
        self.method = gui.add_dropdown(
            "Method", list(self.labels.values()), initial_value=self.labels[method]
        )
        first = next(iter(METHODS))
        self.compare_shown = gui.add_dropdown(
            "Shown in Compare",
            [self.labels[m] for m in METHODS],
            initial_value=self.labels[method if method in METHODS else first],
            visible=method == COMPARE,
        )
        self.speed = gui.add_dropdown("Speed", list(SPEEDS), initial_value="real time")
        self.record = gui.add_checkbox(
            "Record the run (cell logs, MCAP)",
            False,
            hint="each method's next run is written as a cell log (it opens in Foxglove and "
            "Rerun); the Results folder downloads them when the run ends",
        )
        self.run = gui.add_button("Run", color="green")
        self.pause = gui.add_button("Pause")
        self.step = gui.add_button("Step")
        self.reset = gui.add_button("Reset")
        self.status = gui.add_markdown("status: loading")
        self.scenario_line = gui.add_markdown("")
        self._run_confirm = ConfirmTwice()
        self._step_confirm = ConfirmTwice()
        self._warned_of: tuple[Any, ...] | None = None
        """The scenario, method and planned course the Run warning in view was made of."""
        self._shown_buttons: tuple[bool, bool, bool] | None = None
        """What the Run and Step buttons show: (running, Run armed, Step armed)."""
        self.on_method: list[Any] = []
        """Called with the new method setting when it changes (Compare's plot shows then)."""

    def key(self, label: str) -> str:
        """The method setting of a dropdown label."""
        return next(k for k, v in self.labels.items() if v == label)

    def bind(self, s: Session) -> None:
        """Connect the callbacks to a session."""
        ctx = self.ctx
        self.pause.on_click(lambda _: s.post(PauseCmd()))
        self.reset.on_click(lambda _: s.post(ResetCmd()))

        @self.step.on_click
        def _(event: Any) -> None:
            # After a finished run, one sample more is a new run that clears the finished one:
            # asked first, as Run asks before an unstable loop.
            clears = s.finished and s.summary is not None
            if not self._step_confirm.go("clears the run" if clears else ""):
                ctx.notify(
                    client_of(event),
                    "Step starts a new run",
                    "the finished run's plots, results and downloads will be cleared; click "
                    f"{STEP_ANYWAY.split(' (')[0]} within {CONFIRM_S:.0f} s to start it",
                    error=True,
                )
                self.show_running(s.running)
                return
            s.post(StepCmd())

        @self.run.on_click
        def _(event: Any) -> None:
            with s.lock:
                made_of = (s.settings.scenario, s.settings.method, s.latest.planned)
            warning = self.run_warning(s)
            if not self._run_confirm.go(warning):
                self._warned_of = made_of
                # The warning cut on its own: the instruction is always shown whole.
                again = f" Click {RUN_ANYWAY.split(' (')[0]} within {CONFIRM_S:.0f} s to run it."
                ctx.notify(
                    client_of(event),
                    "Run warning",
                    one_line(warning, RUN_WARNING_CHARS - len(again)) + again,
                    error=True,
                    max_len=RUN_WARNING_CHARS,
                )
                self.show_running(s.running)
                return
            s.post(RunCmd())

        @self.method.on_update
        def _(event: Any) -> None:
            if ctx.syncing:
                return
            key = self.key(self.method.value)
            with s.lock:
                s.settings.method = key
            self._method_shown(key)
            s.post(SettingsCmd(f"method changed to {self.labels[key]}"))
            client = client_of(event)
            if client is not None:
                ctx.notify_others(
                    client, "Method chosen on another page", f"{self.labels[key]} runs next"
                )

        @self.compare_shown.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.compare_shown = self.key(self.compare_shown.value)

        @self.speed.on_update
        def _(_: Any) -> None:
            with s.lock:
                s.settings.speed = self.speed.value

        @self.record.on_update
        def _(event: Any) -> None:
            on = bool(self.record.value)
            with s.lock:
                s.settings.record = on
            s.post(SettingsCmd("recording " + ("on" if on else "off")))
            client = client_of(event)
            if client is not None:
                ctx.notify(
                    client,
                    "Recording " + ("on" if on else "off"),
                    "the next run is written as cell logs (Results: download them at its end)"
                    if on
                    else "the next run is not recorded",
                )

    def show_method(self, key: str) -> None:
        """The Method dropdown shows the method setting ``key`` (set by code: a scenario file,
        a reloaded page), and what depends on it follows."""
        with self.ctx.synced():
            self.method.value = self.labels[key]
        self._method_shown(key)

    def _method_shown(self, key: str) -> None:
        self.compare_shown.visible = key == COMPARE
        for fn in self.on_method:
            fn(key)

    def show_running(self, running: bool) -> None:
        """The Run button says that a run runs, disabled meanwhile (as a download button is while
        there is nothing to download): Pause stops the run, Run then goes on with it. After a
        first click that warned, Run (or Step) says that a second one goes ahead anyway, until
        ``CONFIRM_S`` has passed (called at 10 Hz with each panel snapshot)."""
        now = (running, self._run_confirm.armed(), self._step_confirm.armed())
        if now == self._shown_buttons:
            return
        self._shown_buttons = now
        _, run_armed, step_armed = now
        self.run.label = RUNNING if running else (RUN_ANYWAY if run_armed else "Run")
        self.run.color = "red" if run_armed and not running else "green"
        self.run.disabled = running
        self.step.label = STEP_ANYWAY if step_armed else "Step"

    def warning_stale(self, shown: tuple[Any, ...]) -> None:
        """The page now shows ``shown`` (scenario, method, planned course): a Run warning made of
        other ones goes from every page, and a Run clicked next is judged anew. A warning made of
        these very ones stays (Run clicked just before the page showed the settings it judged)."""
        if same_settings(self._warned_of, shown):
            return
        self._warned_of = None
        self._run_confirm = ConfirmTwice()
        for client in self.ctx.server.get_clients().values():
            self.ctx.close_note(client, "Run")

    def run_warning(self, s: Session) -> str:
        """Why a Run should be confirmed ('' if it need not): a plan that is not feasible, or a
        loop that is unstable (or at its edge) with these gains and the configured latency.
        Nothing while a course is planned: the session makes Run wait for it, so the plan loaded
        until then is not the one that would run."""
        if s.latest.status.startswith("planning"):
            return ""
        out = []
        with s.lock:
            method, sc = s.settings.method, s.settings.scenario
        ld = s.latest.planned
        rep = ld.report if ld is not None else None
        # Only a failure in the part that runs: a course length can stop the run before it.
        ff = (
            None
            if ld is None or rep is None
            else rep.first_failure_before(sc.course_samples(len(ld.trajectory)))
        )
        if ff is not None:
            out.append(
                f"The plan is NOT feasible (first at sample {ff.k}, t = {ff.t:.2f} s, "
                f"{ff.kind.value}: {ff.detail})."
            )
        gains = sc.gains
        runs = list(METHODS) if method == COMPARE else [method]
        if any(METHODS[m].pbpt_follower for m in runs):
            r = stability_at_home(self.ctx.cell, gains)
            if not r.recursion_stable:
                out.append(
                    f"With these gains PBLF's loop is UNSTABLE (spectral radius "
                    f"{r.spectral_radius:.2f} >= 1): its error will grow."
                )
        for m in runs:
            d = method_stability(m, gains, sc.timing, sc.noise_scale, sc.assumed_latency_ms)
            w = stability_warning(METHODS[m].label, d, sc.timing.latency_ms, sc.assumed_latency_ms)
            if w is not None:
                out.append(w)
        return " ".join(out)
