"""The headless interface of SPEC 11: options, scenario, exit codes.

``python app.py --headless --out DIR [options]`` runs without a UI and writes a report; with
``--plan-only`` it writes DIR/plan.json (OTP and the feasibility findings) and stops there.

Exit codes: 0 success; 2 bad input (one message on stderr: what, where, how to fix; no
traceback); 1 an internal failure. This module sits at the top of the house: it wires the planner
and the twin, which never import it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple, NoReturn

import numpy as np

from planner.courses import BUILTIN_TRAJECTORIES, builtin_trajectory
from planner.feasibility import FeasibilityReport, check_feasibility
from planner.mandrel_io import MandrelPlacement, load_mandrel_file
from planner.mandrels import BUILTIN_MANDRELS, Mandrel, builtin_mandrel
from planner.otp import OtpParams, Plan, plan_otp
from planner.trajectory import RelativeTrajectory, TrajectoryError, TrajectoryLimits
from planner.trajectory_io import load_trajectory
from twin.model.cell import Cell, nominal_cell
from twin.model.errors import TwinError

__all__ = [
    "UsageError",
    "Scenario",
    "PRESETS",
    "build_parser",
    "scenario_from_args",
    "plan_report",
    "main",
]

DT = 0.03
"""Control interval [s]."""
METHODS = ("pblf", "pblf_ff", "nonc", "sots")


class UsageError(TwinError):
    """A command-line option is wrong; the message names the option and the fix."""


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs, as the options (and presets) say. Units as the field names say."""

    preset: str | None = None
    """Preset it started from (``paper-sim``, ``paper-exp``) or None."""
    trajectory: str = "semicircle"
    """Built-in course name or a .csv/.json path."""
    mandrel: str = "d_prism"
    """Built-in mandrel name, a mesh path, or 'none'."""
    mandrel_units: str = "mm"
    """Length unit of a mandrel file."""
    methods: tuple[str, ...] = METHODS
    """Methods to run."""
    calib_error_mm_deg: tuple[float, float, float, float, float, float] = (0.0,) * 6
    """Serial base error dx, dy, dz [mm], rx, ry, rz [deg] (SPEC 3)."""
    arm_error_mm: float = 0.0
    """Scale of the arm's kinematic error [mm]."""
    noise_scale: float = 1.0
    """Multiplies the photogrammetry pixel noise [-]."""
    latency: int = 0
    """Photogrammetry latency [samples]."""
    dropout: float = 0.0
    """Probability of losing an object's measurement per sample [-]."""
    seed: int = 0
    """Seed of every random draw."""
    gains: str = "sim"
    """Gain preset name."""
    duration_s: float | None = None
    """Cut the course after this many seconds (None: the whole course)."""
    settle_s: float = 3.0
    """Settle phase [s]."""
    hold_s: float = 3.0
    """Hold phase [s]; its last second gives the steady error."""


PRESETS: dict[str, dict[str, object]] = {
    # SPEC 10/9: Table 2's simulation: semicircle, dx = dy = 20 mm, simulation gains.
    "paper-sim": {
        "trajectory": "semicircle",
        "mandrel": "d_prism",
        "calib_error_mm_deg": (20.0, 20.0, 0.0, 0.0, 0.0, 0.0),
        "gains": "sim",
    },
    # Table 4's experiment: Y-shape, experiment gains, a real cell's errors (see the README).
    "paper-exp": {
        "trajectory": "y_shape",
        "mandrel": "y_shape",
        "calib_error_mm_deg": (0.5, -0.4, 0.3, 0.02, -0.02, 0.03),
        "arm_error_mm": 0.3,
        "gains": "exp",
    },
}
"""Scenario presets; explicit options override them."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: 'error: ...' on stderr and exit 2, no usage dump."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {message} (see python app.py --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The options of SPEC 11 (web and headless)."""
    p = _Parser(prog="app.py", description="Digital twin of a two-robot AFP cell (PBLF).")
    p.add_argument(
        "--host", default="127.0.0.1", help="address of the web twin (default 127.0.0.1)"
    )
    p.add_argument(
        "--port", type=int, default=8080, help="port of the web twin (default 8080; 0 = any free)"
    )
    p.add_argument(
        "--headless", action="store_true", help="run without the UI, write a report to --out, exit"
    )
    p.add_argument("--out", help="output folder of a headless run")
    p.add_argument(
        "--preset", choices=sorted(PRESETS), help="scenario preset (explicit options override it)"
    )
    p.add_argument(
        "--trajectory", help=f"{' | '.join(BUILTIN_TRAJECTORIES)} | PATH.csv | PATH.json"
    )
    p.add_argument("--mandrel", help=f"{' | '.join(BUILTIN_MANDRELS)} | PATH.stl|.obj|.ply|.glb")
    p.add_argument(
        "--mandrel-units", choices=["mm", "m"], help="length unit of a mandrel file (default mm)"
    )
    p.add_argument(
        "--methods", help="comma-separated subset of pblf,pblf_ff,nonc,sots (default all four)"
    )
    p.add_argument("--calib-error", help="serial base error DX,DY,DZ[,RX,RY,RZ] in mm and deg")
    p.add_argument(
        "--arm-error", type=float, help="scale of the serial arm's kinematic error [mm] (0 = none)"
    )
    p.add_argument("--noise-scale", type=float, help="multiplies the photogrammetry pixel noise")
    p.add_argument("--latency", type=int, help="photogrammetry latency [samples]")
    p.add_argument(
        "--dropout", type=float, help="probability of losing an object's measurement per sample"
    )
    p.add_argument("--seed", type=int, help="seed of every random draw")
    p.add_argument("--gains", choices=["sim", "exp"], help="gain preset (SPEC 7)")
    p.add_argument(
        "--duration", type=float, help="cut the course after S seconds (settle and hold still run)"
    )
    p.add_argument(
        "--plan-only", action="store_true", help="offline planning and feasibility only, no control"
    )
    return p


