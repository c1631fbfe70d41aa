"""The web twin in a real browser (Playwright driving Debian's Chromium) against a real server."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from planner.courses import semicircle
from planner.mandrels import as_trimesh, builtin_mandrel
from planner.trajectory_io import save_csv
from tests.browser import SCREENSHOTS, apply_course_length, upload_input, wait_note, watch_notes
from twin.control.registry import METHODS

pytestmark = pytest.mark.browser


@pytest.fixture
def viewport() -> dict[str, int]:
    """This file's window [px]."""
    return {"width": 1100, "height": 760}


def _reset(page: Any) -> None:
    page.get_by_role("button", name="Reset", exact=True).click()
    page.get_by_text(re.compile(r"status: ready")).wait_for(timeout=90_000)


def _status(page: Any) -> str:
    return str(page.get_by_text(re.compile(r"^status:")).first.inner_text())


def _plotted(page: Any) -> int:
    m = re.search(r"plotted samples: (\d+)", _status(page))
    return int(m.group(1)) if m else 0


def _choose(page: Any, current: str, option: str, tries: int = 4) -> None:
    """Pick ``option`` in the dropdown now showing ``current``; opened again when a server
    update closed its list before the option showed."""
    for attempt in range(tries):
        page.locator(f"input[value='{current}']").first.click()
        try:
            page.get_by_role("option", name=option, exact=True).click(timeout=5_000)
            return
        except Exception:
            if attempt == tries - 1:
                raise


def test_run_starts_the_simulation_and_a_second_page_sees_it(
    page: Any, open_page: Callable[..., Any], app_url: str
) -> None:
    """Run on one page: the plots fill and sim time advances; a page opened mid-run (paused, so
    that a slow machine cannot finish the run first) shows the same run, and sees it go on when
    the first page resumes it."""
    _reset(page)
    page.get_by_role("button", name="Run", exact=True).click()
    page.wait_for_function(
        "() => /plotted samples: ([3-9]\\d|\\d{3,})/.test(document.body.innerText)",
        timeout=60_000,
    )
    assert "running" in _status(page)
    page.get_by_role("button", name="Pause", exact=True).click()
    page.get_by_text(re.compile(r"status: paused")).wait_for(timeout=30_000)
    paused = re.search(r"paused at t = [\d.]+ s", _status(page))
    assert paused is not None
    second = open_page(app_url, viewport={"width": 900, "height": 600}, ready=None)
    second.get_by_text(re.compile(re.escape(paused.group(0)))).wait_for(timeout=60_000)
    n1, n2 = _plotted(page), _plotted(second)
    assert n1 > 30 and n2 == n1
    page.get_by_role("button", name="Run", exact=True).click()
    second.get_by_text(re.compile(r"status: (running|finished)")).wait_for(timeout=60_000)
    second.wait_for_function(
        f"() => (m => m && +m[1] > {n1})(/plotted samples: (\\d+)/.exec(document.body.innerText))",
        timeout=60_000,
    )
    SCREENSHOTS.mkdir(exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "running.png"))
    second.screenshot(path=str(SCREENSHOTS / "second_page.png"))


def test_good_and_bad_trajectory_uploads(page: Any, tmp_path: Path) -> None:
    """A bad CSV gives a notification with line and column and keeps the course; a good one loads;
    a long name is cut in the scenario line without losing the mandrel's name, and the uploaded
    course runs to its results."""
    _reset(page)
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n0,60,0,255,0,0,0\n1,61,oops,255,0,0,0\n"
    )
    upload_input(page, "Upload trajectory").set_input_files(str(bad))
    page.get_by_text("Trajectory refused").wait_for(timeout=30_000)
    page.get_by_text(
        re.compile(r"bad.csv, line 3, column 3 \(y_mm\): 'oops' is not a number")
    ).wait_for(timeout=10_000)
    assert page.get_by_text(re.compile(r"course: semicircle on d_prism")).count() == 1
    page.screenshot(path=str(SCREENSHOTS / "bad_upload.png"))
    good = tmp_path / "my_course.csv"
    save_csv(semicircle(height=0.25), good)
    watch_notes(page)  # its "planning..." notice goes with the plan, possibly between two looks
    upload_input(page, "Upload trajectory").set_input_files(str(good))
    wait_note(page, r"^my_course\.csv: \d+ samples, [\d.]+ s, on the mandrel now loaded", 30_000)
    # The course label sits in a collapsed folder: wait for it in the DOM, not on screen.
    page.get_by_text(re.compile(r"course: my_course.csv on d_prism \(23")).wait_for(
        state="attached", timeout=60_000
    )
    page.get_by_text(re.compile(r"status: ready")).wait_for(timeout=90_000)
    # A long file name is cut in the scenario line, and the mandrel's name still shows after it.
    long = tmp_path / f"course_{'0123456789' * 8}.csv"
    save_csv(semicircle(height=0.25), long)
    upload_input(page, "Upload trajectory").set_input_files(str(long))
    page.get_by_text(
        re.compile(r"^Scenario: .*; course course_0123456789\S*… on d_prism \(up to 20 mm/s\)")
    ).wait_for(state="attached", timeout=60_000)
    # The uploaded course runs to the end and its results name it.
    page.get_by_text("Course and mandrel", exact=True).first.click()
    apply_course_length(page, 2)
    _choose(page, "real time", "as fast as possible")
    page.get_by_text(re.compile(r"status: ready")).wait_for(timeout=60_000)
    page.get_by_role("button", name="Run", exact=True).click()
    page.get_by_text(re.compile(r"status: finished")).wait_for(timeout=120_000)
    page.get_by_text(
        re.compile(r"^Course: course_0123456789\S* on d_prism, cut after 2\.0 s")
    ).wait_for(state="attached", timeout=20_000)
    page.get_by_text("PBLF MAE", exact=True).first.wait_for(state="attached", timeout=10_000)
    apply_course_length(page, 0)
    _choose(page, "as fast as possible", "real time")


