"""Identification recovers hidden errors the test draws (base up to 20 mm and 1 deg, latency 30
to 90 ms, 1x to 3x pixel noise, 5 % dropouts) from twin-made logs within 0.1 mm and 0.01 deg
(or 3 sigma where that is larger) and 10 ms; it says "cannot tell" of the latency on a log that
does not move; replaying a log against the identified cell leaves a residual at the sensor's
noise, against the nominal one a residual of the size of the hidden error."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from twin.commands import main as app_main
from twin.logs import CellLog, check_log, read_cell_log
from twin.model.cell import nominal_cell
from twin.replay.identify import identify
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.options import scenario_from_values

DRAWS = 3
"""Hidden cells drawn."""


def _hidden(seed: int) -> dict[str, object]:
    """A hidden cell: base error up to 20 mm and 1 deg, latency 30-90 ms, noise 1-3x, 5 %
    dropouts (drawn from the test's own seed)."""
    rng = np.random.default_rng([2026, seed])
    shift = rng.uniform(-20.0, 20.0, 3)
    turn = rng.uniform(-1.0, 1.0, 3)
    return {
        "calib_error": ",".join(f"{v:.4f}" for v in (*shift, *turn)),
        "latency_ms": int(rng.integers(3, 10)) * 10,
        "noise_scale": float(rng.uniform(1.0, 3.0)),
        "dropout": 0.05,
        "seed": seed,
    }


def _record(tmp: Path, hidden: dict[str, object], method: str = "pblf_ff") -> Path:
    sc = scenario_from_values({**hidden, "methods": method, "duration": 12})
    path = tmp / f"log_{hidden['seed']}.mcap"
    run_method(prepare_scenario(sc), method, record=path)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[dict[str, object], Path]]:
    tmp = tmp_path_factory.mktemp("logs")
    return [(h, _record(tmp, h)) for h in (_hidden(s) for s in range(DRAWS))]


def test_hidden_base_errors_and_latencies_are_recovered(
    logs: list[tuple[dict[str, object], Path]],
) -> None:
    """Each drawn cell's base error within 0.1 mm / 0.01 deg (or 3 sigma) and its latency
    within 10 ms of the truth."""
    for hidden, path in logs:
        found = identify(read_cell_log(path), nominal_cell())
        truth = [float(v) for v in str(hidden["calib_error"]).split(",")]
        for name, true in zip(
            ("base_dx", "base_dy", "base_dz", "base_rx", "base_ry", "base_rz"), truth, strict=True
        ):
            e = found.get(name)
            assert e.value is not None, (hidden, e)
            tol = max(0.1 if e.unit == "mm" else 0.01, 3 * e.sigma)
            assert abs(e.value - true) <= tol, (hidden, name, e, true)
        lat = found.get("latency")
        assert lat.value is not None and abs(lat.value - float(hidden["latency_ms"])) <= 10.0
        assert (
            found.residual_after["head_position_mm"]
            < 0.1 * found.residual_before["head_position_mm"]
        )


def test_a_log_that_does_not_move_cannot_tell_the_latency(
    logs: list[tuple[dict[str, object], Path]],
) -> None:
    """A cell held still (the settle phase, its encoders held at their first
    reading, as a cell that never moved would log): the latency is 'cannot tell', with no
    value, while the base error, which a still arm shows, is still found."""
    log = read_cell_log(logs[0][1])
    held = {
        k: np.repeat(getattr(log, k)[:1], log.n_joint_samples, axis=0)
        for k in ("q_cranks", "q_arm", "theta")
    }
    log = CellLog(**{**log.__dict__, **held})
    still = log.t_s < log.header.course_start_s - 0.1
    m = log.arrival_s < log.header.course_start_s - 0.1
    cut = CellLog(
        **{
            **log.__dict__,
            **{k: getattr(log, k)[still] for k in ("t_s", "q_cranks", "u_cranks", "theta", "u_stage", "q_arm", "u_arm")},
            **{k: getattr(log, k)[m] for k in ("seq", "exposure_s", "arrival_s")},
            "pose_ps": {o: p[m] for o, p in log.pose_ps.items()},
            "seen": {o: s[m] for o, s in log.seen.items()},
            "warnings": (),
        }
    )  # fmt: skip
    found = identify(check_log(cut), nominal_cell())
    lat = found.get("latency")
    assert lat.value is None and lat.why, lat
    assert found.get("base_dx").value is not None


def test_replay_against_the_identified_cell_leaves_only_noise(
    logs: list[tuple[dict[str, object], Path]], tmp_path: Path
) -> None:
    """identify writes identified.toml; replaying the log against it gives a head residual at
    the noise's size, against the nominal cell one of the hidden error's size."""
    hidden, path = logs[0]
    assert app_main(["identify", str(path), "--out", str(tmp_path / "id")]) == 0
    ident = tmp_path / "id" / "identified.toml"
    assert ident.is_file()
    assert app_main(["replay", str(path), "--out", str(tmp_path / "nom")]) == 0
    assert (
        app_main(["replay", str(path), "--scenario", str(ident), "--out", str(tmp_path / "id2")])
        == 0
    )
    nom = json.loads((tmp_path / "nom" / "summary.json").read_text())["residual"]["head"]
    idf = json.loads((tmp_path / "id2" / "summary.json").read_text())["residual"]["head"]
    shift = [abs(float(v)) for v in str(hidden["calib_error"]).split(",")[:3]]
    worst_nominal = max(nom[a]["rmse_mm"] for a in "xyz")
    worst_identified = max(idf[a]["rmse_mm"] for a in "xyz")
    assert worst_nominal > 0.5 * max(shift)  # of the hidden error's size
    assert worst_identified < 0.5  # the sensor's noise (up to 3x) and the rounded latency
    assert worst_identified < 0.05 * worst_nominal
    measured = json.loads((tmp_path / "nom" / "summary.json").read_text())["measured"]
    assert "measured, not true" in measured["what"] and math.isfinite(measured["rmse"]["x_mm"])


def test_a_log_whose_course_does_not_lie_on_its_mandrel_is_refused(
    logs: list[tuple[dict[str, object], Path]],
) -> None:
    """The semicircle's log with its header naming the Y tube: refused, saying the course is off
    the mandrel and by how much, and what to fix."""
    import dataclasses

    from twin.logs import CellLogError
    from twin.replay.log_course import log_course

    log = read_cell_log(logs[0][1])
    wrong = dataclasses.replace(log, header=dataclasses.replace(log.header, mandrel="y_shape"))
    with pytest.raises(
        CellLogError, match=r"course 'semicircle' does not lie on the mandrel 'y_shape'"
    ):
        log_course(wrong)