def _floats(text: str, option: str, n_min: int, n_max: int) -> tuple[float, ...]:
    parts = [s.strip() for s in text.split(",")]
    if not n_min <= len(parts) <= n_max:
        raise UsageError(
            f"{option} takes {n_min} to {n_max} comma-separated numbers, got {len(parts)}: '{text}'"
        )
    out = []
    for i, s in enumerate(parts, start=1):
        try:
            v = float(s)
        except ValueError:
            raise UsageError(f"{option}: value {i} ('{s}') is not a number") from None
        if not math.isfinite(v):
            raise UsageError(f"{option}: value {i} ('{s}') is not finite")
        out.append(v)
    return tuple(out)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario the options describe (preset first, then explicit options); raises UsageError."""
    sc = Scenario(preset=args.preset)
    if args.preset:
        sc = replace(sc, **PRESETS[args.preset])  # type: ignore[arg-type]
    if args.trajectory is not None:
        sc = replace(sc, trajectory=args.trajectory)
        if args.mandrel is None and args.trajectory in BUILTIN_TRAJECTORIES:
            sc = replace(sc, mandrel=BUILTIN_TRAJECTORIES[args.trajectory][0])
    if args.mandrel is not None:
        sc = replace(sc, mandrel=args.mandrel)
    if args.mandrel_units is not None:
        sc = replace(sc, mandrel_units=args.mandrel_units)
    if args.methods is not None:
        ms = tuple(m.strip() for m in args.methods.split(",") if m.strip())
        bad = [m for m in ms if m not in METHODS]
        if bad or not ms:
            raise UsageError(
                f"--methods: unknown method(s) {', '.join(bad) or '(none given)'}; choose from {','.join(METHODS)}"
            )
        sc = replace(sc, methods=tuple(dict.fromkeys(ms)))
    if args.calib_error is not None:
        v = _floats(args.calib_error, "--calib-error", 3, 6)
        sc = replace(sc, calib_error_mm_deg=tuple(list(v) + [0.0] * (6 - len(v))))  # type: ignore[arg-type]
    for opt, field_name, val in (
        ("--arm-error", "arm_error_mm", args.arm_error),
        ("--noise-scale", "noise_scale", args.noise_scale),
    ):
        if val is not None:
            if not (math.isfinite(val) and val >= 0.0):
                raise UsageError(f"{opt} must be a finite number >= 0, got {val}")
            sc = (
                replace(sc, arm_error_mm=float(val))
                if field_name == "arm_error_mm"
                else replace(sc, noise_scale=float(val))
            )
    if args.latency is not None:
        if args.latency < 0:
            raise UsageError(f"--latency must be >= 0 samples, got {args.latency}")
        sc = replace(sc, latency=args.latency)
    if args.dropout is not None:
        if not (math.isfinite(args.dropout) and 0.0 <= args.dropout < 1.0):
            raise UsageError(f"--dropout must be a probability in [0, 1), got {args.dropout}")
        sc = replace(sc, dropout=args.dropout)
    if args.seed is not None:
        sc = replace(sc, seed=args.seed)
    if args.gains is not None:
        sc = replace(sc, gains=args.gains)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise UsageError(f"--duration must be > 0 s, got {args.duration}")
        sc = replace(sc, duration_s=args.duration)
    return sc


class Loaded(NamedTuple):
    """A scenario's trajectory, mandrel and plan, built from the nominal cell."""

    cell: Cell
    trajectory: RelativeTrajectory
    mandrel: Mandrel | None
    plan: Plan
    warnings: list[str]


