"""Wrong states of the page found in a pass through it (Chromium), one test each: what the page
said or showed, and what it must say or show instead."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from tests.browser import (
    choose,
    click_until,
    field,
    open_folder,
    upload_input,
    wait_note,
    wait_planned,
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


def _type(page: Any, label_start: str, value: str) -> None:
    box = field(page, label_start)
    box.fill(value)
    box.press("Tab")


def _apply_speed(page: Any, speed: str, planned: bool = True) -> None:
    """Apply a course speed (the Course and mandrel folder open) and wait for its plan: with
    ``planned`` one this server has not made yet (a course planned once is kept, and comes back at
    once), whose planning the page shows first."""
    watch_status(page)
    _type(page, "Course speed [mm/s]", speed)
    apply = page.get_by_role("button", name=re.compile(r"^Apply speed.*not applied yet"))
    apply.wait_for(timeout=10_000)  # the label settled: the click lands on the button
    apply.click()
    page.get_by_text(re.compile(rf"\(up to {speed} mm/s\)")).first.wait_for(timeout=10_000)
    if planned:
        wait_planned(page)
    wait_status(page, r"ready: ")


def _apply_latency(page: Any, ms: int) -> None:
    """Apply a measurement latency in the Timing folder (open)."""
    _type(page, "Measurement latency [ms]", str(ms))
    page.get_by_role("button", name=re.compile(r"^Apply timing \(resets the run\)")).click()
    page.get_by_text(re.compile(rf": latency {ms} ms")).first.wait_for(timeout=10_000)
    wait_status(page, "ready: ", timeout=30_000)


def _cylinder(tmp_path: Path) -> Path:
    """cyl.stl: a cylinder (mm) on which the built-in courses collide."""
    import trimesh

    path = tmp_path / "cyl.stl"
    trimesh.creation.cylinder(radius=100.0, height=450.0, sections=64).export(path)
    return path


def _upload_cylinder(page: Any, tmp_path: Path) -> None:
    """Upload cyl.stl in the Course and mandrel folder (open) and wait for its plan."""
    upload_input(page, "Upload mandrel").set_input_files(str(_cylinder(tmp_path)))
    wait_status(page, r"ready: .* on cyl\.stl.*plan NOT feasible", timeout=120_000)


def _visible(page: Any, text: str | re.Pattern[str]) -> bool:
    loc = page.get_by_text(text)
    return any(loc.nth(i).is_visible() for i in range(loc.count()))


def test_a_refused_upload_shows_the_refusal_alone(page: Any, tmp_path: Path) -> None:
    """A trajectory file that is refused shows 'Trajectory refused', not viser's 'File uploaded
    successfully.' beside it."""
    open_folder(page, "Course and mandrel")
    bad = tmp_path / "bad.csv"
    bad.write_text("this is not a course\n1,2\n")
    upload_input(page, "Upload trajectory").set_input_files(str(bad))
    page.get_by_text("Trajectory refused").first.wait_for(timeout=10_000)
    page.get_by_text("File uploaded successfully.").first.wait_for(state="hidden", timeout=1_500)
    page.wait_for_timeout(500)
    assert not _visible(page, "File uploaded successfully.")


def test_a_run_warning_goes_when_the_timing_that_caused_it_is_changed(page: Any) -> None:
    """Run warns of PBLF's loop at 60 ms of latency; once 30 ms is applied the warning goes from
    the page (it stayed up to 30 s, naming a latency no longer set)."""
    open_folder(page, "Timing")
    _apply_latency(page, 60)
    page.get_by_role("button", name="Run", exact=True).click()
    warning = page.get_by_text(re.compile(r"UNSTABLE with 60 ms of latency")).first
    warning.wait_for(timeout=10_000)
    # The Run button says that a second click runs anyway; it is Run again once the cause goes.
    page.get_by_role("button", name="Run anyway (see the warning)", exact=True).wait_for(
        timeout=5_000
    )
    _apply_latency(page, 30)
    warning.wait_for(state="hidden", timeout=5_000)
    page.get_by_role("button", name="Run", exact=True).wait_for(timeout=5_000)
    assert "running" not in _status(page)
    choose(page, "Profile", "cell")
    page.get_by_role("button", name=re.compile(r"^Apply timing \(resets the run\)")).click()
    page.get_by_text(re.compile(r"^cell: latency 30")).first.wait_for(timeout=10_000)
    open_folder(page, "Timing")