def test_compare_produces_a_results_table_with_every_method(page: Any) -> None:
    """Compare at full speed runs every method side by side (on the course's first 5 s) and ends
    with their results table; meanwhile the single-method plots name the method they show."""
    _reset(page)
    page.get_by_text("Course and mandrel", exact=True).first.click()
    apply_course_length(page, 5)
    _choose(page, "PBLF", "Compare all methods")
    _choose(page, "real time", "as fast as possible")
    page.get_by_text(re.compile(r"status: ready")).wait_for(timeout=60_000)
    page.get_by_role("button", name="Run", exact=True).click()
    page.get_by_text(re.compile(r"status: finished")).wait_for(timeout=240_000)
    for m in METHODS.values():
        page.get_by_text(f"{m.label} MAE", exact=True).first.wait_for(timeout=10_000)
    page.get_by_text("Reduction against Non-C", exact=False).first.wait_for(timeout=10_000)
    # The single-method plots say whose they are (Shown in Compare: PBLF), and stop saying it
    # once a single method is chosen again.
    whose = page.get_by_text("relative position error [mm], PBLF", exact=True).first
    whose.wait_for(state="attached", timeout=10_000)
    page.screenshot(path=str(SCREENSHOTS / "compare_results.png"), full_page=True)
    _choose(page, "Compare all methods", "PBLF")
    page.get_by_text("relative position error [mm]", exact=True).first.wait_for(
        state="attached", timeout=20_000
    )
    whose.wait_for(state="detached", timeout=20_000)


def test_an_uploaded_mandrel_stays_in_the_dropdown_after_another_is_chosen(
    page: Any, tmp_path: Path
) -> None:
    """Upload a mandrel (the D-prism's own mesh, in mm): the course is kept on it; choose the
    built-in d_prism, then the upload again from the Mandrel dropdown: it is mounted again, with
    no second upload."""
    from twin.model.cell import nominal_cell

    mesh = as_trimesh(builtin_mandrel("d_prism", nominal_cell()).mesh).copy()
    mesh.apply_scale(1e3)  # metres -> the dropdown's default mm
    part = tmp_path / "my_part.stl"
    mesh.export(part)
    page.get_by_text("Course and mandrel", exact=True).first.click()
    upload_input(page, "Upload mandrel").set_input_files(str(part))
    page.get_by_text(re.compile(r"^my_part\.stl: \d+ triangles; the course .* is kept")).wait_for(
        timeout=30_000
    )
    page.get_by_text(re.compile(r"status: ready.*: .* on my_part\.stl")).wait_for(timeout=120_000)
    _choose(page, "loaded: my_part.stl", "d_prism")
    page.get_by_text(re.compile(r"status: ready.*: .* on d_prism")).wait_for(timeout=120_000)
    _choose(page, "d_prism", "loaded: my_part.stl")
    page.get_by_text(re.compile(r"^my_part\.stl \(uploaded earlier\): the course")).wait_for(
        timeout=20_000
    )
    page.get_by_text(re.compile(r"status: ready.*: .* on my_part\.stl")).wait_for(timeout=120_000)
    _choose(page, "loaded: my_part.stl", "d_prism")
    page.get_by_text(re.compile(r"status: ready.*: .* on d_prism")).wait_for(timeout=120_000)


def test_bad_mandrel_upload_keeps_the_scenario(page: Any, tmp_path: Path) -> None:
    """A garbage STL gives a notification naming the file and the mandrel on the chuck stays."""
    bad = tmp_path / "part.stl"
    bad.write_bytes(b"solid nothing\nendsolid nothing\n")
    upload_input(page, "Upload mandrel").set_input_files(str(bad))
    page.get_by_text("Mandrel refused").wait_for(timeout=30_000)
    page.get_by_text(re.compile(r"part.stl: no triangles in the file")).wait_for(timeout=10_000)
    assert page.get_by_text(re.compile(r"course: .* on d_prism")).count() == 1