def load_scenario(sc: Scenario, cell: Cell | None = None) -> Loaded:
    """Trajectory (built-in or file), mandrel (built-in, file or none) and the OTP plan."""
    cell = cell or nominal_cell()
    if sc.trajectory in BUILTIN_TRAJECTORIES:
        traj = builtin_trajectory(sc.trajectory, DT)
    else:
        path = Path(sc.trajectory)
        if path.suffix.lower() not in (".csv", ".json"):
            raise UsageError(
                f"--trajectory: '{sc.trajectory}' is neither a built-in ({', '.join(BUILTIN_TRAJECTORIES)}) nor a .csv/.json file"
            )
        traj = load_trajectory(path, TrajectoryLimits(), DT).resample(DT)
    warnings: list[str] = []
    mandrel: Mandrel | None
    if sc.mandrel in BUILTIN_MANDRELS:
        mandrel = builtin_mandrel(sc.mandrel, cell)
    elif sc.mandrel in ("", "none"):
        mandrel = None
    else:
        loaded = load_mandrel_file(sc.mandrel, cell, MandrelPlacement(units=sc.mandrel_units))
        mandrel, warnings = loaded.mandrel, loaded.warnings
    return Loaded(cell, traj, mandrel, plan_otp(traj, OtpParams()), warnings)


def plan_report(ld: Loaded, report: FeasibilityReport) -> dict[str, object]:
    """The plan.json document (units in the keys)."""
    ff = report.first_failure
    return {
        "schema": 1,
        "trajectory": ld.trajectory.name,
        "mandrel": ld.mandrel.name if ld.mandrel else None,
        "dt_s": DT,
        "samples": len(ld.trajectory),
        "t_s": [round(float(t), 6) for t in ld.plan.t],
        "theta_d_rad": [round(float(v), 9) for v in ld.plan.theta_d],
        "p_dp": {
            "columns": ["x_m", "y_m", "z_m", "gamma_rad", "beta_rad", "alpha_rad"],
            "rows": [[round(float(v), 9) for v in row] for row in ld.plan.p_dp],
        },
        "feasible": report.feasible,
        "first_failure": None
        if ff is None
        else {"k": ff.k, "t_s": round(ff.t, 6), "kind": ff.kind, "detail": ff.detail},
        "findings": [
            {"k": f.k, "t_s": round(f.t, 6), "kind": f.kind, "detail": f.detail}
            for f in report.findings
        ],
        "visible_reflectors": {
            "platform": report.visible[:, 0].tolist(),
            "head": report.visible[:, 1].tolist(),
        },
        "q_arm_start_rad": [round(float(v), 9) for v in report.q_arm[0]]
        if np.all(np.isfinite(report.q_arm[0]))
        else None,
        "warnings": ld.warnings,
    }


def run_plan_only(sc: Scenario, out: Path) -> int:
    """OTP + feasibility; writes out/plan.json; prints a one-paragraph summary."""
    ld = load_scenario(sc)
    report = check_feasibility(
        ld.cell, ld.trajectory, ld.plan, ld.mandrel.mesh if ld.mandrel else None
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(plan_report(ld, report), indent=1))
    for w in ld.warnings:
        print(f"warning: {w}", file=sys.stderr)
    ff = report.first_failure
    verdict = (
        "feasible"
        if report.feasible
        else f"NOT feasible: first failure at sample {ff.k} (t = {ff.t:.2f} s), {ff.kind}: {ff.detail}"
        if ff
        else ""
    )
    print(
        f"{ld.trajectory.name} on {ld.mandrel.name if ld.mandrel else 'no mandrel'}: {len(ld.trajectory)} samples, {verdict}; {len(report.findings)} finding(s); wrote {out / 'plan.json'}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Headless entry point (called by app.py when --headless is given)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if not args.out:
            raise UsageError("--headless needs --out DIR (the folder for the report)")
        sc = scenario_from_args(args)
        out = Path(args.out)
        if args.plan_only:
            return run_plan_only(sc, out)
        from twin.run.experiment import (
            run_experiment,  # experiment imports this module: import late
        )

        return run_experiment(sc, out)
    except (TwinError, TrajectoryError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
        return 2
