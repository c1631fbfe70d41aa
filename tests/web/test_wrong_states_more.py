"""More wrong states of the page found in a pass through it (Chromium), one test each: what the
page said or showed, and what it must say or show instead."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.browser import apply_course_length, choose, open_folder, wait_status

pytestmark = pytest.mark.browser


@pytest.fixture
def viewport() -> dict[str, int]:
    """This file's window [px] (the tests' usual one)."""
    return {"width": 1200, "height": 860}


def _run_to_the_end(page: Any, method: str, seconds: float) -> None:
    """Run method (a Method label) at full speed on the course cut after seconds, to its end."""
    open_folder(page, "Course and mandrel")
    apply_course_length(page, seconds)
    open_folder(page, "Course and mandrel")
    choose(page, "Method", method)
    wait_status(page, "ready")
    choose(page, "Speed", "as fast as possible")
    page.get_by_role("button", name="Run", exact=True).click()
    wait_status(page, "finished", timeout=300_000)
    page.wait_for_timeout(1_500)  # the last snapshots reach the page


def _back_to_the_start(page: Any) -> None:
    """The module's page as the next test expects it: PBLF, the whole course, real time."""
    choose(page, "Method", "PBLF")
    choose(page, "Speed", "real time")
    open_folder(page, "Course and mandrel")
    apply_course_length(page, 0)
    open_folder(page, "Course and mandrel")
    wait_status(page, "ready: ")


_SCALES_JS = """title => {
  for (const el of document.querySelectorAll('.uplot')) {
    const t = el.querySelector('.u-title');
    if (!t || t.innerText !== title) continue;
    for (let node = el; node; node = node.parentElement) {
      const key = Object.keys(node).find(k => k.startsWith('__reactFiber'));
      for (let f = key ? node[key] : null; f; f = f.return) {
        const p = f.memoizedProps;
        if (p && p.options && p.options.scales) return p.options.scales;
      }
    }
  }
  return null;
}"""
"""The scales of a plot (by its title) as the page's uPlot was given them (viser's React props)."""


def _cramped(table: Any) -> list[str]:
    """What is cramped in a table: each body cell (a method's name, a number) that breaks over
    lines, each pair of neighbouring cells whose texts come closer than 8 px (a header, a
    quantity's name with its unit, may break between its words)."""
    return list(
        table.evaluate(
            """t => {
      const out = [];
      for (const row of t.tBodies[0].rows) {
        let last = null;
        for (const c of row.cells) {
          const r = document.createRange();
          r.selectNodeContents(c);
          const box = r.getBoundingClientRect();
          if (r.getClientRects().length > 1) out.push('breaks: ' + c.innerText);
          if (last && box.left - last.right < 8) out.push('close: ' + c.innerText);
          last = box;
        }
      }
      return out; }"""
        )
    )


def test_compare_s_norm_axis_starts_at_0_and_its_tow_table_reads(page: Any) -> None:
    """After a Compare run the norm plot's y axis starts at 0 (it went down to -10 or -20), and
    in the tables of the tow as laid each method's name and number stays on one line, 8 px or
    more from its neighbours."""
    _run_to_the_end(page, "Compare all methods", 3)
    scales = page.evaluate(_SCALES_JS, "Compare: |relative position error| [mm]")
    assert scales is not None
    assert scales["y"]["range"][0] == 0, scales
    for quantity in ("within tolerance", "fiber angle max"):
        table = page.locator("table").filter(has_text=quantity).first
        table.scroll_into_view_if_needed()
        assert _cramped(table) == [], quantity
    _back_to_the_start(page)


def _canvas_shot(page: Any) -> np.ndarray:
    """The scene left of the panel, as RGB pixels."""
    import io

    from PIL import Image

    png = page.screenshot(clip={"x": 0, "y": 150, "width": 780, "height": 700})
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def test_the_laid_ribbon_shows_from_the_default_camera(page: Any) -> None:
    """After a Non-C run (lifted off all along, within the fiber angle's tolerance), recolouring
    its tow from the normal deviation (red) to the fiber angle (green) changes at least 60 pixels
    of the default view: the ribbon is seen (it changed 2, hidden in the mandrel's surface)."""
    _run_to_the_end(page, "Non-C", 12)
    open_folder(page, "Run")  # the Tow and ply folder's field in view
    open_folder(page, "Tow and ply")
    choose(page, "Colour the tow by", "normal (lift-off +, into the part -)")
    page.wait_for_timeout(1_500)
    before = _canvas_shot(page)
    choose(page, "Colour the tow by", "fiber angle")
    page.wait_for_timeout(1_500)
    after = _canvas_shot(page)
    changed = int((np.abs(after - before).sum(axis=2) > 60).sum())
    choose(page, "Colour the tow by", "lateral")
    open_folder(page, "Tow and ply")
    open_folder(page, "Run")
    assert changed >= 60, changed
    _back_to_the_start(page)


