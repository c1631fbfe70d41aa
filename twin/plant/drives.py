"""The dynamic drives' model: one physics step of the 13 joints' velocities (design.md §5).

With a cell's timing (``PlantConfig.drives``, a ``TimingProfile``) each joint's velocity v does
not jump to its command u: at every physics step of h [s] it moves towards the command that has
arrived through a first-order lag of time constant tau, its change capped at accel_max h, and is
then clamped to the speed limit and so that the joint stays in its range over the step. The
transport delay before a command arrives is the stepping's business (twin/plant/joint_motion.py).

``drive_step`` is the numpy reference of the compiled step (twin/plant/_drives.c), with the same
arguments, written in place alike; the two agree bit for bit (tests/plant/test_drives.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from twin.model.timing import TimingProfile
from twin.native import kernel

__all__ = ["drive_gain_cap", "drive_step", "drive_stepper"]

Vec = NDArray[np.float64]

_KERNEL = kernel("drives")
"""The dynamic drives' step: the compiled one (twin/plant/_drives.c) or, where it was not built
or ``AFP_TWIN_REFERENCE`` chooses it, the numpy reference ``drive_step`` (twin.native); they
agree bit for bit (tested)."""


def drive_gain_cap(drives: TimingProfile, h: float) -> tuple[Vec, Vec]:
    """Per joint (13,: arm, cranks, stage): the drives' lag gain over one step of h [s] and their
    velocity change cap [rad/s]."""
    gain = np.empty(13)
    cap = np.empty(13)
    d = drives
    for sl, drive in ((slice(0, 6), d.arm), (slice(6, 12), d.cranks), (slice(12, 13), d.stage)):
        gain[sl] = (1.0 - math.exp(-h / drive.tau_s)) if drive.tau_s > 0 else 1.0
        cap[sl] = np.asarray(drive.accel_max) * h if drive.accel_max else np.inf
    return gain, cap


def drive_step(
    target: Vec,
    drive: Vec,
    gain: Vec,
    cap: Vec,
    vmax: Vec,
    lo: Vec,
    hi: Vec,
    q: Vec,
    h: float,
    speed: NDArray[np.bool_],
    pos: NDArray[np.bool_],
) -> None:
    """One physics step of h [s] of the drives (13,) [rad/s], in numpy: drive follows target
    through the lag gain, its change capped at cap, then is clamped to the speed limit vmax and
    so that q stays in [lo, hi] over the step. drive := the clamped velocity, q := q + drive h;
    speed, pos |= whether the speed or position clamp changed the velocity."""
    # All 13 joints in one go: gain is 1 - exp(-h / tau) (1 where tau = 0, so the step is the
    # error itself) and cap accel_max h (inf where uncapped, which clips nothing): the same
    # numbers as a drive-by-drive loop, in three array operations.
    step = (target - drive) * gain
    v = drive + np.minimum(np.maximum(step, -cap), cap)
    vs = np.minimum(np.maximum(v, -vmax), vmax)
    vp = np.minimum(np.maximum(vs, (lo - q) / h), (hi - q) / h)
    speed |= np.abs(vs - v) > 1e-12
    pos |= np.abs(vp - vs) > 1e-15
    drive[:] = vp
    q += vp * h


def drive_stepper() -> Callable[..., None]:
    """The drives' step that runs: the compiled one, or ``drive_step`` where it was not built or
    the reference is chosen (asked at every control interval: ``Kernel.reference()`` may change
    it)."""
    compiled = _KERNEL.module
    return drive_step if compiled is None else compiled.drive_step