def test_the_run_warning_shows_its_whole_instruction(page: Any) -> None:
    """A plan NOT feasible and, in Compare, three loops UNSTABLE at 60 ms: the Run warning names
    them and ends with its whole instruction (it was cut at 'it will oscillate. Click')."""
    open_folder(page, "Course and mandrel")
    choose(page, "Mandrel", "y_shape")
    wait_status(page, r"ready: semicircle on y_shape.*plan NOT feasible")
    choose(page, "Method", "Compare all methods")
    wait_status(page, r"ready")
    open_folder(page, "Timing")
    _apply_latency(page, 60)
    warning = page.get_by_text(re.compile(r"^The plan is NOT feasible "))
    click_until(page, page.get_by_role("button", name="Run", exact=True), warning, timeout=15_000)
    warning.first.wait_for(timeout=5_000)
    text = warning.first.inner_text()
    assert re.search(r" it will oscillate\. Click Run anyway within 15 s to run it\.$", text), text
    choose(page, "Profile", "cell")
    page.get_by_role("button", name=re.compile(r"^Apply timing \(resets the run\)")).click()
    page.get_by_text(re.compile(r"^cell: latency 30")).first.wait_for(timeout=10_000)
    open_folder(page, "Timing")
    choose(page, "Method", "PBLF")
    choose(page, "Mandrel", "d_prism")
    wait_status(page, r"ready: semicircle on d_prism")
    open_folder(page, "Course and mandrel")


def _legend_t(page: Any, title: str, at: float) -> float:
    """The time the plot titled ``title`` shows in its legend with the mouse at ``at`` of its
    width (uPlot's cursor takes the sample nearest in x)."""
    over = page.locator(f"xpath=//*[text()='{title}']/following::*[contains(@class,'u-over')][1]")
    over.scroll_into_view_if_needed()
    box = over.bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + at * box["width"], box["y"] + 0.5 * box["height"])
    page.wait_for_timeout(300)
    legend = page.locator(
        f"xpath=//*[text()='{title}']/following::*[contains(@class,'u-legend')][1]"
        "//*[contains(@class,'u-value')]"
    ).first
    return float(legend.inner_text())


def test_the_plan_preview_axis_slider_and_status_agree_and_reset_goes_back(page: Any) -> None:
    """The plan preview's time axis spans the plan after re-plans made while it was closed (the
    middle of the plot is near the middle of the plan, not past its end); played to its end, the
    slider and the status name the same sample; Reset puts the slider back at 0."""
    open_folder(page, "Course and mandrel")
    for speed in ("13", "17"):  # new plans while the folder is closed
        _apply_speed(page, speed)
    open_folder(page, "Course and mandrel")
    open_folder(page, "Plan preview")
    label = "//*[text()='Plan sample (poses the cell)']"
    slider = page.locator(f"xpath={label}/following::input[not(@type='hidden')][1]")
    slider.wait_for(timeout=10_000)
    title = "stage plan theta_d [deg]"
    t_end = _legend_t(page, title, 0.995)
    t_mid = _legend_t(page, title, 0.5)
    assert t_end > 10 and 0.3 * t_end < t_mid < 0.7 * t_end, (t_mid, t_end)
    thumb = page.locator(f"xpath={label}/following::*[@role='slider'][1]")
    last = int(float(thumb.get_attribute("aria-valuemax") or 0))
    assert last > 100, last
    slider.fill(str(last - 8))
    slider.press("Tab")
    wait_status(page, rf"plan preview: sample {last - 8}, ", timeout=10_000)
    page.get_by_role("button", name="Play the plan from this sample (real time)").click()
    # 8 samples at 30 ms, and the page's 10 Hz updates; a slow page takes longer.
    wait_status(page, rf"plan preview: sample {last}, ", timeout=10_000)
    page.wait_for_timeout(500)  # and it stays at the last sample
    shown = re.search(r"plan preview: sample (\d+),", _status(page))
    assert shown is not None, _status(page)
    assert int(shown.group(1)) == last == int(float(slider.input_value())), (
        shown.group(1),
        slider.input_value(),
        last,
    )
    page.get_by_role("button", name="Reset", exact=True).click()
    wait_status(page, "ready: ", timeout=30_000)
    from playwright.sync_api import expect

    expect(thumb).to_have_attribute("aria-valuenow", "0", timeout=5_000)
    assert float(slider.input_value()) == 0, slider.input_value()
    open_folder(page, "Course and mandrel")
    _apply_speed(page, "20", planned=False)  # the default speed, planned at the start
    open_folder(page, "Course and mandrel")
    open_folder(page, "Plan preview")


