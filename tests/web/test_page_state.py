"""The page as a newcomer meets it (Chromium): state that never lies, controls that say what they
do. One test per fault found in a newcomer's pass through the page."""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import pytest

from tests.browser import (
    apply_course_length,
    choose,
    field,
    open_folder,
    wait_note,
    wait_seen_status,
    wait_status,
    watch_notes,
    watch_status,
)

pytestmark = pytest.mark.browser


@pytest.fixture
def viewport() -> dict[str, int]:
    """This file's window [px]."""
    return {"width": 1200, "height": 860}


def _status(page: Any) -> str:
    return str(page.get_by_text(re.compile(r"^status:")).first.inner_text())


def _wait_status(page: Any, pattern: str, timeout: float = 120_000) -> None:
    wait_status(page, pattern, timeout)


def _refused(page: Any, label: str, value: str, button: str, notice: str, message: str) -> None:
    """Type value into the field starting with ``label``, click ``button`` and wait for the
    red ``notice`` with a message matching ``message``."""
    box = field(page, label)
    box.fill(value)
    box.press("Tab")
    page.get_by_role("button", name=button).click()
    page.get_by_text(notice).wait_for(timeout=10_000)
    page.get_by_text(re.compile(message)).wait_for(timeout=10_000)


def test_reset_clears_the_last_run_and_says_so(page: Any) -> None:
    """After a few seconds of a run, a new method stops and resets it: plots empty, and the status
    says why."""
    page.get_by_role("button", name="Run", exact=True).click()
    page.wait_for_function(
        "() => /plotted samples: ([3-9]\\d|\\d{3,})/.test(document.body.innerText)", timeout=60_000
    )
    choose(page, "Method", "PBLF-FF")
    _wait_status(
        page,
        r"ready \(method changed to PBLF-FF: the run was stopped, its plots and results cleared\): ",
    )
    assert "plotted samples: 0" in _status(page)
    choose(page, "Method", "PBLF")
    _wait_status(page, "ready")


def _shot(canvas: Any) -> bytes:
    """A plot canvas's screenshot; a plot whose axes outgrew its data is rebuilt on a new canvas,
    so one taken mid-rebuild is taken again."""
    for _ in range(4):
        try:
            return bytes(canvas.screenshot(timeout=10_000))
        except Exception as e:  # noqa: BLE001 (Playwright's: not attached, detached mid-shot)
            if "attached" not in str(e):
                raise
    return bytes(canvas.screenshot(timeout=10_000))


def _red_pixels(page: Any) -> int:
    """Pixels of the relative position plot drawn in its x curve's red (uPlot draws on a canvas)."""
    import io

    import numpy as np
    from PIL import Image

    canvas = page.locator("xpath=//*[text()='relative position error [mm]']/following::canvas[1]")
    img = np.asarray(Image.open(io.BytesIO(_shot(canvas))).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 150) & (g < 90) & (b < 90)).sum())


def _view_pixels(page: Any) -> Any:
    """The 3D view left of the panel, as an (H, W, 3) int array (the scene is drawn on a
    canvas, its labels too: what shows is only in the pixels)."""
    import io

    import numpy as np
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(int)[:, :780]


def _mandrel_pixels(page: Any) -> int:
    """Pixels of the 3D view in the mandrel's beige."""
    img = _view_pixels(page)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 150) & (r - b > 25) & (r - b < 80) & (abs(r - g) < 20)).sum())


def test_the_view_folder_names_the_parts_and_goes_to_the_mandrel(page: Any) -> None:
    """The main parts carry names a checkbox hides; 'Look at the mandrel' brings this page's
    camera close (the mandrel fills several times more of the view), 'whole cell' goes back."""
    page.wait_for_timeout(2000)  # the scene drawn
    far = _mandrel_pixels(page)
    open_folder(page, "View")
    page.get_by_role("button", name="Look at the mandrel (this page)").click()
    page.wait_for_timeout(2500)
    near = _mandrel_pixels(page)
    page.get_by_role("button", name="Look at the whole cell (this page)").click()
    page.wait_for_timeout(2500)
    back = _mandrel_pixels(page)
    assert near > 4 * far and back < 2 * far, (far, near, back)
    named = _view_pixels(page)
    page.get_by_label("Show part names").first.uncheck()
    page.wait_for_timeout(1500)
    changed = int((abs(_view_pixels(page) - named).sum(axis=2) > 60).sum())
    assert changed > 300, changed  # the three names' text went
    page.get_by_label("Show part names").first.check()


