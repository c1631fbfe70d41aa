"""PBLF-FF against Non-C on the semicircle, with the arm's base off by 5 mm: the error table.

Run: ``python examples/01_compare_methods.py`` (about 20 s). The serial base is calibrated 5 mm
wrong in x and y; Non-C follows that wrong calibration, PBLF-FF measures the relative pose and
does not. Errors are desired minus true relative pose of the head in F_ref (design.md §10).
"""

from __future__ import annotations

from twin.model import AXES
from twin.run import Scenario, prepare_scenario, run_methods, summarize


def main() -> None:
    """Run both methods on 12 s of the course and print their course and steady errors."""
    sc = Scenario.from_preset(
        "paper-sim",
        methods=("pblf_ff", "nonc"),
        calib_error_mm_deg=(5.0, 5.0, 0.0, 0.0, 0.0, 0.0),
        duration_s=12.0,
    )
    prep = prepare_scenario(sc)  # the course, its plan and the true cell: once for both methods
    summary = summarize(prep, run_methods(prep))
    print(f"{prep.planned.description}, base error 5 mm in x and y, 12 s of course")
    print(
        f"{'method':8s} "
        + " ".join(f"{'MAE ' + a:>12s}" for a in AXES[:3])
        + "   steady |xyz| [mm]"
    )
    for key, m in summary["methods"].items():
        mae = m["relative"]["mae"]
        steady = sum(m["relative"]["steady"][a] ** 2 for a in AXES[:3]) ** 0.5
        print(f"{key:8s} " + " ".join(f"{mae[a]:12.3f}" for a in AXES[:3]) + f"   {steady:.3f}")
    red = summary["reduction_vs_nonc_pct"]["pblf_ff"]["mae_position"]
    print(f"PBLF-FF removes {red:.1f} % of Non-C's position MAE (mean of per-axis reductions)")


if __name__ == "__main__":
    main()
