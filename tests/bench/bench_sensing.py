"""Benchmark: cost of one full sensing + estimation sample for both objects (not a test).

Run: ``make bench`` or ``python -m tests.bench.bench_sensing``. Prints microseconds per sample,
split into the photogrammetry measurement (projection, visibility, ray tests, triangulation,
fits) and the rest (encoders, three Kalman filters, derived poses).
"""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from planner.mandrels import builtin_mandrel
from twin.model.cell import nominal_cell
from twin.plant.plant import Plant
from twin.sensing.observer import Observer


def run(n: int = 2000) -> dict[str, float]:
    """Time n samples on a moving cell; returns the fastest of 5 batches [us per sample] (the
    machine is shared and timings move between batches)."""
    cell = nominal_cell()
    with Plant(cell, builtin_mandrel("d_prism", cell).mesh) as plant:
        sensing = Observer(cell)
        plant.command(np.full(6, 0.01), np.full(6, 0.005), 0.2)
        batches_total, batches_meas = [], []
        for _ in range(5):
            t_meas = 0.0
            t0 = time.perf_counter()
            for _ in range(n // 5):
                a = time.perf_counter()
                sensing.sensor.measure(plant)
                t_meas += time.perf_counter() - a
            t_total = time.perf_counter() - t0
            t1 = time.perf_counter()
            for _ in range(n // 5):
                sensing.sample(plant)
            batches_total.append((time.perf_counter() - t1) / (n // 5))
            batches_meas.append(t_meas / (n // 5))
            del t_total
        total = float(np.min(batches_total)) * 1e6
        meas = float(np.min(batches_meas)) * 1e6
    return {"sample_us": total, "measurement_us": meas, "estimation_and_rest_us": total - meas}


def main() -> None:
    """Print the figures with the machine they came from."""
    res = run()
    res_out = {k: round(v, 1) for k, v in res.items()}
    print(
        json.dumps(
            {"bench": "sensing", "machine": platform.processor() or platform.machine(), **res_out}
        )
    )


if __name__ == "__main__":
    main()
