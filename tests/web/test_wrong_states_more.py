"""More wrong states of the page found in a pass through it (Chromium), one test each: what the
page said or showed, and what it must say or show instead."""

from __future__ import annotations

from typing import Any

import pytest

from tests.browser import apply_course_length, wait_status

pytestmark = pytest.mark.browser


@pytest.fixture
def viewport() -> dict[str, int]:
    """This file's window [px] (the tests' usual one)."""
    return {"width": 1200, "height": 860}


def _choose(page: Any, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).first.click()
    page.get_by_role("option", name=option, exact=True).click()


def _open(page: Any, folder: str) -> None:
    page.get_by_text(folder, exact=True).first.click()


def _run_to_the_end(page: Any, method: str, seconds: float) -> None:
    """Run method (a Method label) at full speed on the course cut after seconds, to its end."""
    _open(page, "Course and mandrel")
    apply_course_length(page, seconds)
    _open(page, "Course and mandrel")
    _choose(page, "Method", method)
    wait_status(page, "ready")
    _choose(page, "Speed", "as fast as possible")
    page.get_by_role("button", name="Run", exact=True).click()
    wait_status(page, "finished", timeout=300_000)
    page.wait_for_timeout(1_500)  # the last snapshots reach the page


def _back_to_the_start(page: Any) -> None:
    """The module's page as the next test expects it: PBLF, the whole course, real time."""
    _choose(page, "Method", "PBLF")
    _choose(page, "Speed", "real time")
    _open(page, "Course and mandrel")
    apply_course_length(page, 0)
    _open(page, "Course and mandrel")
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