def _reset(page: Any) -> None:
    page.get_by_role("button", name="Reset", exact=True).click()
    _wait_status(page, "ready: ")


def _run_until_plotted(page: Any) -> None:
    page.get_by_role("button", name="Run", exact=True).click()
    page.wait_for_function(
        "() => /plotted samples: ([6-9]\\d|\\d{3,})/.test(document.body.innerText)", timeout=60_000
    )
    # Paused, so that the plots stop growing (a plot whose data outgrow its axes is rebuilt).
    page.get_by_role("button", name="Pause", exact=True).click()
    _wait_status(page, "paused")
    page.wait_for_timeout(500)  # the page draws the data it has


def test_the_plots_draw_again_after_a_reset(page: Any) -> None:
    """A reset empties the plots, and the next run draws its curves again (they stayed blank on
    every page after the first reset, while the status counted the plotted samples)."""
    _reset(page)
    _run_until_plotted(page)
    first = _red_pixels(page)
    _reset(page)
    page.wait_for_timeout(1000)
    cleared = _red_pixels(page)
    _run_until_plotted(page)
    again = _red_pixels(page)
    _reset(page)
    assert first > 4 * cleared and again > 4 * cleared, (first, cleared, again)


def test_an_out_of_range_error_is_refused_and_the_field_restored(page: Any) -> None:
    """10 mm of arm error with a dropout of 2, and 25 ms of latency (not a 10 ms step) with -10 ms
    of transport, and two gains out of range, are refused by name, every bad field named, not
    clamped."""
    open_folder(page, "Injected errors")
    box = field(page, "Dropout probability [-]")
    box.fill("2")
    box.press("Tab")
    _refused(
        page,
        "Arm kinematic error [mm]",
        "10",
        "Apply errors (resets the run)",
        "Errors refused",
        r"Arm kinematic error must be in \[0, 5\] mm, got 10\.0; Dropout probability must be "
        r"in \[0, 0\.95\], got 2\.0; nothing was applied",
    )
    page.wait_for_function(
        "() => [...document.querySelectorAll('input')].some(i => i.value === '0')", timeout=10_000
    )
    open_folder(page, "Timing")
    box = field(page, "Transport delay [ms]")
    box.fill("-10")
    box.press("Tab")
    _refused(
        page,
        "Measurement latency [ms]",
        "25",
        "Apply timing (resets the run)",
        "Timing refused",
        r"Measurement latency must be a multiple of the 10 ms physics step, got 25; Transport "
        r"delay must be ",
    )
    page.wait_for_function(
        "() => ![...document.querySelectorAll('input')].some(i => i.value === '25')",
        timeout=10_000,
    )
    # A figure of the profile typed: the Profile dropdown says custom at once, and after Apply, as
    # the notification does; choosing cell again puts the cell's figures back.
    box = field(page, "Measurement latency [ms]")
    box.fill("80")
    box.press("Tab")
    page.locator("input[value='custom']").first.wait_for(timeout=10_000)  # typed, not applied
    page.get_by_role("button", name="Apply timing (resets the run)").click()
    page.get_by_text(re.compile(r"^custom: latency 80")).first.wait_for(timeout=10_000)
    page.locator("input[value='custom']").first.wait_for(timeout=10_000)
    choose(page, "Profile", "cell")
    page.get_by_role("button", name="Apply timing (resets the run)").click()
    page.get_by_text(re.compile(r"^cell: latency 30")).first.wait_for(timeout=10_000)
    open_folder(page, "Gains")
    box = field(page, "k_s1 [-]")
    box.fill("5")
    box.press("Tab")
    _refused(
        page,
        "k_s2 [-]",
        "-1",
        "Apply gains (resets the run)",
        "Gains refused",
        r"k_s1 must be in \[0, 2\], got 5\.0; k_s2 must be in \[0, 2\], got -1\.0; nothing",
    )


