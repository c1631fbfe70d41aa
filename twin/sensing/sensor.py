"""Photogrammetry measurement (Sec. 2.4, Eq. 3-5): reflectors -> two pinhole views -> pose.

Per sample and object (the platform F_pe, the head F_se):

1. Eq. 4-5: the true pose places the object's *true* reflectors in F_ps.
2. Visibility: a reflector counts when it projects inside both images, faces both cameras within
   the retro-reflector cone, and both lines of sight are clear (the plant's batched ray test
   against robots, stage, rods and mandrel).
3. Eq. 3: each camera projects it with its intrinsics C_j; Gaussian pixel noise is added.
4. Each visible reflector is triangulated from its two noisy pixels (midpoint of the two rays).
5. The object's pose is the least-squares rigid fit (Kabsch) of the *model* reflector positions to
   the triangulated points, from at least ``min_reflectors`` of them; fewer gives a dropout for that
   object this sample, never a made-up pose.

The reflector model error of design.md §4 is here: the true reflectors are the model ones displaced by a
common tool offset (head only) and a per-reflector scatter, both seeded, so a perfect measurement
of the true reflectors still yields a pose off by the model error. Random dropouts remove an
object's measurement with a probability. The latency from exposure to controller is the
observer's (``twin.sensing.observer``): it decides when to expose and when a pose arrives.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.model.cell import Cell, Reflector
from twin.model.errors import CellConfigError
from twin.model.frames import se3_inv, transform_points, wrap_angle
from twin.model.lapack import svd
from twin.model.ranges import NumberRange
from twin.native import kernel
from twin.sensing.plant_view import PlantView

__all__ = [
    "NOISE_SCALE_RANGE",
    "DROPOUT_RANGE",
    "SensorConfig",
    "ObjectMeasurement",
    "Measurement",
    "PhotogrammetrySensor",
    "kabsch",
    "kabsch_many",
    "OBJECTS",
]

Vec = NDArray[np.float64]
OBJECTS = ("platform", "head")
"""Measured objects: the leader's platform (F_pe) and the fiber head (F_se)."""
NOISE_SCALE_RANGE = NumberRange(0.0, 100.0)
"""Accepted noise scale [-]: 100 is 2 px of noise, a badly focused camera; beyond, no fit holds."""
DROPOUT_RANGE = NumberRange(0.0, 0.95)
"""Accepted probability of losing an object's measurement per sample [-]."""
_KERNEL = kernel("sensor")
"""The arithmetic of ``measure``: the compiled module (twin/sensing/_measure.c) or, where it was
not built or ``AFP_TWIN_REFERENCE`` chooses it, the numpy reference of this file (twin.native).
The two agree to rounding (measured poses to 1e-12, tested), so a seed's run repeats to the last
digit only where the same one runs."""


