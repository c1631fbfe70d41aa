"""Plan a course on a mandrel file and preview it, without running any control.

Run: ``python examples/02_plan_preview.py [MESH.stl] [--units mm|m] [--height M]`` (a few
seconds). It loads the mesh, cuts a course round it with a horizontal plane at the given height
in F_ref (default 0.255 m), plans it with OTP (Eq. 19-31) and runs the feasibility preview: can
the nominal cell follow it, and if not, where and why (design.md §8). Without a file it uses the
committed D-prism (assets/mandrels/d_prism.stl, package data, in metres).
"""

from __future__ import annotations

import argparse
from importlib.resources import files

import numpy as np

from planner.mandrel_io import MandrelPlacement, load_mandrel_file
from planner.section_course import course_from_section
from twin.model import nominal_cell
from twin.run import Course, plan_course

DEFAULT_MESH = files("twin.assets") / "mandrels" / "d_prism.stl"


def main() -> None:
    """Load, cut, plan, preview and print the verdict with the first findings."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mesh", nargs="?", default=str(DEFAULT_MESH))
    ap.add_argument("--units", choices=("mm", "m"), default="m")
    ap.add_argument("--height", type=float, default=0.255, help="section plane height in F_ref [m]")
    args = ap.parse_args()
    cell = nominal_cell()
    loaded = load_mandrel_file(args.mesh, cell, MandrelPlacement(units=args.units))
    for w in loaded.warnings:
        print("warning:", w)
    traj = course_from_section(
        loaded.mandrel.mesh, (0.0, 0.0, args.height), (0.0, 0.0, 1.0), name="section"
    )
    planned = plan_course(cell, Course(traj, loaded.mandrel), preview=True)
    report = planned.report
    assert report is not None
    plan = planned.plan
    print(
        f"{planned.description}: {len(traj)} samples, {traj.duration:.1f} s, "
        f"{traj.path_length() * 1e3:.0f} mm of tow"
    )
    print(
        f"stage turns {np.degrees(plan.theta_d[-1] - plan.theta_d[0]):.0f} deg; leader z_p spans "
        f"{np.ptp(plan.p_dp[:, 2]) * 1e3:.1f} mm, beta_p {np.degrees(np.ptp(plan.p_dp[:, 4])):.1f} deg"
    )
    print("feasible" if report.feasible else "NOT feasible", f"({len(report.findings)} findings)")
    for f in report.findings[:5]:
        print(f"  sample {f.k} (t = {f.t:.2f} s) {f.kind}: {f.detail}")


if __name__ == "__main__":
    main()