def test_planning_shows_at_once_and_run_waits_for_the_shown_course(page: Any) -> None:
    """Choosing y_shape says 'planning' at once; Run then waits, and later runs the y course; the
    'planning...' notification goes when the plan is shown."""
    open_folder(page, "Course and mandrel")
    watch_status(page)  # the planning status may pass between two looks
    choose(page, "Trajectory", "y_shape")
    # Run at once, without waiting for the status first: on a busy machine the plan could be
    # ready before a later click, which then ran it (the test failed now and then).
    page.get_by_role("button", name="Run", exact=True).click()
    wait_seen_status(page, r"planning.*Run waits for the new course")
    _wait_status(page, r"ready: y_shape on y_shape")
    page.get_by_role("button", name="Run", exact=True).click()
    _wait_status(page, "running", timeout=30_000)
    page.get_by_role("button", name="Pause", exact=True).click()
    _wait_status(page, "paused", timeout=30_000)
    watch_notes(page)  # the semicircle was planned at the start: its plan comes back at once
    choose(page, "Trajectory", "semicircle")
    note = page.get_by_text(re.compile(r"semicircle on its mandrel d_prism: planning\.\.\.")).first
    wait_note(page, r"semicircle on its mandrel d_prism: planning\.\.\.", timeout=5_000)
    _wait_status(page, r"ready: semicircle on d_prism")
    note.wait_for(state="hidden", timeout=2_500)  # closed with the plan, not 6 s after it began


def test_run_warns_before_a_plan_that_is_not_feasible(page: Any) -> None:
    """The semicircle on the Y tube is NOT feasible: the status says so, Run warns first, a second
    click runs it."""
    open_folder(page, "Course and mandrel")
    choose(page, "Mandrel", "y_shape")
    _wait_status(
        page, r"ready: semicircle on y_shape.*; plan NOT feasible: collision at t = 0\.00 s"
    )
    page.get_by_role("button", name="Run", exact=True).click()
    page.get_by_text("Run warning").wait_for(timeout=10_000)
    page.get_by_text(re.compile(r"The plan is NOT feasible .*Click Run anyway")).wait_for(
        timeout=10_000
    )
    assert "running" not in _status(page)
    page.get_by_role("button", name="Run anyway (see the warning)", exact=True).click()
    _wait_status(page, "running", timeout=30_000)
    page.wait_for_function(
        "() => /plotted samples: ([2-9]\\d|\\d{3,})/.test(document.body.innerText)", timeout=60_000
    )
    page.get_by_role("button", name="Pause", exact=True).click()
    choose(page, "Mandrel", "d_prism")
    _wait_status(page, r"ready: semicircle on d_prism")
    assert "plotted samples: 0" in _status(page)  # no curves of the run on the other part


def test_a_section_cut_is_named_by_its_plane_and_planned(page: Any) -> None:
    """Cut a course from the D-prism at the default plane: the notification, the status and the
    Trajectory dropdown name it by the plane's point in mm; the built-in course comes back."""
    open_folder(page, "Course and mandrel")
    watch_notes(page)  # its 'planning...' goes at once when this server planned the cut before
    page.get_by_role("button", name="Cut a course from the mandrel").click()
    wait_note(page, r"^section cut through \(0, 0, 255\) mm: [\d.]+ s; planning")
    _wait_status(page, r"ready: section cut through \(0, 0, 255\) mm on d_prism")
    page.locator("input[value='loaded: section cut through (0, 0, 255) mm']").first.wait_for(
        timeout=10_000
    )
    choose(page, "Trajectory", "semicircle")
    _wait_status(page, r"ready: semicircle on d_prism")


def test_the_course_length_cuts_the_course_and_a_negative_one_is_refused(
    page: Any,
) -> None:
    """-1 s (and a speed of -5 mm/s) is refused by name and the field shows the length in use; 4 s
    cuts the semicircle, the status and the scenario line say so (with the speed that runs) and a
    run ends after settle + 4 s + hold; 0 runs the whole course again."""
    open_folder(page, "Course and mandrel")
    _refused(
        page,
        "Course length [s]",
        "-1",
        "Apply course length (resets the run)",
        "Course length refused",
        r"Course length must be in \[0, 3600\] s \(0: the whole course\), got -1\.0",
    )
    page.wait_for_function(
        "() => ![...document.querySelectorAll('input')].some(i => i.value === '-1')",
        timeout=10_000,
    )
    _refused(
        page,
        "Course speed [mm/s]",
        "-5",
        "Apply speed (re-plans a built-in course)",
        "Course speed refused",
        r"Course speed must be in .* mm/s, got -5\.0; nothing was applied and the field shows",
    )
    apply_course_length(page, 4)
    _wait_status(page, r"ready: semicircle on d_prism \(cut after 4\.0 s of its 23\.\d s\)")
    # The scenario line gives the speed that runs (the field may hold one not applied), and the
    # cut beside the course.
    page.get_by_text(
        re.compile(r"course semicircle on d_prism \(up to 20 mm/s\), cut after 4 s; tow ")
    ).first.wait_for(state="attached", timeout=10_000)
    choose(page, "Speed", "as fast as possible")
    page.get_by_role("button", name="Run", exact=True).click()
    _wait_status(page, r"finished: t = ")
    t_end = re.search(
        r"finished: t = ([\d.]+) s \(cut after 4\.0 s of its 23\.\d s\)", _status(page)
    )
    assert t_end is not None and abs(float(t_end.group(1)) - 10.0) < 0.05, _status(page)
    page.get_by_text(re.compile(r"cut after 4\.0 s of its 23\.0 s; settle")).wait_for(
        state="attached", timeout=10_000
    )  # the results say so too
    apply_course_length(page, 0)
    _wait_status(page, r"ready: semicircle on d_prism")
    assert "cut after" not in _status(page)
    choose(page, "Speed", "real time")


