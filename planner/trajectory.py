"""Relative manufacturing trajectories: the head tip's pose in F_ref over time (design.md §8).

``RelativeTrajectory`` holds times t [s] (N,) and poses (N, 6) [x, y, z, gamma, beta, alpha] in
[m, rad], angles unwrapped (continuous). ``resample(dt)`` puts it on the control grid: positions
linearly, orientations by spherical linear interpolation (``twin.model.rotation_arrays``), then back to continuous
ZYX angles. Velocities and accelerations are the finite differences the samples imply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from twin.model.errors import TwinError
from twin.model.rotation_arrays import (
    matrices_from_zyx,
    slerp_matrices,
    step_angles,
    zyx_from_matrices,
)

__all__ = [
    "TrajectoryError",
    "TrajectoryLimits",
    "RelativeTrajectory",
    "unwrap_euler",
    "MAX_RESAMPLED",
]

Vec = NDArray[np.float64]

MAX_RESAMPLED = 10_000_000
"""Most samples ``resample`` makes (250 times the course limit): a duration that would need
more is refused before an array of them is made."""


class TrajectoryError(TwinError, ValueError):
    """A trajectory is unusable; the message says what, where (file, line, column) and the fix."""


@dataclass(frozen=True)
class TrajectoryLimits:
    """What a relative trajectory may ask of the cell."""

    max_speed: float = 0.1
    """Largest head speed relative to the mandrel [m/s] (the paper's courses run at 0.02 m/s)."""
    max_accel: float = 1.0
    """Largest relative acceleration [m/s^2] after resampling to the control interval."""
    max_angle_step_deg: float = 10.0
    """Largest orientation change between two consecutive given samples [deg]: beyond it the
    interpolation between them is ambiguous (a flipped frame, a missing sample)."""
    max_samples: int = 40_000
    """Largest number of samples, as given and at the control interval (20 minutes at 30 ms: a
    course of 24 m at 20 mm/s). Planning one takes about a minute (1.3 ms per sample measured
    for the feasibility preview), so the web page stays responsive and a study stays bounded."""


def unwrap_euler(poses: Vec) -> Vec:
    """Copy of poses (N, 6) with the three angle columns unwrapped (no 2 pi jumps)."""
    out = np.array(poses, dtype=float, copy=True)
    out[:, 3:] = np.unwrap(out[:, 3:], axis=0)
    return out


@dataclass(frozen=True)
class RelativeTrajectory:
    """p^d_r,s(t): head tip pose in F_ref [m, rad] at strictly increasing times t [s]."""

    t: Vec
    """(N,) sample times [s], strictly increasing, starting anywhere."""
    poses: Vec
    """(N, 6) [x, y, z, gamma, beta, alpha] [m, rad], angles continuous."""
    name: str = "trajectory"
    """Where it came from (a built-in name or a file)."""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        p = np.asarray(self.poses, dtype=float)
        if t.ndim != 1 or p.shape != (len(t), 6):
            raise TrajectoryError(
                f"{self.name}: need t (N,) and poses (N, 6), got {t.shape} and {p.shape}"
            )
        if len(t) < 2:
            raise TrajectoryError(
                f"{self.name}: a trajectory needs at least 2 samples, got {len(t)}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise TrajectoryError(f"{self.name}: times and poses must be finite numbers")
        with np.errstate(over="ignore"):  # times of 1e308 and -1e308: their span is infinite
            steps = np.diff(t)
        if not math.isfinite(float(t[-1]) - float(t[0])):
            raise TrajectoryError(
                f"{self.name}: the times run from {t[0]:.3g} s to {t[-1]:.3g} s, a span no "
                "number holds; give the times in seconds from the course's start"
            )
        bad = np.flatnonzero(steps <= 0)
        if len(bad):
            raise TrajectoryError(
                f"{self.name}: time must increase strictly; sample {bad[0] + 1} (t = {t[bad[0] + 1]} s) "
                f"does not come after sample {bad[0]} (t = {t[bad[0]]} s)"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "poses", unwrap_euler(p))

    # ------------------------------------------------------------------ shape
    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def positions(self) -> Vec:
        """(N, 3) tip positions in F_ref [m]."""
        return self.poses[:, :3]

    def rotation_matrices(self) -> Vec:
        """(N, 3, 3) orientations R_ref_se (R = Rz(gamma) Ry(beta) Rx(alpha))."""
        return matrices_from_zyx(self.poses[:, 3:])

    def matrices(self) -> Vec:
        """(N, 4, 4) poses T_ref_se."""
        T = np.tile(np.eye(4), (len(self), 1, 1))
        T[:, :3, :3] = self.rotation_matrices()
        T[:, :3, 3] = self.positions
        return T

    # ------------------------------------------------------------------ derivatives
    def velocity(self) -> Vec:
        """(N, 3) linear velocity [m/s] by central differences (one-sided at the ends)."""
        return np.gradient(self.positions, self.t, axis=0)

    def speed(self) -> Vec:
        """(N,) speed [m/s]."""
        return np.linalg.norm(self.velocity(), axis=1)

    def acceleration(self) -> Vec:
        """(N, 3) linear acceleration [m/s^2]."""
        return np.gradient(self.velocity(), self.t, axis=0)

    def angle_steps_deg(self) -> Vec:
        """(N-1,) rotation angle between consecutive samples [deg]."""
        return np.degrees(step_angles(self.rotation_matrices()))

    def path_length(self) -> float:
        """Length of the tip's path [m]."""
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))

    # ------------------------------------------------------------------ resampling
    def resample(self, dt: float) -> RelativeTrajectory:
        """The trajectory on a uniform grid t0, t0 + dt, ... (last sample at or before the end)."""
        if not dt > 0:
            raise TrajectoryError(f"{self.name}: resampling interval must be > 0 s, got {dt}")
        steps = self.duration / dt
        if not steps < MAX_RESAMPLED:  # NaN and infinity included
            raise TrajectoryError(
                f"{self.name}: {self.duration:.3g} s at {dt:g} s steps is over "
                f"{MAX_RESAMPLED:,} samples; split the course"
            )
        n = int(math.floor(steps + 1e-9)) + 1
        tq = self.t[0] + dt * np.arange(n)
        pos = np.column_stack([np.interp(tq, self.t, self.positions[:, k]) for k in range(3)])
        R = slerp_matrices(self.t, self.rotation_matrices(), np.clip(tq, self.t[0], self.t[-1]))
        ang = zyx_from_matrices(R)
        # Continue the angles from the given first sample (as_euler wraps to (-pi, pi]).
        ang = np.unwrap(ang, axis=0)
        ang += np.round((self.poses[0, 3:] - ang[0]) / (2 * np.pi)) * 2 * np.pi
        return RelativeTrajectory(tq, np.hstack([pos, ang]), self.name)

    def check_limits(self, limits: TrajectoryLimits, dt: float) -> None:
        """Raise ``TrajectoryError`` naming the first sample over a limit (speed, accel, angle step)."""
        intervals = self.duration / dt
        # Counted in floats first: a duration of 1e308 s has no integer count of samples.
        n_grid = int(math.floor(intervals + 1e-9)) + 1 if intervals < 1e15 else -1
        if n_grid < 0:
            raise TrajectoryError(
                f"{self.name}: {self.duration:.3g} s of course is over {intervals:.3g} samples at "
                f"{dt * 1e3:.0f} ms, beyond the limit of {limits.max_samples} "
                f"({limits.max_samples * dt / 60:.0f} min of course); split the course, or "
                "check that the times are in seconds"
            )
        if n_grid < 2:
            raise TrajectoryError(
                f"{self.name}: the course lasts {self.duration:.3g} s, less than one "
                f"{dt * 1e3:.0f} ms control interval; a course needs at least two of its samples"
            )
        if max(len(self), n_grid) > limits.max_samples:
            raise TrajectoryError(
                f"{self.name}: {max(len(self), n_grid)} samples (at {dt * 1e3:.0f} ms for "
                f"{self.duration:.0f} s) exceed the limit of {limits.max_samples} "
                f"({limits.max_samples * dt / 60:.0f} min of course); split the course"
            )
        steps = self.angle_steps_deg()
        bad = np.flatnonzero(steps > limits.max_angle_step_deg)
        if len(bad):
            i = int(bad[0])
            raise TrajectoryError(
                f"{self.name}: orientation jumps {steps[i]:.1f} deg between samples {i} and {i + 1} "
                f"(t = {self.t[i]:.3f} s), more than {limits.max_angle_step_deg} deg; add samples in "
                "between or check for a flipped frame"
            )
        grid = self.resample(dt)
        sp = grid.speed()
        bad = np.flatnonzero(sp > limits.max_speed * (1 + 1e-9))
        if len(bad):
            i = int(bad[0])
            fix = "slow the course down (stretch its times)"
            if sp[i] > 100 * limits.max_speed:  # hundreds of times too fast: a unit, not a pace
                fix = (
                    f"{sp[i] / limits.max_speed:.0f} times the limit is more likely millimetres "
                    "read as metres: name the columns x_mm, y_mm, z_mm (CSV) or give "
                    '"length": "mm" (JSON); else ' + fix
                )
            raise TrajectoryError(
                f"{self.name}: speed {sp[i] * 1e3:.1f} mm/s at t = {grid.t[i]:.3f} s exceeds the limit of "
                f"{limits.max_speed * 1e3:.0f} mm/s; {fix}"
            )
        acc = np.linalg.norm(grid.acceleration(), axis=1)
        bad = np.flatnonzero(acc > limits.max_accel * (1 + 1e-9))
        if len(bad):
            i = int(bad[0])
            raise TrajectoryError(
                f"{self.name}: acceleration {acc[i]:.2f} m/s^2 at t = {grid.t[i]:.3f} s exceeds the limit of "
                f"{limits.max_accel} m/s^2; smooth the start, stop or corner there"
            )
