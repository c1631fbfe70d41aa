"""Load gains on the page (Chromium): a tuning's gains.json sets every gain, shows its values and
verdict and runs with them; a bad gains file is refused with the field and the range, and the
gains in use stay."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.browser import upload_input

pytestmark = pytest.mark.browser

TUNED = {"k_p1": 0.2456, "k_p2": 0.1634, "k_s1": 0.6096, "k_s2": 0.1778, "lam": 0.1935}


def test_a_gains_file_loads_and_runs_and_a_bad_one_is_refused(
    open_page: Callable[..., Any], app_url: str, tmp_path: Path
) -> None:
    """Upload gains.json: a notification names the file, its method and the verdicts on the
    page's timing, the k_s1 field shows 0.6096, the scenario line names the file; a file tuned for
    PBLF-FF says the method in use differs; the other page is told of gains applied and a method
    chosen; a PBLF run finishes; then k_s1 = 5: refused, and a
    k_s1 typed but not applied gives way to the one in use; gains loaded during a run say the run
    was stopped."""
    good = tmp_path / "gains.json"
    good.write_text(json.dumps({"schema": 1, "method": "pblf", "gains": TUNED}, indent=1))
    other = tmp_path / "ff_gains.json"
    other.write_text(json.dumps({"method": "pblf_ff", "gains": {**TUNED, "k_s1": 0.5}}))
    bad = tmp_path / "bad_gains.json"
    bad.write_text('{\n "gains": {\n  "k_s1": 5\n }\n}\n')
    ready = re.compile(r"^status: ready")
    page = open_page(app_url, ready=ready)
    second = open_page(app_url, ready=ready)
    page.get_by_text("Gains", exact=True).first.click()
    upload_input(page, "Load gains").set_input_files(str(good))
    page.get_by_text(re.compile("^Gains loaded")).first.wait_for(timeout=20_000)
    # At once (a green notice closes after 6 s): the file, its method, and the delay check on
    # the page's timing, in plain words.
    page.get_by_text(
        re.compile(
            r"^gains\.json: tuned for PBLF\. With the cell timing \(30 ms latency.*: "
            r"PBLF (stable|UNSTABLE) \((stable only )?up to \d+ ms of latency\); PBLF-FF "
        )
    ).first.wait_for(timeout=5_000)
    # The whole notice is on the screen, its title too (it listed the nine gains and ran out of
    # the page's top).
    note = page.locator(".mantine-Notification-root").filter(has_text="Gains loaded").first
    box = note.bounding_box()
    assert box is not None and box["y"] >= 0, box
    assert box["y"] + box["height"] <= page.viewport_size["height"], box
    # The other page is told (the gain fields are shared) and shows no upload progress.
    second.get_by_text("Gains loaded on another page").first.wait_for(timeout=20_000)
    second.get_by_text("gains.json: the gain fields show its gains").first.wait_for(timeout=5_000)
    assert second.get_by_text("Uploading").count() == 0
    k_s1 = page.get_by_label(re.compile(r"^k_s1")).first
    assert abs(float(k_s1.input_value()) - 0.6096) < 1e-9
    page.get_by_text(re.compile(r"gains from gains\.json; ")).first.wait_for(
        state="attached", timeout=10_000
    )
    # The preset dropdown names the file, not "edited".
    page.locator("input[value='file: gains.json']").first.wait_for(timeout=10_000)
    # Gains applied on one page are news on the other, and so is the method chosen.
    page.get_by_role("button", name="Apply gains (resets the run)").click()
    second.get_by_text("Gains applied on another page").first.wait_for(timeout=20_000)
    page.locator("input[value='PBLF']").first.click()
    page.get_by_role("option", name="Non-C", exact=True).click()
    second.get_by_text("Non-C runs next").first.wait_for(timeout=20_000)
    page.locator("input[value='Non-C']").first.click()
    page.get_by_role("option", name="PBLF", exact=True).click()
    second.get_by_text("PBLF runs next").first.wait_for(timeout=20_000)
    second.close()
    # Gains tuned for another method than the one in use: the notification says so.
    upload_input(page, "Load gains").set_input_files(str(other))
    page.get_by_text(
        re.compile(r"^ff_gains\.json: tuned for PBLF-FF, but the method in use is PBLF")
    ).first.wait_for(timeout=20_000)
    page.get_by_text(re.compile(r"gains from ff_gains\.json; ")).first.wait_for(
        state="attached", timeout=10_000
    )
    upload_input(page, "Load gains").set_input_files(str(good))
    page.get_by_text(re.compile(r"gains from gains\.json; ")).first.wait_for(
        state="attached", timeout=10_000
    )
    page.locator("input[value='real time']").first.click()
    page.get_by_role("option", name="as fast as possible", exact=True).click()
    page.get_by_role("button", name="Run", exact=True).click()
    page.get_by_text(re.compile(r"^status: finished")).first.wait_for(timeout=120_000)
    # A gain typed but not applied, then a bad file: the fields show the gains in use.
    k_s1.fill("0.9")
    k_s1.press("Tab")
    # The stability text judges the typed gains and says they are not in use yet.
    page.get_by_text(re.compile(r"^The gains typed, not applied yet")).first.wait_for(
        timeout=10_000
    )
    page.locator("input[value='edited']").first.wait_for(timeout=10_000)
    # Choosing the file's entry again puts its gains back in the fields.
    page.locator("input[value='edited']").first.click()
    page.get_by_role("option", name="file: gains.json", exact=True).click()
    page.wait_for_function(
        "e => Math.abs(parseFloat(e.value) - 0.6096) < 1e-9", arg=k_s1.element_handle()
    )
    k_s1.fill("0.9")
    k_s1.press("Tab")
    page.locator("input[value='edited']").first.wait_for(timeout=10_000)
    upload_input(page, "Load gains").set_input_files(str(bad))
    page.get_by_text("Gains refused").first.wait_for(timeout=20_000)
    page.get_by_text(
        re.compile(
            r"bad_gains.json, line 3, field gains.k_s1: 5 is not in \[0, 2\].*"
            r"the gains in use stay as they were, and the fields show them"
        )
    ).first.wait_for(timeout=5_000)
    assert abs(float(k_s1.input_value()) - 0.6096) < 1e-9
    # Gains loaded mid-run: the notification and the status say the run was stopped.
    page.locator("input[value='as fast as possible']").first.click()
    page.get_by_role("option", name="real time", exact=True).click()
    page.get_by_role("button", name="Run", exact=True).click()
    page.get_by_text(re.compile(r"^status: running")).first.wait_for(timeout=30_000)
    upload_input(page, "Load gains").set_input_files(str(other))
    page.get_by_text(
        re.compile(r"^ff_gains\.json: the run in progress was stopped \(Run starts it again")
    ).first.wait_for(timeout=20_000)
    page.get_by_text(
        re.compile(
            r"^status: ready \(gains loaded: the run was stopped, its plots and results cleared\): "
        )
    ).first.wait_for(timeout=10_000)