def _placement_curve(page: Any) -> Any:
    """The placement plot's canvas pixels in its deviation curve's blue, as a boolean mask."""
    import io

    import numpy as np
    from PIL import Image

    canvas = page.locator("xpath=//*[starts-with(text(), 'placement: ')]/following::canvas[1]")
    canvas.scroll_into_view_if_needed()
    img = np.asarray(Image.open(io.BytesIO(_shot(canvas))).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b > 140) & (r < 90) & (g > 80) & (g < 160)


def test_a_page_that_watched_the_run_draws_the_placement_plot_as_a_new_page_does(
    page: Any, open_page: Callable[..., Any], app_url: str
) -> None:
    """The placement plot of the page that watched a run grow is the one a page opened after the
    run draws (it froze on the course's first millimetre while the tow went out of tolerance);
    a Step after the end asks before it clears the finished run."""
    _reset(page)
    open_folder(page, "Course and mandrel")
    apply_course_length(page, 8)
    choose(page, "Speed", "as fast as possible")
    page.get_by_role("button", name="Run", exact=True).click()
    _wait_status(page, "finished", timeout=180_000)
    page.wait_for_timeout(1500)  # the last update drawn
    watched = _placement_curve(page)
    fresh = open_page(app_url)
    fresh.wait_for_timeout(1500)
    opened = _placement_curve(fresh)
    fresh.close()
    # One Step after the end would clear the finished run: it asks first.
    page.get_by_role("button", name="Step", exact=True).click()
    page.get_by_text("Step starts a new run").first.wait_for(timeout=10_000)
    page.get_by_role("button", name="Step anyway (clears the run)", exact=True).wait_for(
        timeout=5_000
    )
    page.wait_for_timeout(500)
    assert _status(page).startswith("status: finished"), _status(page)
    apply_course_length(page, 0)
    choose(page, "Speed", "real time")
    _reset(page)
    assert opened.sum() > 200, opened.sum()  # a curve is drawn at all
    overlap = (watched & opened).sum() / max(1, (watched | opened).sum())
    assert watched.shape == opened.shape and overlap > 0.6, overlap


def test_a_field_emptied_before_apply_shows_the_value_that_was_applied(
    page: Any,
) -> None:
    """A number field emptied on the page sends nothing, so Apply uses the last number it had:
    the field then shows that number again instead of staying blank; while a typed value is not
    applied, the folder's Apply button says so."""
    open_folder(page, "Injected errors")
    noise = field(page, "Sensor noise scale")
    noise.fill("2")
    noise.press("Tab")
    # The Apply button says the folder holds a value typed but not applied.
    page.get_by_role(
        "button", name="Apply errors (resets the run): values typed, not applied yet"
    ).wait_for(timeout=10_000)
    noise.fill("")
    noise.press("Tab")
    page.get_by_role("button", name="Apply errors (resets the run)").click()
    page.get_by_text("Errors applied").first.wait_for(timeout=10_000)
    from playwright.sync_api import expect

    expect(noise).to_have_value("2", timeout=10_000)
    noise.fill("1")
    noise.press("Tab")
    page.get_by_role("button", name="Apply errors (resets the run)").click()
    page.get_by_text(re.compile("noise x2")).first.wait_for(state="detached", timeout=10_000)
    page.get_by_role("button", name="Apply errors (resets the run)", exact=True).wait_for(
        timeout=10_000
    )
