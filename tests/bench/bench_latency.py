"""Latency sweep (a benchmark, not a test): course RMSE of every method against the measurement
latency, on both built-in courses, with the cell's drives.

Run: ``python -m tests.bench.bench_latency`` (about 4 minutes on 2 cores). Scenario per point:
the built-in course on its mandrel, simulation gains, no calibration or arm error, seed 0, the
``cell`` profile with its latency replaced (PBLF-FF configured for the latency it meets). The
course RMSE is of the position error's norm, sqrt(rmse_x^2 + rmse_y^2 + rmse_z^2) [mm]. Writes
docs/latency_sweep.csv and docs/latency_sweep.png (each method's predicted latency margin marked
by a dashed line in its colour) and prints one JSON line.
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from twin.control.gains import GAIN_PRESETS
from twin.control.registry import METHOD_KEYS, METHODS
from twin.model.timing import TIMING_PROFILES
from twin.run import Scenario, prepare_scenario, run_methods, summarize
from twin.run.loop_stability import method_stability

DOCS = Path(__file__).resolve().parents[2] / "docs"
LATENCIES_MS = tuple(range(0, 201, 20))
"""The sweep's latencies [ms]."""
COURSES = {"semicircle": "d_prism", "y_shape": "y_shape"}
"""Built-in course -> its mandrel."""
COLOURS = {"pblf": "tab:blue", "pblf_ff": "tab:green", "nonc": "tab:grey", "sots": "tab:orange"}


def _scenario(course: str, latency_ms: int) -> Scenario:
    return Scenario(
        trajectory=course,
        mandrel=COURSES[course],
        gains=GAIN_PRESETS["sim"],
        timing=TIMING_PROFILES["cell"].with_changes(latency_ms=latency_ms),
    )


def point(args: tuple[str, int]) -> tuple[str, int, dict[str, float]]:
    """(course, latency, {method: course RMSE of the position norm [mm]})."""
    course, latency_ms = args
    prep = prepare_scenario(_scenario(course, latency_ms))
    methods = summarize(prep, run_methods(prep, parallel=False))["methods"]
    out = {}
    for m, d in methods.items():
        r = d["relative"]["rmse"]
        out[m] = math.sqrt(sum(r[a] ** 2 for a in ("x_mm", "y_mm", "z_mm")))
    return course, latency_ms, out


def _plot(rows: list[tuple[str, int, dict[str, float]]], margins: dict[str, int | None]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(COURSES), figsize=(11, 4.2), sharey=True)
    for ax, course in zip(axes, COURSES, strict=True):
        pts = sorted((lat, v) for c, lat, v in rows if c == course)
        for m in METHOD_KEYS:
            ax.plot(
                [p[0] for p in pts],
                [p[1][m] for p in pts],
                "o-",
                ms=3,
                color=COLOURS[m],
                label=f"{METHODS[m].label}, margin "
                + ("beyond 1 s" if margins[m] is None else f"{margins[m]} ms"),
            )
            if margins[m] is not None:
                ax.axvline(margins[m], color=COLOURS[m], ls="--", lw=1)
        ax.set_yscale("log")
        ax.set_title(f"{course}: dashed lines = predicted latency margins")
        ax.set_xlabel("measurement latency [ms]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("course RMSE of the position error [mm]")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(DOCS / "latency_sweep.png", dpi=110)
    plt.close(fig)


def main() -> None:
    """Sweep, write the CSV and the plot, print the figures as one JSON line."""
    jobs = [(c, lat) for c in COURSES for lat in LATENCIES_MS]
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as ex:
        rows = list(ex.map(point, jobs))
    sim = GAIN_PRESETS["sim"]
    margins = {
        m: method_stability(m, sim, TIMING_PROFILES["cell"]).latency_margin_ms for m in METHOD_KEYS
    }
    lines = ["course,latency_ms," + ",".join(f"{m}_rmse_mm" for m in METHOD_KEYS)]
    for c, lat, v in rows:
        lines.append(f"{c},{lat}," + ",".join(f"{v[m]:.4f}" for m in METHOD_KEYS))
    (DOCS / "latency_sweep.csv").write_text("\n".join(lines) + "\n")
    _plot(rows, margins)
    print(
        json.dumps(
            {
                "bench": "latency_sweep",
                "margins_ms": margins,
                "rmse_mm": {
                    f"{c}@{lat}": {m: round(x, 3) for m, x in v.items()} for c, lat, v in rows
                },
            }
        )
    )


if __name__ == "__main__":
    main()