@dataclass(frozen=True)
class SensorConfig:
    """Photogrammetry noise, visibility and injections."""

    pixel_noise_px: float = 0.02
    """Standard deviation of each image coordinate [px] at noise_scale 1 (sub-pixel centroiding of
    retro-reflective targets); at 2.8 m it gives about 0.03 mm lateral and 0.09 mm depth scatter
    per reflector."""
    noise_scale: float = 1.0
    """Multiplies pixel_noise_px [-] (the CLI's --noise-scale)."""
    visibility_cone_deg: float = 70.0
    """A reflector is seen only within this angle of its facing direction [deg]."""
    min_reflectors: int = 4
    """Fewest visible reflectors for a pose fit (>= 4, Sec. 2.4)."""
    dropout_prob: float = 0.0
    """Probability that an object's measurement is lost in a sample [-]."""
    reflector_error_m: float = 0.0
    """Std of each true reflector's displacement from its model position [m] (model error)."""
    tool_offset_error_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Common displacement of the true head reflectors from the model, in F_se [m]: the head's
    tool calibration error. The fit then reports the tip at this offset from the true tip."""
    los_margin_m: float = 0.003
    """Rays stop this far before the reflector so its own mounting surface does not hide it [m]."""
    seed: int = 0
    """Seed of the noise, dropout and model-error draws."""

    def __post_init__(self) -> None:
        NOISE_SCALE_RANGE.check("noise_scale", self.noise_scale)
        DROPOUT_RANGE.check("dropout_prob", self.dropout_prob)
        for name in ("pixel_noise_px", "reflector_error_m", "los_margin_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise CellConfigError(f"sensor: {name} must be finite and >= 0, got {v}")
        if not 0.0 < self.visibility_cone_deg <= 90.0:
            raise CellConfigError(
                f"sensor: visibility_cone_deg must be in (0, 90], got {self.visibility_cone_deg}"
            )
        if self.min_reflectors < 4:
            raise CellConfigError(
                f"sensor: min_reflectors must be >= 4 for a unique pose, got {self.min_reflectors}"
            )
        if not all(math.isfinite(v) for v in self.tool_offset_error_m):
            raise CellConfigError("sensor: tool_offset_error_m must be finite")

    @property
    def sigma_px(self) -> float:
        """Effective pixel noise [px]."""
        return self.pixel_noise_px * self.noise_scale


class ObjectMeasurement(NamedTuple):
    """One object's measurement in one sample."""

    T_ps_obj: Vec | None
    """(4, 4) measured pose in F_ps, or None on a dropout."""
    visible: NDArray[np.bool_]
    """(N,) which of the object's reflectors were seen by both cameras."""
    rms_residual_m: float
    """RMS distance of the fitted model to the triangulated points [m] (nan on a dropout)."""
    reason: str
    """'' when measured; why not otherwise ('3 reflectors visible (< 4)', 'random dropout')."""


class Measurement(NamedTuple):
    """Both objects' measurements for one sample (possibly delayed by the latency)."""

    platform: ObjectMeasurement
    """The leader's platform, pose of F_pe."""
    head: ObjectMeasurement
    """The fiber head, pose of F_se."""


def kabsch(model_o: Vec, measured_ps: Vec) -> Vec:
    """Least-squares rigid transform T_ps_o (4, 4) mapping model points (N, 3) onto measured (N, 3).

    Kabsch/Umeyama without scale: R = V U^T from the SVD of the cross-covariance (straight from
    LAPACK: numpy's wrapper costs far more than a 3 x 3 decomposition), with V's last row flipped
    when that would be a reflection, so R is a proper rotation even for noisy, nearly planar sets.
    """
    n = len(model_o)
    ca = model_o.sum(axis=0) / n
    cb = measured_ps.sum(axis=0) / n
    return _rigid_fit(ca, cb, (model_o - ca).T @ (measured_ps - cb))


def _rigid_fit(ca: Vec, cb: Vec, H: Vec) -> Vec:
    """``kabsch`` from its moments: the centroids ca, cb (3,) of model and measured points and
    their cross-covariance H (3, 3) = sum (model - ca)(measured - cb)^T."""
    U, _, Vt = svd(H)
    R = Vt.T @ U.T
    # det(R) written out (np.linalg.det and np.cross cost more than the SVD on a 3 x 3).
    m = R.tolist()
    det = (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )
    if det < 0.0:
        Vt[2] *= -1.0
        R = Vt.T @ U.T
    T = np.zeros((4, 4))
    T[3, 3] = 1.0
    T[:3, :3] = R
    T[:3, 3] = cb - R @ ca
    return T


def _too_few(n: int, k_min: int) -> str:
    """An object's dropout reason when n of its reflectors were seen, fewer than k_min."""
    return f"{n} reflectors visible (< {k_min})"


def kabsch_many(models_o: list[Vec], measured_ps: list[Vec]) -> list[Vec]:
    """``kabsch`` of several point sets."""
    return [kabsch(a, b) for a, b in zip(models_o, measured_ps, strict=True)]


class _Object:
    """Model and true reflector sets of one object, as arrays."""

    def __init__(self, reflectors: tuple[Reflector, ...], true_offsets: Vec) -> None:
        self.model = np.array([r.position for r in reflectors], dtype=float)
        self.true = self.model + true_offsets
        n = np.array([r.normal for r in reflectors], dtype=float)
        self.normals = n / np.linalg.norm(n, axis=1, keepdims=True)


