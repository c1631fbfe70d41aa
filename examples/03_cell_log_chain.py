"""From a cell's log to what another method would have done on that cell.

Run: ``python examples/03_cell_log_chain.py`` (about 30 s). A run of Non-C is recorded on a cell
whose serial base is off by (8, -5, 2) mm and (0.3, 0, -0.2) deg, with 60 ms of latency: that log
stands for one a real cell recorded. Then, from the log alone:

1. replay it against the nominal cell: the twin parts from the cell by about the hidden error;
2. identify the cell's base error and latency from the log;
3. replay it against the identified cell: the residual falls to the sensor's noise;
4. run PBLF-FF and Non-C on the identified cell, and compare them.

The same chain from the command line: ``app.py run --record``, ``app.py replay``, ``app.py
identify``, ``app.py run identified.toml`` (the user guide's tour of cell logs).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from twin.logs import read_cell_log
from twin.model import AXES, nominal_cell
from twin.replay.fidelity import fidelity
from twin.replay.identify import identify
from twin.replay.log_course import log_course
from twin.run import prepare_scenario, run_methods, summarize
from twin.run.experiment import run_method
from twin.run.options import scenario_from_values

HIDDEN = {"calib_error": "8,-5,2,0.3,0,-0.2", "latency_ms": 60}
"""The cell's errors, which nothing below the recording is told."""
COURSE = {"trajectory": "semicircle", "duration": 12}


def _head_rmse_mm(res: dict[str, np.ndarray]) -> float:
    r = res["head"][:, :3]
    r = r[np.all(np.isfinite(r), axis=1)]
    return float(np.sqrt(np.mean(np.sum(r**2, axis=1))))


def main() -> None:
    """Record, replay, identify, replay again, and run two methods on the identified cell."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cell.mcap"
        cell = scenario_from_values({**COURSE, **HIDDEN, "methods": "nonc"})
        run_method(prepare_scenario(cell), "nonc", record=path)
        log = read_cell_log(path)
    print(f"the log: {log.n_joint_samples} joint samples, {log.n_measurements} measurements")
    nominal = fidelity(log, log_course(log))
    print(
        f"replayed on the nominal cell: the head is {_head_rmse_mm(nominal.residual):.2f} mm off (RMS)"
    )
    found = identify(log, nominal_cell())
    base = [found.get(f"base_{a}") for a in ("dx", "dy", "dz", "rx", "ry", "rz")]
    lat = found.get("latency")
    print(
        "identified: base "
        + ", ".join(
            f"{e.value:+.3f} {e.unit}" if e.value is not None else "cannot tell" for e in base
        )
        + (f"; latency {lat.value:.1f} ms" if lat.value is not None else "; latency: cannot tell")
    )
    identified = {
        "calib_error": [e.value if e.value is not None else 0.0 for e in base],
        **({"latency_ms": int(round(lat.value / 10)) * 10} if lat.value is not None else {}),
    }
    again = fidelity(log, log_course(log, identified))
    print(f"replayed on the identified cell: {_head_rmse_mm(again.residual):.3f} mm (RMS)")
    sc = scenario_from_values({**COURSE, **identified, "methods": "pblf_ff,nonc"})
    summary = summarize(prep := prepare_scenario(sc), run_methods(prep))
    for key, m in summary["methods"].items():
        mae = m["relative"]["mae"]
        print(
            f"{key:8s} on the identified cell: course MAE "
            + " ".join(f"{mae[a]:.3f}" for a in AXES[:3])
            + " mm"
        )
    red = summary["reduction_vs_nonc_pct"]["pblf_ff"]["mae_position"]
    print(f"PBLF-FF removes {red:.0f} % of Non-C's position MAE on this cell")


if __name__ == "__main__":
    main()
