"""twin/web/panel/words.py: how the scenario line names the preset a scenario comes from."""

from __future__ import annotations

from dataclasses import replace

from twin.run.scenario import Scenario
from twin.web.panel.words import preset_words
from twin.web.session import page_scenario


def test_the_page_s_scenario_names_its_preset_and_what_differs() -> None:
    """The page's first scenario is paper-sim except its timing; the preset's own
    scenario is named as it is; one without a preset is custom; a tow figure changed is named by
    its option."""
    assert page_scenario().preset == "paper-sim"
    assert preset_words(page_scenario()) == "preset paper-sim except its timing"
    assert preset_words(Scenario.from_preset("paper-sim")) == "preset paper-sim"
    assert preset_words(Scenario()) == "custom (no preset)"
    sc = Scenario.from_preset("paper-sim")
    wider = replace(sc, tow=replace(sc.tow, tow_width_mm=8.0), duration_s=3.0)
    assert preset_words(wider) == "preset paper-sim except its tow width, duration"
