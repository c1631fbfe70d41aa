"""The Run folder's buttons say what a click does next: Run while nothing warns, "Run anyway"
while a second click would run despite the Run warning (and Run again once that time is over),
"Step anyway" while a Step would clear a finished run, "Running" while a run runs (a real viser
server, no page)."""

from __future__ import annotations

import time

import viser

from twin.model.cell import nominal_cell
from twin.web.panel.confirm import ConfirmTwice
from twin.web.panel.context import PanelContext
from twin.web.panel.run_folder import RUN_ANYWAY, RUNNING, STEP_ANYWAY, RunFolder


def _folder(server: viser.ViserServer) -> RunFolder:
    ctx = PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]
    return RunFolder(ctx, server.gui, "pblf")


def test_a_first_click_that_warned_makes_run_read_run_anyway_until_its_time_is_over(
    server: viser.ViserServer,
) -> None:
    """Armed by a warning, Run reads "Run anyway" in red; 0.2 s later (its window) Run again."""
    f = _folder(server)
    f.show_running(False)
    assert (f.run.label, f.run.color, f.run.disabled) == ("Run", "green", False)
    f._run_confirm = ConfirmTwice(within_s=0.2)
    assert not f._run_confirm.go("the plan is NOT feasible")
    f.show_running(False)
    assert (f.run.label, f.run.color) == (RUN_ANYWAY, "red")
    time.sleep(0.3)
    f.show_running(False)
    assert (f.run.label, f.run.color) == ("Run", "green")


def test_a_second_click_goes_ahead_and_the_button_reads_run_again(
    server: viser.ViserServer,
) -> None:
    """The second click within the window goes ahead and disarms: the label is Run (Running once
    the run runs, disabled)."""
    f = _folder(server)
    assert not f._run_confirm.go("UNSTABLE")
    f.show_running(False)
    assert f.run.label == RUN_ANYWAY
    assert f._run_confirm.go("UNSTABLE")
    assert not f._run_confirm.armed()
    f.show_running(False)
    assert f.run.label == "Run"
    f.show_running(True)
    assert (f.run.label, f.run.disabled) == (RUNNING, True)


def test_step_reads_step_anyway_while_a_step_would_clear_the_finished_run(
    server: viser.ViserServer,
) -> None:
    """Armed, Step reads "Step anyway (clears the run)"; once the window is over, Step."""
    f = _folder(server)
    f._step_confirm = ConfirmTwice(within_s=0.2)
    assert not f._step_confirm.go("clears the run")
    f.show_running(False)
    assert f.step.label == STEP_ANYWAY
    time.sleep(0.3)
    f.show_running(False)
    assert f.step.label == "Step"


def test_nothing_to_warn_of_never_arms() -> None:
    """A click with no warning goes ahead at once and leaves the button unarmed."""
    c = ConfirmTwice()
    assert c.go("") and not c.armed()
