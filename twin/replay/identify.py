"""Identification of a cell's errors from its log: the serial base's calibration error, the
photogrammetry bar's pose error and the measurement latency, by robust nonlinear least squares
on every measurement (design.md §17).

The model of a measurement that arrived at time a, latency L before it exposed:

    T_ps_pe = inv(T_pb_ps(bar)) FK_rss(q_c(a - L))                      (the platform)
    T_ps_se = inv(T_pb_ps(bar)) T_pb_sb(base) FK_arm(q_a(a - L))        (the head)

with the encoders interpolated in time (forward kinematics at each joint sample once, poses
between them linear in position and spherical in rotation), the base error as the twin injects
it (true base = nominal moved by dx, dy, dz along F_pb and turned by Rz Ry Rx about its origin)
and the bar's error the same way about its nominal pose. ``scipy.optimize.least_squares``
minimises the residuals (positions and rotation vectors, each scaled by its noise, found from a
first pass) with a soft-L1 loss, so a few bad measurements do not pull the answer; each estimate's
1-sigma comes from the Jacobian at the solution. A quantity whose 1-sigma is beyond what would make
it useful, or that moves with another so the log cannot tell them apart, is reported as "cannot
tell", never given a value. The arm's own kinematic error is not estimated (its offsets are
dozens of numbers that a calibration needs a dedicated motion for); the base estimate takes up
what of it shows as a rigid offset.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from twin.kinematics.rss import rss_fk
from twin.kinematics.serial import arm_fk
from twin.logs import CellLog, CellLogError
from twin.model.cell import Cell
from twin.model.rotation_arrays import matrices_from_zyx, slerp_matrices
from twin.replay.measured import transforms

__all__ = ["Identified", "Estimate", "identify", "PARAMETERS", "TELL_LIMITS"]

Vec = NDArray[np.float64]

PARAMETERS = (
    ("base_dx", "mm"),
    ("base_dy", "mm"),
    ("base_dz", "mm"),
    ("base_rx", "deg"),
    ("base_ry", "deg"),
    ("base_rz", "deg"),
    ("bar_dx", "mm"),
    ("bar_dy", "mm"),
    ("bar_dz", "mm"),
    ("bar_rx", "deg"),
    ("bar_ry", "deg"),
    ("bar_rz", "deg"),
    ("latency", "ms"),
)
"""The unknowns, in the order of the solution vector, with the units they are reported in."""
TELL_LIMITS = {"mm": 0.5, "deg": 0.05, "ms": 5.0}
"""A 1-sigma beyond these is an estimate the log cannot tell (in the reported units)."""
_SCALE = {"mm": 1e3, "deg": math.degrees(1.0), "ms": 1e3}
"""SI (m, rad, s) to the reported units."""
_CORRELATED = 0.995
"""Two estimates more correlated than this cannot be told apart."""
LATENCY_SEARCH_S = (0.0, 0.6)
"""The latencies searched [s] (the twin's range)."""


class Estimate(NamedTuple):
    """One identified quantity."""

    name: str
    """'base_dx' ... 'latency'."""
    unit: str
    """'mm', 'deg' or 'ms'."""
    value: float | None
    """The estimate (None: the log cannot tell)."""
    sigma: float
    """Its 1-sigma (inf where it cannot be told)."""
    why: str = ""
    """Why it cannot be told ('' when it can)."""


class Identified(NamedTuple):
    """What identification found."""

    estimates: tuple[Estimate, ...]
    """Every unknown, in ``PARAMETERS``' order."""
    residual_before: dict[str, float]
    """RMS of the residuals with the nominal cell and the log's own latency stamps [mm, deg]."""
    residual_after: dict[str, float]
    """RMS of the residuals at the solution [mm, deg]."""
    measurements: int
    """Object measurements used."""
    stamped_latency_ms: float | None
    """The latency the log's own exposure stamps say (median arrival minus exposure) [ms]."""

    def get(self, name: str) -> Estimate:
        """One estimate by name."""
        return next(e for e in self.estimates if e.name == name)

    def document(self) -> dict[str, Any]:
        """summary.json's ``identified`` block."""
        return {
            "estimates": {
                e.name: {
                    "value": e.value,
                    "sigma": e.sigma if math.isfinite(e.sigma) else None,
                    "unit": e.unit,
                    **({"cannot_tell": e.why} if e.value is None else {}),
                }
                for e in self.estimates
            },
            "residual_before": self.residual_before,
            "residual_after": self.residual_after,
            "measurements": self.measurements,
            "stamped_latency_ms": self.stamped_latency_ms,
        }


def _moved(T_nominal: Vec, d: Vec) -> Vec:
    """A pose moved by d = (dx, dy, dz [m], rx, ry, rz [rad]) as the twin's injection moves the
    base: translation along the parent's axes, then turned about its own origin."""
    T = np.array(T_nominal, float)
    R_err = matrices_from_zyx([[d[5], d[4], d[3]]])[0]
    T[:3, :3] = R_err @ T[:3, :3]
    T[:3, 3] = T[:3, 3] + d[:3]
    return T


def _log_rot(R: Vec) -> Vec:
    """(N, 3) rotation vectors of rotations (N, 3, 3), small angles exact to rounding."""
    c = np.clip((np.einsum("nii->n", R) - 1.0) * 0.5, -1.0, 1.0)
    th = np.arccos(c)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    k = np.where(th < 1e-6, 0.5, th / (2.0 * np.sin(np.maximum(th, 1e-12))))
    return v * k[:, None]


class _Chains:
    """Forward kinematics at every joint sample, and poses between them."""

    def __init__(self, log: CellLog, cell: Cell) -> None:
        self.t = log.t_s
        T = None
        pe = []
        for q in log.q_cranks:
            T = rss_fk(cell.leader, q, T)
            pe.append(T)
        self.pe = np.asarray(pe)
        self.se = np.asarray([arm_fk(cell.arm, cell.head, q) for q in log.q_arm])

    def at(self, which: str, tq: Vec) -> Vec:
        """(M, 4, 4) the chain's pose at times tq (clipped to the log's span)."""
        T = self.pe if which == "platform" else self.se
        tt = np.clip(tq, self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, len(self.t) - 2)
        f = ((tt - self.t[i]) / (self.t[i + 1] - self.t[i]))[:, None]
        out = np.zeros((len(tt), 4, 4))
        out[:, :3, 3] = (1 - f) * T[i, :3, 3] + f * T[i + 1, :3, 3]
        out[:, :3, :3] = slerp_matrices(self.t, T[:, :3, :3], tt)
        out[:, 3, 3] = 1.0
        return out


def identify(log: CellLog, cell: Cell) -> Identified:
    """Estimate the base and bar errors and the latency of the log's cell (``cell``: the nominal
    one the log was made on)."""
    used = {o: log.measured(o) for o in ("platform", "head")}
    if used["platform"].sum() + used["head"].sum() < 20:
        raise CellLogError(f"{log.source}: fewer than 20 measured poses; nothing to identify")
    chains = _Chains(log, cell)
    meas = {o: transforms(log.pose_ps[o][used[o]]) for o in used}
    arrival = {o: log.arrival_s[used[o]] for o in used}
    T_pb_ps0 = cell.sensor.T_pb_ps
    T_pb_sb0 = cell.T_pb_sb
    stamped = float(np.median(log.arrival_s - log.exposure_s)) if log.n_measurements else None

    def predicted(x: Vec) -> dict[str, Vec]:
        X = np.linalg.inv(_moved(T_pb_ps0, x[6:12]))  # T_ps_pb of the moved bar
        Y = _moved(T_pb_sb0, x[0:6])
        L = x[12]
        return {
            "platform": X @ chains.at("platform", arrival["platform"] - L),
            "head": (X @ Y) @ chains.at("head", arrival["head"] - L),
        }

    def parts(x: Vec) -> dict[str, tuple[Vec, Vec]]:
        """Per object, (position residual [m], rotation residual [rad]), each (M, 3)."""
        out = {}
        for o, P in predicted(x).items():
            M = meas[o]
            dp = M[:, :3, 3] - P[:, :3, 3]
            dr = _log_rot(np.einsum("nji,njk->nik", P[:, :3, :3], M[:, :3, :3]))
            out[o] = (dp, dr)
        return out

    scale = {"p": 1e-4, "r": 1e-4}  # [m], [rad]: a first guess of the noise, refined below

    def residuals(x: Vec) -> Vec:
        r = []
        for dp, dr in parts(x).values():
            r += [(dp / scale["p"]).ravel(), (dr / scale["r"]).ravel()]
        return np.concatenate(r)

    def rms(x: Vec) -> dict[str, float]:
        out = {}
        for o, (dp, dr) in parts(x).items():
            out[f"{o}_position_mm"] = float(np.sqrt(np.mean(np.sum(dp**2, axis=1)))) * 1e3
            out[f"{o}_rotation_deg"] = math.degrees(float(np.sqrt(np.mean(np.sum(dr**2, axis=1)))))
        return out

    x0 = np.zeros(13)
    x0[12] = stamped if stamped is not None and 0 <= stamped <= 0.6 else 0.03
    before = rms(x0)
    lo = np.r_[np.full(12, -np.inf), LATENCY_SEARCH_S[0]]
    hi = np.r_[np.full(12, np.inf), LATENCY_SEARCH_S[1]]
    x = x0
    for _ in range(2):  # the second pass with the noise the first one found
        fit = least_squares(
            residuals, x, bounds=(lo, hi), loss="soft_l1", f_scale=3.0, x_scale="jac"
        )
        x = fit.x
        dps = np.concatenate([p.ravel() for p, _ in parts(x).values()])
        drs = np.concatenate([r.ravel() for _, r in parts(x).values()])
        scale = {"p": max(float(np.std(dps)), 1e-7), "r": max(float(np.std(drs)), 1e-7)}
    fit = least_squares(residuals, x, bounds=(lo, hi), loss="soft_l1", f_scale=3.0, x_scale="jac")
    x = fit.x
    estimates = _estimates(x, fit.jac, fit.fun)
    return Identified(
        tuple(estimates),
        before,
        rms(x),
        int(sum(len(v) for v in meas.values())),
        None if stamped is None else stamped * 1e3,
    )


def _estimates(x: Vec, J: Vec, r: Vec) -> list[Estimate]:
    """Each estimate with its 1-sigma, or 'cannot tell' (large sigma, or moving with another)."""
    m, n = J.shape
    s2 = float(np.sum(r**2)) / max(m - n, 1)
    JTJ = J.T @ J
    U, sv, _ = np.linalg.svd(JTJ)
    tiny = sv < sv[0] * 1e-12
    inv_sv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv))
    cov = (U * inv_sv) @ U.T * s2
    null = U[:, tiny]  # directions the log does not see at all
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sigma, sigma)
    out = []
    for j, (name, unit) in enumerate(PARAMETERS):
        k = _SCALE[unit]
        sig = sigma[j] * k
        why = ""
        if null.shape[1] and float(np.linalg.norm(null[j])) > 1e-3:
            why = "the log does not move it at all (no motion that shows it)"
            sig = math.inf
        elif not math.isfinite(sig) or sig > TELL_LIMITS[unit]:
            why = f"1-sigma {sig:.3g} {unit}, beyond {TELL_LIMITS[unit]:g} {unit}"
        else:
            others = [
                PARAMETERS[i][0]
                for i in range(n)
                if i != j and math.isfinite(corr[j, i]) and abs(corr[j, i]) > _CORRELATED
            ]
            if others:
                why = f"moves with {', '.join(others)} in this log (correlation > {_CORRELATED})"
        out.append(Estimate(name, unit, None if why else float(x[j] * k), sig, why))
    return out
