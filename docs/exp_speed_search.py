"""The search that set the ``paper-exp`` preset's course speed: ``python -m docs.exp_speed_search``
(about 2 min on 2 cores).

The paper does not say how fast its experiment's head moved; it says that with PBLF the relative
errors on the Y-shape "can be maintained within 1.8 mm". This runs the published PBLF on the
``paper-exp`` scenario (Y-shape, experiment gains, the cell's timing and errors) at a grid of
speeds, records PBLF's largest relative position error over the course (the largest |error| of
x, y and z), and takes the speed at which that first crosses 1.8 mm, interpolated between the
grid's points and rounded to 0.5 mm/s; if it never comes down to 1.8 mm, the grid speed where it is
closest. Nothing else is tuned: the result is written into ``twin/run/scenario.py`` by hand, once,
with this script's output beside it in the user guide (docs/guide/command-line.md). The same
search with the ideal timing is printed for comparison (it does not set anything).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

from twin.model.timing import TIMING_PROFILES
from twin.run import Scenario, prepare_scenario, run_methods, summarize

TARGET_MM = 1.8
"""The paper's bound on the experiment's relative position error."""
SPEEDS_MM_S = (1.0, 1.5, 2.0, 3.0, 5.0, 7.5, 10.0, 15.0, 20.0, 30.0)
"""The grid searched [mm/s]."""


def largest_error_mm(speed_mm_s: float, timing: str = "cell") -> float:
    """PBLF's largest relative position error over the paper-exp course at this speed [mm]."""
    sc = Scenario.from_preset(
        "paper-exp",
        methods=("pblf",),
        speed_mm_s=speed_mm_s,
        timing=TIMING_PROFILES[timing],
    )
    prep = prepare_scenario(sc)
    rel = summarize(prep, run_methods(prep, parallel=False))["methods"]["pblf"]["relative"]
    return max(rel["max_abs"][a] for a in ("x_mm", "y_mm", "z_mm"))


def crossing(speeds: tuple[float, ...], errors: list[float], target: float) -> float | None:
    """The lowest speed at which the error rises through target, linearly between grid points
    (None if it is above target at every point or below it at every point)."""
    for i in range(len(speeds) - 1):
        (v0, e0), (v1, e1) = (speeds[i], errors[i]), (speeds[i + 1], errors[i + 1])
        if e0 < target <= e1:
            return v0 + (target - e0) * (v1 - v0) / (e1 - e0)
    return None


def chosen_speed(speeds: tuple[float, ...], errors: list[float], target: float) -> float:
    """The crossing rounded to 0.5 mm/s, or else the grid speed whose error is closest."""
    v = crossing(speeds, errors, target)
    if v is not None:
        return float(np.round(2 * v) / 2)
    return speeds[int(np.argmin([abs(e - target) for e in errors]))]


def main() -> int:
    found = {}
    with ProcessPoolExecutor(max_workers=2) as ex:
        for timing in ("cell", "ideal"):
            errors = list(ex.map(largest_error_mm, SPEEDS_MM_S, [timing] * len(SPEEDS_MM_S)))
            print(f"{timing} timing: speed [mm/s], PBLF's largest relative position error [mm]")
            for v, e in zip(SPEEDS_MM_S, errors, strict=True):
                print(f"  {v:6.1f}  {e:7.3f}")
            cross = crossing(SPEEDS_MM_S, errors, TARGET_MM)
            found[timing] = chosen_speed(SPEEDS_MM_S, errors, TARGET_MM)
            how = (
                f"crosses {TARGET_MM} mm at {cross:.1f} mm/s"
                if cross is not None
                else f"never comes down to {TARGET_MM} mm; closest at"
            )
            print(f"  {how} -> {found[timing]:g} mm/s")
    print(f"paper-exp speed (cell timing): {found['cell']:g} mm/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