def test_a_speed_applied_on_an_uploaded_mandrel_keeps_it(page: Any, tmp_path: Path) -> None:
    """Course speed 13 mm/s applied with cyl.stl mounted re-plans the course on cyl.stl (it
    silently went back to a built-in mandrel)."""
    open_folder(page, "Course and mandrel")
    _upload_cylinder(page, tmp_path)
    page.locator("input[value='loaded: cyl.stl']").first.wait_for(timeout=10_000)
    _apply_speed(page, "14")
    assert re.search(r"ready: semicircle on cyl\.stl", _status(page)), _status(page)
    page.locator("input[value='loaded: cyl.stl']").first.wait_for(timeout=10_000)
    _apply_speed(page, "20", planned=False)  # planned at the upload
    open_folder(page, "Course and mandrel")


def test_run_waits_for_the_new_course_when_the_old_plan_was_not_feasible(
    page: Any, tmp_path: Path
) -> None:
    """With a plan NOT feasible loaded, Run clicked while the course of a speed just applied is
    planned waits for the new course (it warned of the old plan while the new one was made) and no Run warning shows
    once the new plan is ready."""
    open_folder(page, "Course and mandrel")
    _upload_cylinder(page, tmp_path)
    watch_status(page)  # the planning status may pass between two looks
    _type(page, "Course speed [mm/s]", "15")  # a course this server has not planned
    apply = page.get_by_role("button", name=re.compile(r"^Apply speed.*not applied yet"))
    apply.wait_for(timeout=10_000)  # the label settled: the click lands on the button
    apply.click()
    # Run once the re-plan began: clicked before the server took the Apply, it judged the old
    # plan, as it should (a fresh-clone run failed so).
    wait_seen_status(page, r"planning")
    page.get_by_role("button", name="Run", exact=True).click()
    wait_seen_status(page, r"planning.*Run waits for the new course")
    assert not _visible(page, re.compile(r"The plan is NOT feasible"))
    wait_status(page, r"ready: ")
    page.wait_for_timeout(500)
    assert not _visible(page, re.compile(r"The plan is NOT feasible"))
    assert not _status(page).startswith("status: running"), _status(page)
    _apply_speed(page, "20", planned=False)  # planned at the upload
    open_folder(page, "Course and mandrel")


def test_a_cut_course_stays_when_a_built_in_mandrel_is_chosen(page: Any, tmp_path: Path) -> None:
    """A course cut from cyl.stl stays in the Trajectory list when d_prism is chosen (the change
    of course said), and choosing it there plans it on cyl.stl again; choosing cyl.stl again says
    that its cut course is in that list."""
    open_folder(page, "Course and mandrel")
    _upload_cylinder(page, tmp_path)
    page.get_by_role("button", name="Cut a course from the mandrel").click()
    cut = r"section cut through \(0, 0, 255\) mm"
    wait_status(page, rf"ready: {cut} on cyl\.stl")
    watch_notes(page)
    choose(page, "Mandrel", "d_prism")
    wait_note(page, r"semicircle.*section cut through \(0, 0, 255\) mm.*stays in the Trajectory")
    wait_status(page, r"ready: semicircle on d_prism")
    choose(page, "Trajectory", "loaded: section cut through (0, 0, 255) mm")
    wait_status(page, rf"ready: {cut} on cyl\.stl")  # planned at the cut: kept
    page.locator("input[value='loaded: cyl.stl']").first.wait_for(timeout=10_000)
    choose(page, "Mandrel", "d_prism")
    wait_status(page, r"ready: semicircle on d_prism")
    watch_notes(page)  # a kept plan may take the notice down before a look finds it
    choose(page, "Mandrel", "loaded: cyl.stl")
    wait_note(page, rf"cyl\.stl \(uploaded earlier\): .*Its course {cut} is in the Trajectory list")
    wait_status(page, r"ready: semicircle on cyl\.stl")
    choose(page, "Mandrel", "d_prism")
    wait_status(page, r"ready: semicircle on d_prism")
