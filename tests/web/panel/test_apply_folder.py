"""The Apply folder builds each field from its option's entry in the table, refuses every bad
field at once and shows the values in use again, applies good values over the scenario in use,
and marks its button while values are typed but not applied (a real viser server, no page)."""

from __future__ import annotations

import threading
from typing import Any

import viser

from twin.model.cell import nominal_cell
from twin.run.options import option
from twin.run.scenario import Scenario
from twin.web.panel.apply_folder import UNAPPLIED, ApplyFolder
from twin.web.panel.context import PanelContext
from twin.web.panel.option_folders import page_options


class _Settings:
    def __init__(self) -> None:
        self.scenario = Scenario()


class _Session:
    """What the folder reads of a session: its settings under a lock, and what it is posted."""

    def __init__(self) -> None:
        self.settings = _Settings()
        self.lock = threading.Lock()
        self.posted: list[Any] = []

    def post(self, cmd: Any) -> None:
        self.posted.append(cmd)


def _folder(server: viser.ViserServer, group: str) -> tuple[ApplyFolder, list[Any], _Session]:
    ctx = PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]
    session = _Session()
    ctx.session = session  # type: ignore[assignment]
    said: list[Any] = []
    ctx.notify = lambda client, title, body, error=False, max_len=300: said.append(  # type: ignore[method-assign]
        (title, body, error)
    )
    applied: list[tuple[Scenario, Scenario]] = []
    folder = ApplyFolder(
        ctx,
        server.gui,
        page_options(group),
        session.settings.scenario,
        "Apply",
        "Errors",
        lambda old, new, _client: applied.append((old, new)),
    )
    folder.applied = applied  # type: ignore[attr-defined]
    return folder, said, session


def test_each_field_takes_label_unit_range_and_step_from_its_option(
    server: viser.ViserServer,
) -> None:
    """The errors folder's fields are its options' (label with unit and range, the option's
    step, its help and range in the hint), a vector as one field per three parts."""
    folder, _, _ = _folder(server, "errors")
    arm = folder.fields["arm_error"][0]
    o = option("arm_error")
    # The ranges do not break across lines: no-break spaces, minus signs U+2212.
    assert arm.label == "Arm kinematic error [mm], [0,\u00a05]"
    assert arm.step == o.step and o.help in (arm.hint or "") and "in [0, 5] mm" in (arm.hint or "")
    calib = folder.fields["calib_error"]
    assert [h.label for h in calib] == [
        "Base error dx, dy, dz [mm], each in [\u2212500,\u00a0500]",
        "Base error rx, ry, rz [deg], each in [\u221230,\u00a030]",
    ]
    assert list(folder.fields) == ["calib_error", "arm_error", "noise_scale", "dropout"]


def test_bad_fields_are_all_refused_and_the_values_in_use_shown_again(
    server: viser.ViserServer,
) -> None:
    """Two fields out of range: one refusal naming both (by their labels, with ranges and
    values), nothing applied, the fields back to the values in use."""
    folder, said, session = _folder(server, "errors")
    folder.fields["arm_error"][0].value = 9.0
    folder.fields["dropout"][0].value = 2.0
    folder.fields["calib_error"][0].value = (600.0, 0.0, 0.0)
    folder.button.value = True  # a click
    title, body, red = said[-1]
    assert title == "Errors refused" and red
    assert "Arm kinematic error must be in [0, 5] mm, got 9.0" in body
    assert "Dropout probability must be in [0, 0.95], got 2.0" in body
    assert "Base error dx must be in [-500, 500] mm, got 600.0" in body
    assert session.settings.scenario == Scenario() and folder.applied == []  # type: ignore[attr-defined]
    assert folder.fields["arm_error"][0].value == 0.0
    assert tuple(folder.fields["calib_error"][0].value) == (0.0, 0.0, 0.0)


def test_good_values_apply_over_the_scenario_in_use_and_the_button_says_when_typed(
    server: viser.ViserServer,
) -> None:
    """A typed value marks the button 'values typed, not applied yet'; Apply sets the scenario
    (the rest as in use) and the mark goes."""
    folder, _, session = _folder(server, "errors")
    folder.fields["arm_error"][0].value = 0.3
    assert folder.button.label == f"Apply: {UNAPPLIED}"
    folder.button.value = True
    assert session.settings.scenario.arm_error_mm == 0.3
    assert session.settings.scenario.noise_scale == Scenario().noise_scale
    assert folder.button.label == "Apply"
    ((old, new),) = folder.applied  # type: ignore[attr-defined]
    assert old == Scenario() and new == session.settings.scenario


def test_zero_unsets_an_option_whose_field_says_so(server: viser.ViserServer) -> None:
    """The course length field reads 0 as the whole course (unset), anything else as the cut,
    and its label says so; a negative length is refused with the range the label shows."""
    folder, said, session = _folder(server, "course")
    length = folder.fields["duration"][0]
    assert length.label == "Course length [s] (0: the whole course), [0,\u00a03600]"
    length.value = 4.0
    folder.button.value = True
    assert session.settings.scenario.duration_s == 4.0
    length.value = 0.0
    folder.button.value = True
    assert session.settings.scenario.duration_s is None
    length.value = -1.0
    folder.button.value = True
    assert "Course length must be in [0, 3600] s (0: the whole course), got -1.0" in said[-1][1]
    assert session.settings.scenario.duration_s is None
