"""twin/run/loop_stability.py: the predicted latency margins, checked against the simulated loop."""

from __future__ import annotations

import numpy as np

from twin.model.pose_error import pose_error_mm_deg
from twin.model.timing import TIMING_PROFILES
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.loop_stability import method_stability, scenario_stability, stability_dict
from twin.run.scenario import Scenario

CELL = TIMING_PROFILES["cell"]
JUMP_MM = 5.0
"""A relative error that changes by more than this in one 30 ms sample is an oscillation (the
calm loop's largest change after the settle phase is under 2 mm, measured)."""


def _oscillates(method: str, latency_ms: int) -> bool:
    sc = Scenario.from_preset(
        "paper-sim",
        timing=CELL.with_changes(latency_ms=latency_ms),
        methods=(method,),
        duration_s=15.0,
    )
    rec = run_method(prepare_scenario(sc), method).record
    e = pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)[:, :3]
    jumps = np.linalg.norm(np.diff(e, axis=0), axis=1)[rec.t[1:] > 6.0]
    return bool(jumps.max() > JUMP_MM)


def test_pblf_s_predicted_margin_matches_where_the_simulated_loop_diverges() -> None:
    """With the cell's drives, the simulated PBLF loop first oscillates within 30 ms of the
    latency just past its predicted margin."""
    sim = Scenario.from_preset("paper-sim").gains
    margin = method_stability("pblf", sim, CELL).latency_margin_ms
    assert margin is not None
    first = next(L for L in range(max(margin - 30, 0), margin + 60, 10) if _oscillates("pblf", L))
    assert abs(first - (margin + 10)) <= 30, (margin, first)


def test_the_verdict_turns_at_the_margin() -> None:
    """Each method is reported stable at its margin's latency and unstable 10 ms beyond it."""
    sim = Scenario.from_preset("paper-sim").gains
    for m in ("pblf", "nonc", "sots"):
        margin = method_stability(m, sim, CELL).latency_margin_ms
        assert margin is not None, m
        assert method_stability(m, sim, CELL.with_changes(latency_ms=margin)).stable, m
        assert not method_stability(m, sim, CELL.with_changes(latency_ms=margin + 10)).stable, m


def test_pblf_ff_outlasts_the_published_law() -> None:
    """PBLF-FF, configured for the latency it meets, is stable at 150 ms where PBLF is not."""
    sim = Scenario.from_preset("paper-sim").gains
    t150 = CELL.with_changes(latency_ms=150)
    assert method_stability("pblf_ff", sim, t150).stable
    assert not method_stability("pblf", sim, t150).stable


def test_every_method_of_a_scenario_gets_a_verdict_and_a_margin() -> None:
    """stability_dict names each method with stable (bool), spectral radius and margin (int or None)."""
    sc = Scenario.from_preset("paper-exp")
    d = stability_dict(scenario_stability(sc))
    assert list(d) == list(sc.methods)
    for v in d.values():
        assert isinstance(v["stable"], bool) and v["spectral_radius"] > 0
        assert v["latency_margin_ms"] is None or isinstance(v["latency_margin_ms"], int)


def test_a_warning_without_a_margin_says_why_the_loop_is_unstable() -> None:
    """PBLF-FF at 200 ms of latency with its controller configured for 30 ms is UNSTABLE with no
    latency margin (None): the warning names the 30 ms it is configured for, never 'None ms'."""
    from twin.run.loop_stability import stability_warning

    sim = Scenario.from_preset("paper-sim").gains
    at200 = CELL.with_changes(latency_ms=200)
    check = method_stability("pblf_ff", sim, at200, 1.0, 30)
    assert not check.stable and check.latency_margin_ms is None, check
    plain = stability_warning("PBLF-FF", check, 200)
    assert plain is not None and "None" not in plain, plain
    edge = stability_warning("PBLF-FF", check._replace(spectral_radius=1.0), 200)
    assert edge is not None and "None" not in edge, edge
    words = stability_warning("PBLF-FF", check, 200, 30)
    assert words is not None and "None" not in words, words
    assert "UNSTABLE with 200 ms" in words and "configured for 30 ms" in words, words


def test_a_loop_unstable_even_without_latency_is_said_so_in_one_way() -> None:
    """A loop with a latency margin of 0 ms that is unstable: the Run warning and the Gains
    folder both say 'even without latency' (the warning said 'only stable up to 0 ms'), and a
    loop stable at any latency is not called stable twice."""
    from twin.control.delay_stability import DelayStability
    from twin.run.loop_stability import stability_warning
    from twin.web.panel.words import margin_words

    zero = DelayStability(stable=False, spectral_radius=1.2, latency_margin_ms=0)
    warned = stability_warning("PBLF-FF", zero, 30)
    assert warned is not None and "unstable even without latency" in warned, warned
    assert "0 ms)" not in warned and "only" not in warned
    assert margin_words(zero) == "even without latency"
    anywhere = zero._replace(stable=True, latency_margin_ms=None)
    assert margin_words(anywhere) == "at any latency up to 1 s"
