"""twin/model/timing.py: the profiles, their checks and what summary.json records of them."""

from __future__ import annotations

import pytest

from twin.model.errors import ScenarioError
from twin.model.timing import TIMING_PROFILES, DriveResponse, TimingProfile, timing_profile


def test_ideal_is_the_delay_free_cell_and_cell_is_not() -> None:
    """'ideal' has no latency and exact drives; 'cell' has latency, transport and lagging drives."""
    ideal, cell = TIMING_PROFILES["ideal"], TIMING_PROFILES["cell"]
    assert ideal.latency_ms == 0 and ideal.drives_ideal
    assert cell.latency_ms > 0 and cell.transport_ms > 0 and not cell.drives_ideal
    assert all(len(d.accel_max) == n for d, n in ((cell.arm, 6), (cell.cranks, 6), (cell.stage, 1)))


def test_changing_a_figure_names_the_profile_custom() -> None:
    """with_changes renames a changed profile 'custom' and leaves an unchanged one as it was."""
    cell = TIMING_PROFILES["cell"]
    assert cell.with_changes(latency_ms=60).name == "custom"
    assert cell.with_changes(latency_ms=cell.latency_ms) is not None
    assert cell.with_changes(latency_ms=cell.latency_ms).name == "cell"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"latency_ms": 25}, "latency_ms must be a multiple of the 10 ms physics step, got 25"),
        ({"latency_ms": 700}, r"latency_ms must be in \[0, 600\] ms, got 700"),
        ({"transport_ms": -10}, r"transport_ms must be in \[0, 100\] ms"),
        ({"arm": DriveResponse(0.0, (1.0,))}, "arm needs one acceleration cap per joint"),
    ],
)
def test_impossible_timings_are_refused_by_name(kwargs: dict[str, object], match: str) -> None:
    """A latency off the 10 ms grid or out of range, or caps of the wrong length, are refused."""
    with pytest.raises(ScenarioError, match=match):
        TimingProfile(**kwargs)  # type: ignore[arg-type]


def test_a_drive_lag_beyond_its_range_is_refused() -> None:
    """A 0.5 s lag is outside [0, 0.2] s and is refused naming tau_s."""
    with pytest.raises(ScenarioError, match=r"tau_s must be in \[0, 0.2\] s"):
        DriveResponse(0.5)


def test_the_summary_records_the_whole_profile() -> None:
    """as_dict has the profile's name, both delays and every drive's lag and caps."""
    d = TIMING_PROFILES["cell"].as_dict()
    assert d["profile"] == "cell" and d["latency_ms"] == 30 and d["transport_ms"] == 10
    assert d["arm_tau_ms"] == 20 and len(d["arm_accel_max_rad_s2"]) == 6
    assert TIMING_PROFILES["ideal"].as_dict()["stage_accel_max_rad_s2"] is None


def test_an_unknown_profile_names_the_choices() -> None:
    """timing_profile('fast') says which profiles exist."""
    with pytest.raises(ScenarioError, match="choose one of ideal, cell"):
        timing_profile("fast")