_SCENE_JS = """() => {
  const root = document.getElementById('root');
  const stack = [root[Object.keys(root).find(k => k.startsWith('__reactContainer'))]];
  const seen = new Set();
  while (stack.length) {
    const f = stack.pop();
    if (!f || seen.has(f)) continue;
    seen.add(f);
    const v = f.memoizedProps && f.memoizedProps.value;
    if (v && v.useSceneTree) return Object.keys(v.useSceneTree.getAll());
    stack.push(f.child, f.sibling);
  }
  return null;
}"""
"""The names of the scene's nodes as the page holds them (viser's scene tree, from its React
context)."""


def _ghost_heads(page: Any) -> list[str]:
    """The Compare ghost heads in the page's scene (their node names)."""
    nodes = page.evaluate(_SCENE_JS)
    assert nodes is not None, "the page's scene tree was not found"
    return [n for n in nodes if n.startswith("/cell/ghost/")]


def test_the_plan_preview_takes_compare_s_ghost_heads_away(page: Any) -> None:
    """After a Compare run, the plan preview posed at a sample shows no ghost head of the last
    run (their labels stayed in the scene)."""
    _run_to_the_end(page, "Compare all methods", 2)
    assert len(_ghost_heads(page)) == 3, _ghost_heads(page)
    open_folder(page, "Plan preview")
    label = "//*[text()='Plan sample (poses the cell)']"
    slider = page.locator(f"xpath={label}/following::input[not(@type='hidden')][1]")
    slider.fill("120")
    slider.press("Tab")
    wait_status(page, r"plan preview: sample 120, ", timeout=10_000)
    deadline = time.monotonic() + 10.0  # the scene's update may reach a slow page later
    while (left := _ghost_heads(page)) and time.monotonic() < deadline:
        page.wait_for_timeout(200)
    open_folder(page, "Plan preview")
    page.get_by_role("button", name="Reset", exact=True).click()
    _back_to_the_start(page)
    assert left == []


def test_the_first_screen_names_every_method(page: Any) -> None:
    """The page as it opens names PBLF-FF, Non-C and SOTS beside PBLF in the Run folder, in view
    without opening the Method dropdown."""
    line = page.get_by_text(re.compile(r"PBLF-FF.*Non-C.*SOTS|Non-C.*SOTS.*PBLF-FF")).first
    assert line.is_visible()
    box = line.bounding_box()
    assert box is not None and box["y"] + box["height"] < 860, box
    run = page.get_by_role("button", name="Run", exact=True).bounding_box()
    assert run is not None and box["y"] < run["y"], (box, run)


def test_the_run_button_says_a_run_is_running(page: Any) -> None:
    """While a run runs the Run button says so and is disabled (Pause stops it); paused, it reads
    Run again and runs on."""
    page.get_by_role("button", name="Run", exact=True).click()
    wait_status(page, "running", timeout=10_000)
    running = page.get_by_role("button", name=re.compile(r"^Running"))
    running.wait_for(timeout=5_000)
    assert running.is_disabled()
    page.get_by_role("button", name="Pause", exact=True).click()
    wait_status(page, "paused", timeout=10_000)
    run = page.get_by_role("button", name="Run", exact=True)
    run.wait_for(timeout=5_000)
    assert run.is_enabled()
    page.get_by_role("button", name="Reset", exact=True).click()
    wait_status(page, "ready: ", timeout=30_000)


def test_the_scenario_line_and_summary_name_the_preset(page: Any) -> None:
    """The page's default scenario names paper-sim, the preset it is made from, and what differs
    from it (the timing), on the line under Run and in summary.json's preset."""
    line = page.get_by_text(re.compile(r"^Scenario: ")).first
    assert re.search(r"paper-sim.*timing", line.inner_text()), line.inner_text()
    _run_to_the_end(page, "PBLF", 1)
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Download summary.json").click()
    path = dl.value.path()
    assert path is not None
    summary = json.loads(Path(path).read_text(encoding="utf-8"))
    assert summary["scenario"]["preset"] == "paper-sim", summary["scenario"]["preset"]
    _back_to_the_start(page)
