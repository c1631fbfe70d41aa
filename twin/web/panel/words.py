"""What the panel says in words: the stability checks, latency margins, what a newly mounted
mandrel keeps, a loaded file's dropdown entry, the preset a scenario comes from, a field's range
kept on one line."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from twin.control.delay_stability import DelayStability
from twin.control.stability import StabilityReport
from twin.run.course import PlannedCourse
from twin.run.options import option_for_field
from twin.run.scenario import PRESETS, Scenario
from twin.web.plain_text import one_line

__all__ = [
    "top_speed_mm_s",
    "margin_words",
    "kept_words",
    "loaded_label",
    "stability_words",
    "preset_words",
    "unbroken",
]

_NOT_CHANGES = ("preset", "methods")
"""Scenario fields that do not make a scenario differ from its preset: the page runs the
method chosen, whatever the scenario's list says."""


def _changed_options(sc: Scenario, base: Scenario) -> list[str]:
    """The options (by their command-line names) in which sc differs from base, in the field
    order; a tow's figures by their own options."""
    out: list[str] = []
    for f in fields(Scenario):
        if f.name in _NOT_CHANGES or getattr(sc, f.name) == getattr(base, f.name):
            continue
        parts = fields(sc.tow) if f.name == "tow" else ()
        names = (
            [f.name]
            if not parts
            else [p.name for p in parts if getattr(sc.tow, p.name) != getattr(base.tow, p.name)]
        )
        for name in names:
            opt = option_for_field(name)
            word = (opt.name if opt is not None else name).replace("_", " ")
            if word not in out:
                out.append(word)
    return out


def unbroken(text: str) -> str:
    """A field label's range ('[-30, 30]') that the page does not break across lines: its spaces
    no-break spaces and its minus signs U+2212 (the panel's narrow labels broke '[-' from
    '30, 30]' and '[0,' from '0.95]')."""
    return text.replace(" ", "\u00a0").replace("-", "\u2212")


def preset_words(sc: Scenario) -> str:
    """How the scenario line names where the scenario comes from: 'preset paper-sim' when it is
    the preset's own, 'preset paper-sim except its timing' when some options differ from it (as
    ``run --preset paper-sim --timing cell`` would give; the page's own first scenario is that
    one, so the words must not read as a change the visitor made), 'custom (no preset)' without
    one."""
    if sc.preset is None or sc.preset not in PRESETS:
        return "custom (no preset)"
    changed = _changed_options(sc, Scenario.from_preset(sc.preset))
    if not changed:
        return f"preset {sc.preset}"
    return f"preset {sc.preset} except its {', '.join(changed)}"


def top_speed_mm_s(planned: PlannedCourse) -> float:
    """The course's top speed [mm/s] (a built-in's or a cut's cruise speed): what runs, whatever
    the speed field says (a file's times set its own; a cut keeps the speed it was cut at)."""
    traj = planned.trajectory
    return float(np.max(traj.speed())) * 1e3 if len(traj) > 1 else 0.0


def margin_words(r: DelayStability) -> str:
    """A latency margin as a reader takes it: the latency up to which the loop stays stable (not
    headroom left over the latency set)."""
    m = r.latency_margin_ms
    if m is None:
        return "at any latency up to 1 s"
    if m == 0 and not r.stable:
        return "even without latency"
    return f"{'' if r.stable else 'stable only '}up to {m} ms of latency"


def kept_words(ld: PlannedCourse | None) -> str:
    """What a newly mounted mandrel does with the course loaded before it."""
    return f"the course {ld.trajectory.name} is kept on it" if ld else "no course yet"


def loaded_label(name: str) -> str:
    """A dropdown entry for an uploaded or cut file, short: a longer option pushes viser's
    dropdown chevron out (it then looks like a text box)."""
    return f"loaded: {one_line(name, 36)}"


def stability_words(r: StabilityReport, speed_mm_s: float | None = None) -> str:
    """The stability check in words a newcomer can read (PBLF's follower law at the arm's home);
    the lag at the course's top speed (20 mm/s, the built-ins' default, before a course is
    planned)."""
    if r.recursion_stable:
        verdict = (
            f"**stable**: its error recursion's spectral radius is {r.spectral_radius:.3f} < 1"
        )
    else:
        verdict = (
            f"**UNSTABLE**: its error recursion's spectral radius is {r.spectral_radius:.3f} >= 1, "
            "the error grows"
        )
    paper = (
        "The paper's sufficient conditions (Eq. 45-51) hold too."
        if r.paper_conditions_hold
        else "The paper's sufficient conditions (Eq. 45-51) are not met here: they are stricter "
        f"than needed (their eigenvalue margins, dimensionless and met above 0: "
        f"{r.mu2_margin:.2f} and {r.mu4_margin:.2f}), so this is no fault."
    )
    v = 20.0 if speed_mm_s is None else speed_mm_s
    return (
        f"PBLF's follower law with these gains is {verdict}. {paper} Without PBLF-FF's "
        f"feedforward the head lags {r.lag_per_speed_s * v:.1f} mm behind at {v:.3g} mm/s"
        + (" (the course's top speed)." if speed_mm_s is not None else ".")
    )