class PhotogrammetrySensor:
    """The two-camera bar of a cell: ``measure(plant)`` returns this sample's ``Measurement``.

    Only ``measure`` reads the plant (true poses and ray tests), as the physics of measuring; what
    it returns is what a real C-Track would report.
    """

    def __init__(self, cell: Cell, config: SensorConfig | None = None) -> None:
        self.cell = cell
        self.config = cfg = config or SensorConfig()
        head, lead = cell.head.reflectors, cell.leader.reflectors
        for name, refl in (("head", head), ("platform", lead)):
            if len(refl) < cfg.min_reflectors:
                raise CellConfigError(
                    f"sensor: the {name} carries {len(refl)} reflectors; at least {cfg.min_reflectors} "
                    "are needed for a pose (add reflectors to the cell)"
                )
            pts = np.array([r.position for r in refl])
            if np.linalg.matrix_rank(pts - pts.mean(axis=0), tol=1e-4) < 3:
                raise CellConfigError(
                    f"sensor: the {name}'s reflectors are coplanar or collinear; spread them in 3D"
                )
        rng = np.random.default_rng([cfg.seed, 17])
        off_head = rng.normal(0.0, cfg.reflector_error_m, (len(head), 3)) + np.asarray(
            cfg.tool_offset_error_m
        )
        off_lead = rng.normal(0.0, cfg.reflector_error_m, (len(lead), 3))
        self._objects = {"platform": _Object(lead, off_lead), "head": _Object(head, off_head)}
        self._rng = np.random.default_rng([cfg.seed, 23])
        self._cos_cone = math.cos(math.radians(cfg.visibility_cone_deg))
        T_pb_ps = cell.sensor.T_pb_ps
        self.T_ps_pb = cell.sensor.T_ps_pb
        self._cams = []
        for cam in cell.sensor.cameras:
            T_ps_cam = cam.T_ps_cam
            self._cams.append(
                (
                    cam,
                    se3_inv(T_ps_cam),
                    T_ps_cam,
                    (T_pb_ps @ T_ps_cam)[:3, 3],
                    np.linalg.inv(cam.K),
                )
            )
        # Stacked camera data for the vectorised measurement.
        self._R_cam_ps = np.array([c[1][:3, :3] for c in self._cams])
        self._t_cam_ps = np.array([c[1][:3, 3] for c in self._cams])
        self._c_ps = np.array([c[2][:3, 3] for c in self._cams])
        self._c_pb = np.array([c[3] for c in self._cams])
        self._f = np.array([[c[0].fx, c[0].fy, c[0].cx, c[0].cy] for c in self._cams])
        self._size = np.array([[c[0].width, c[0].height] for c in self._cams], dtype=float)
        self._check_geometry()
        self._pack_compiled()

    def _pack_compiled(self) -> None:
        """The compiled measurement's inputs, packed once (layout: twin/sensing/_measure.c), and
        its output buffers, reused every sample."""
        op, oh = self._objects["platform"], self._objects["head"]
        T_pb_ps = self.cell.sensor.T_pb_ps
        self._params = np.concatenate(
            [
                self._R_cam_ps.ravel(),
                self._t_cam_ps.ravel(),
                self._c_ps.ravel(),
                self._f.ravel(),
                self._size.ravel(),
                [self._cos_cone],
                T_pb_ps[:3].ravel(),
                self._c_pb.ravel(),
                [self.config.los_margin_m],
            ]
        )
        self._stacked = np.ascontiguousarray(
            np.hstack([np.vstack([op.true, oh.true]), np.vstack([op.normals, oh.normals])])
        )
        self._model_all = np.vstack([op.model, oh.model])
        self._tri_cams = np.concatenate(
            [np.concatenate([c[4].ravel(), c[2][:3].ravel()]) for c in self._cams]
        )
        n = len(self._stacked)
        self._poses = np.empty((2, 12))
        self._pts = np.empty((n, 3))
        self._uv = np.empty((2, n, 2))
        self._ok = np.empty(n, np.uint8)
        self._from = np.empty((2 * n, 3))
        self._to = np.empty((2 * n, 3))
        self._moments = np.empty((2, 15))
        self._none_blocked = np.zeros(0, bool)
        self._uv_vis = np.empty((2, n, 2))  # the visible reflectors' pixels, packed
        self._model_vis = np.empty((n, 3))  # and their model points
        self._tri_vis = np.empty((n, 3))  # and their triangulated points

    def _project(self, pts_ps: Vec) -> tuple[Vec, Vec, NDArray[np.bool_]]:
        """Eq. 3 for both cameras: pixels u, v (2, n) of points (n, 3) in F_ps, and whether each
        lies in front of the camera and inside its image (2, n)."""
        pc = np.einsum("cij,nj->cni", self._R_cam_ps, pts_ps) + self._t_cam_ps[:, None, :]
        z = pc[:, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self._f[:, 0:1] * pc[:, :, 0] / z + self._f[:, 2:3]
            v = self._f[:, 1:2] * pc[:, :, 1] / z + self._f[:, 3:4]
        inside = (z > 0) & (u >= 0) & (u < self._size[:, 0:1]) & (v >= 0) & (v < self._size[:, 1:2])
        return u, v, inside

    def _facing(self, pts_ps: Vec, normals_ps: Vec) -> NDArray[np.bool_]:
        """(2, n): each reflector faces each camera within the visibility cone."""
        to_cam = self._c_ps[:, None, :] - pts_ps[None]
        return np.einsum("nj,cnj->cn", normals_ps, to_cam) > self._cos_cone * np.linalg.norm(
            to_cam, axis=2
        )

    def _check_geometry(self) -> None:
        """Both cameras must see the platform and the head region at home: else the bar is misplaced."""
        lr = self.cell.leader
        targets = {
            "platform centre": np.array([0.0, 0.0, lr.home_height_m]),
            "course region": np.array([0.0, 0.0, lr.home_height_m + 0.25]),
        }
        for what, p_pb in targets.items():
            _, _, inside = self._project(transform_points(self.T_ps_pb, p_pb))
            for (cam, *_), ok in zip(self._cams, inside[:, 0], strict=True):
                if not ok:
                    raise CellConfigError(
                        f"sensor: the {cam.name} camera cannot see the {what} ({p_pb.tolist()} m in F_pb); "
                        "move the sensor bar (eye_pb, target_pb) so it looks at the cell"
                    )

    # ------------------------------------------------------------------ measuring
    def measure(self, plant: PlantView) -> Measurement:
        """Measure both objects at the plant's current state; returns the (possibly delayed) result."""
        T_ps_pb = self.T_ps_pb
        T_pe = T_ps_pb @ plant.T_pb_pe()
        T_se = T_ps_pb @ plant.T_pb_se()
        compiled = _KERNEL.module
        if compiled is not None:
            return self._drop(self._measure_compiled(compiled, plant, T_pe, T_se))
        op, oh = self._objects["platform"], self._objects["head"]
        # True reflectors and their facing directions in F_ps, both objects stacked: (n, 3).
        pts = np.vstack(
            [op.true @ T_pe[:3, :3].T + T_pe[:3, 3], oh.true @ T_se[:3, :3].T + T_se[:3, 3]]
        )
        nrm = np.vstack([op.normals @ T_pe[:3, :3].T, oh.normals @ T_se[:3, :3].T])
        n_all = len(pts)
        u, v, inside = self._project(pts)  # both cameras at once
        ok = np.all(inside & self._facing(pts, nrm), axis=0)
        # Lines of sight, only for the candidates, both cameras in one batch (in F_pb).
        idx = np.flatnonzero(ok)
        if len(idx):
            T_pb_ps = self.cell.sensor.T_pb_ps
            p_pb = pts[idx] @ T_pb_ps[:3, :3].T + T_pb_ps[:3, 3]
            d = p_pb[None] - self._c_pb[:, None, :]  # (2, m, 3)
            to = (
                p_pb[None] - d / np.linalg.norm(d, axis=2, keepdims=True) * self.config.los_margin_m
            )
            fr = np.repeat(self._c_pb, len(idx), axis=0)
            hits = plant.lines_blocked(fr, to.reshape(-1, 3))
            ok[idx[hits[: len(idx)] | hits[len(idx) :]]] = False
        sel = np.flatnonzero(ok)
        uv = np.stack([u[:, sel], v[:, sel]], axis=2)  # (2, m, 2) pixels of the visible points
        sigma = self.config.sigma_px
        if sigma > 0:
            uv = uv + self._rng.normal(0.0, sigma, uv.shape)
        tri = np.full((n_all, 3), np.nan)
        if len(sel):
            tri[sel] = self._triangulate([uv[0], uv[1]])
        n_p = len(op.model)
        m = Measurement(*self._fit_both((op, oh), (ok[:n_p], ok[n_p:]), (tri[:n_p], tri[n_p:])))
        return self._drop(m)

    def _measure_compiled(
        self, compiled: ModuleType, plant: PlantView, T_pe: Vec, T_se: Vec
    ) -> Measurement:
        """``measure``'s steps with the compiled arithmetic: the same draws of the same random
        numbers in the same order; the rigid fits by Horn's quaternion method, which gives the
        rotation of the reference's SVD to rounding (twin/sensing/_measure.c)."""
        n_p = len(self._objects["platform"].model)
        n = len(self._stacked)
        self._poses[0] = T_pe[:3].ravel()
        self._poses[1] = T_se[:3].ravel()
        m = compiled.geometry(
            self._params, self._stacked, self._poses, n, n_p, self._pts, self._uv, self._ok,
            self._from, self._to,
        )  # fmt: skip
        blocked = self._none_blocked
        if m:
            hits = plant.lines_blocked(self._from[: 2 * m], self._to[: 2 * m])
            blocked = hits[:m] | hits[m:]
        k = m - int(np.count_nonzero(blocked))  # visible: seen by both cameras, unblocked
        sigma = self.config.sigma_px
        noise = self._rng.normal(0.0, sigma, (2, k, 2)) if sigma > 0 else self._uv
        uv, model, tri = self._uv_vis, self._model_vis, self._tri_vis
        split = compiled.select(
            self._ok, n, n_p, m, blocked, self._uv, sigma > 0, noise, self._model_all, uv, model
        )  # the visible ones in order, platform's first; ok := visible
        compiled.triangulate(self._tri_cams, uv, model, k, split, tri, self._moments)
        ok = self._ok.view(bool)
        k_min = self.config.min_reflectors
        out = []
        for i, (lo, hi, vis) in enumerate(((0, split, ok[:n_p]), (split, k, ok[n_p:]))):
            if hi - lo < k_min:
                out.append(ObjectMeasurement(None, vis.copy(), math.nan, _too_few(hi - lo, k_min)))
                continue
            T = np.empty((4, 4))
            rms = compiled.fit(self._moments, i, model, tri, lo, hi, T)
            out.append(ObjectMeasurement(T, vis.copy(), rms, ""))
        return Measurement(*out)

    def _triangulate(self, pix: list[Vec]) -> Vec:
        """Midpoint of the two viewing rays of each point's noisy pixels, in F_ps (N, 3) [m]."""
        (_, _, T0, _, Kinv0), (_, _, T1, _, Kinv1) = self._cams
        ones = np.ones((len(pix[0]), 1))
        d0 = (np.hstack([pix[0], ones]) @ Kinv0.T) @ T0[:3, :3].T
        d1 = (np.hstack([pix[1], ones]) @ Kinv1.T) @ T1[:3, :3].T
        c0, c1 = T0[:3, 3], T1[:3, 3]
        w = c0 - c1
        a = np.einsum("ij,ij->i", d0, d0)
        b = np.einsum("ij,ij->i", d0, d1)
        c = np.einsum("ij,ij->i", d1, d1)
        dd = d0 @ w
        e = d1 @ w
        den = a * c - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (b * e - c * dd) / den
            t = (a * e - b * dd) / den
        return 0.5 * ((c0 + s[:, None] * d0) + (c1 + t[:, None] * d1))

    def _fit_both(
        self,
        objs: tuple[_Object, _Object],
        vis: tuple[NDArray[np.bool_], NDArray[np.bool_]],
        tri: tuple[Vec, Vec],
    ) -> list[ObjectMeasurement]:
        """Each object's rigid fit of its visible reflectors (one stacked SVD for both)."""
        k_min = self.config.min_reflectors
        out: list[ObjectMeasurement | None] = [None, None]
        fit, models, points = [], [], []
        for i, (o, v, t) in enumerate(zip(objs, vis, tri, strict=True)):
            n = int(v.sum())
            if n < k_min:
                out[i] = ObjectMeasurement(None, v.copy(), math.nan, _too_few(n, k_min))
            else:
                fit.append(i)
                models.append(o.model[v])
                points.append(t[v])
        if fit:
            for i, T, model, pts in zip(
                fit, kabsch_many(models, points), models, points, strict=True
            ):
                res = transform_points(T, model) - pts
                rms = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
                out[i] = ObjectMeasurement(T, vis[i].copy(), rms, "")
        return [m for m in out if m is not None]

    def _drop(self, m: Measurement) -> Measurement:
        p = self.config.dropout_prob
        if p <= 0.0:
            return m
        objs = []
        for om in m:
            if om.T_ps_obj is not None and self._rng.random() < p:
                om = ObjectMeasurement(None, om.visible, math.nan, "random dropout")
            objs.append(om)
        return Measurement(*objs)

    def no_measurement(self, reason: str) -> Measurement:
        """A sample without a pose of either object (nothing seen), for the given reason."""
        return Measurement(
            *(
                ObjectMeasurement(None, np.zeros(len(o.model), bool), math.nan, reason)
                for o in (self._objects["platform"], self._objects["head"])
            )
        )

    def pose_covariance(self, obj: str, T_ps_obj: Vec, to_coords: Callable[[Vec], Vec]) -> Vec:
        """Covariance (6, 6) of ``to_coords(measured pose)`` for ``obj`` at pose T_ps_obj (4, 4).

        First-order propagation of the configured pixel noise: Sigma = sigma_px^2 J J^T, with J the
        derivative of triangulation + rigid fit + coordinates w.r.t. all pixel coordinates of the
        reflectors visible there (field of view and cone; occlusion is not considered).
        """
        o = self._objects[obj]
        pts = transform_points(T_ps_obj, o.model)
        u, v, inside = self._project(pts)
        ok = np.all(inside & self._facing(pts, o.normals @ T_ps_obj[:3, :3].T), axis=0)
        pix = [np.column_stack([u[j], v[j]]) for j in range(2)]
        if ok.sum() < self.config.min_reflectors:
            raise CellConfigError(
                f"sensor: only {int(ok.sum())} of the {obj}'s reflectors face both cameras at its home "
                f"pose (need {self.config.min_reflectors}); turn the reflectors or move the sensor bar"
            )
        model = o.model[ok]
        base = [p[ok] for p in pix]

        # Central differences of every pixel coordinate; all the perturbed fits in one batch.
        h = 1e-3  # [px]
        sets = []
        for j in range(2):
            for i in range(len(model)):
                for c in range(2):
                    plus = [b.copy() for b in base]
                    minus = [b.copy() for b in base]
                    plus[j][i, c] += h
                    minus[j][i, c] -= h
                    sets += [plus, minus]
        fits = kabsch_many([model] * len(sets), [self._triangulate(px) for px in sets])
        cols = []
        for T_plus, T_minus in zip(fits[0::2], fits[1::2], strict=True):
            d = to_coords(T_plus) - to_coords(T_minus)
            d[3:] = wrap_angle(d[3:])
            cols.append(d / (2 * h))
        J = np.column_stack(cols)
        return self.config.sigma_px**2 * (J @ J.T)

    def reflector_counts(self) -> dict[str, int]:
        """Number of reflectors per object."""
        return {k: len(o.model) for k, o in self._objects.items()}

    def model_points(self, obj: str) -> Vec:
        """Model reflector positions (N, 3) of 'platform' (F_pe) or 'head' (F_se) [m]."""
        return self._objects[obj].model.copy()

    def model_normals(self, obj: str) -> Vec:
        """Model reflector facing directions (N, 3) in the object frame."""
        return self._objects[obj].normals.copy()
