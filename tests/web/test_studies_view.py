"""The Studies folder: a study's results folder opens on the page with its numbers and plots; a
folder that is not one gives a clear message and the open study stays."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.browser import CHROMIUM, CHROMIUM_ARGS, app_server, require_chromium
from twin.study.results import read_results, write_results
from twin.study.runs import METRIC_COLUMNS, failed_row
from twin.study.spec import load_study, study_tasks
from twin.study.store import ResultStore
from twin.web.studies_view import study_markdown


def _results(tmp_path: Path) -> Path:
    """A results folder written by the study's own writer from stored rows (made-up numbers: the
    view is under test, not the loop)."""
    study = tmp_path / "<b>bold.toml"  # a legal file name with markup in it
    study.write_text(
        '[base]\nmethods = ["pblf", "pblf_ff"]\n[grid]\nlatency_ms = [0, 30]\n'
        'calib_error = ["0,0,0", "12,0,0"]\n'
    )
    spec = load_study(study)
    points, tasks = study_tasks(spec)
    store = ResultStore(tmp_path / "out" / "runs")
    for i, t in enumerate(tasks):
        row = failed_row("ok")
        scale = 5.0 if t.method == "pblf" else 0.2
        row |= dict.fromkeys(METRIC_COLUMNS, scale * (1 + i / 10))
        row |= {"sim_s": 7.0, "wall_s": 0.5}
        store.put(t.key, row)
    write_results(spec, points, tasks, store, tmp_path / "out", {"engine": "test", "wall_s": 1})
    return tmp_path / "out"


def test_the_summary_gives_each_methods_mean_and_worst(tmp_path: Path) -> None:
    """Mean and worst position RMSE per method, with the method's label."""
    doc, rows = read_results(_results(tmp_path))
    text = study_markdown(doc, rows)
    assert "4 point(s), 8 run(s), 8 finished, 0 failed" in text
    assert "| PBLF | 4 |" in text and "| PBLF-FF | 4 |" in text
    pblf = next(ln for ln in text.splitlines() if ln.startswith("| PBLF |"))
    assert "| 6.5 | 8 | 3 |" in pblf  # 5 x (1.0, 1.2, 1.4, 1.6): mean 6.5, worst 8 at point 3


@pytest.mark.browser
def test_a_study_opens_on_the_page_and_a_wrong_folder_is_refused(tmp_path: Path) -> None:
    """Give the folder, Open: the summary and the first plot appear; then a folder without a
    study: a red notification, and the summary of the open study stays."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    out = _results(tmp_path)
    with app_server() as (url, _proc), sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto(url)
            page.get_by_text(re.compile(r"^status: ")).first.wait_for(timeout=60_000)
            page.get_by_text("Studies", exact=True).first.click()
            # viser's text inputs are not tied to their label (its for= names another id): the
            # first input after the label.
            field = page.locator("xpath=//label[text()='Results folder']/following::input[1]")
            field.fill(str(out))
            field.press("Enter")
            page.get_by_role("button", name="Open the study").click()
            page.get_by_text(re.compile(r"4 point\(s\), 8 run\(s\)")).first.wait_for(timeout=20_000)
            page.get_by_text("Study opened").first.wait_for(timeout=10_000)
            page.locator("img[src^='blob:'], img[src^='data:']").first.wait_for(timeout=20_000)
            # The study file's name with markup in it shows as text, never as HTML.
            assert page.locator("b", has_text="bold").count() == 0
            page.get_by_text("<b>bold.toml").first.wait_for(timeout=5_000)
            field.fill(str(tmp_path))
            field.press("Enter")
            page.get_by_role("button", name="Open the study").click()
            page.get_by_text("Study not opened").first.wait_for(timeout=10_000)
            assert page.get_by_text(re.compile(r"4 point\(s\), 8 run\(s\)")).first.is_visible()
        finally:
            browser.close()
