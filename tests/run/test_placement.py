"""twin/run/placement.py: placement deviations against analytic answers, on the built-ins, and a ply."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from planner.surface import Surface
from twin.model.frames import pose_from_T
from twin.model.tow import TowSpec
from twin.run import placement as placement_module
from twin.run.phases import COURSE
from twin.run.placement import placement, ply_gaps

DT = 0.03
TOW = TowSpec()


def _poses(P: np.ndarray, t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Head poses on a course: z_se = -n, x_se = t, y_se = z x x."""
    out = []
    for p, x, nn in zip(P, t, n, strict=True):
        z = -nn
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        T[:3, 3] = p
        out.append(pose_from_T(T))
    return np.array(out)


def _facet_ring(sections: int, radius: float, z0: float, per_facet: int = 8):
    """Points on the facets of trimesh's cylinder (between its vertices), with each facet's
    outward normal and chord direction: a course exactly on a coarse mesh."""
    P, t, n = [], [], []
    ang = np.linspace(0, 2 * np.pi, sections + 1)
    for a0, a1 in zip(ang[:-1], ang[1:], strict=True):
        v0 = radius * np.array([np.cos(a0), np.sin(a0), 0.0])
        v1 = radius * np.array([np.cos(a1), np.sin(a1), 0.0])
        d = (v1 - v0) / np.linalg.norm(v1 - v0)
        nn = np.cross(d, [0, 0, 1.0])
        nn /= np.linalg.norm(nn)
        for f in np.linspace(0.1, 0.9, per_facet):
            P.append(v0 + f * (v1 - v0) + [0, 0, z0])
            t.append(d)
            n.append(nn)
    return np.array(P), np.array(t), np.array(n)


def _place(desired: np.ndarray, true: np.ndarray, mesh: trimesh.Trimesh, tow: TowSpec = TOW):
    phase = np.full(len(desired), COURSE)
    return placement(desired, true, phase, Surface(mesh), tow, DT)


def _moved(poses: np.ndarray, dp: np.ndarray | None = None, rot=None) -> np.ndarray:  # type: ignore[no-untyped-def]
    out = poses.copy()
    if dp is not None:
        out[:, :3] += dp
    if rot is not None:
        R = Rotation.from_euler("ZYX", poses[:, 3:])
        out[:, 3:] = (
            (rot * R).as_euler("ZYX")
            if not callable(rot)
            else [(rot(i) * R[i]).as_euler("ZYX") for i in range(len(poses))]
        )
    return out


@pytest.fixture(scope="module")
def coarse() -> tuple[trimesh.Trimesh, np.ndarray, np.ndarray]:
    """A 12-sided cylinder and a ring course laid on its facets."""
    mesh = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=12)
    P, t, n = _facet_ring(12, 0.05, 0.02)
    return mesh, _poses(P, t, n), n


def test_an_axial_error_on_a_cylinder_ring_is_a_lateral_deviation(coarse) -> None:  # type: ignore[no-untyped-def]
    """On the 12-sided cylinder a 0.5 mm shift along the axis reads as 0.5 mm lateral (to 1e-9 mm),
    nothing normal, along or angular."""
    mesh, d, _ = coarse
    pl = _place(d, _moved(d, np.array([0, 0, 0.5e-3])), mesh)
    np.testing.assert_allclose(pl.values["lateral_mm"], 0.5, atol=1e-9)
    for q in ("normal_mm", "along_mm", "fiber_angle_deg", "tilt_deg"):
        np.testing.assert_allclose(pl.values[q], 0.0, atol=1e-9)
    assert pl.summary["within_tolerance_pct"] == pytest.approx(100.0)


def test_a_radial_error_is_a_normal_deviation_and_lift_off_beyond_the_stroke(coarse) -> None:  # type: ignore[no-untyped-def]
    """Out along each facet's normal by 3 mm: normal = +3 mm everywhere, counted as lift-off
    (the 4 mm stroke absorbs 2 mm); 1 mm into the part: -1 mm, within tolerance."""
    mesh, d, n = coarse
    out = _place(d, _moved(d, 3e-3 * n), mesh)
    np.testing.assert_allclose(out.values["normal_mm"], 3.0, atol=1e-9)
    np.testing.assert_allclose(out.values["lateral_mm"], 0.0, atol=1e-9)
    assert out.summary["lift_off_pct"] == pytest.approx(100.0)
    assert out.summary["within_tolerance_pct"] == pytest.approx(0.0)
    inside = _place(d, _moved(d, -1e-3 * n), mesh)
    np.testing.assert_allclose(inside.values["normal_mm"], -1.0, atol=1e-9)
    assert inside.summary["into_part_pct"] == 0.0 and inside.summary["within_tolerance_pct"] == 100


def test_turns_about_the_normal_and_the_course_are_fiber_angle_and_tilt(coarse) -> None:  # type: ignore[no-untyped-def]
    """The head turned 1.5 deg about the surface normal reads 1.5 deg of fiber angle; turned
    4 deg about the course direction, 4 deg of tilt (beyond its 3 deg tolerance)."""
    mesh, d, n = coarse
    R = Rotation.from_euler("ZYX", d[:, 3:]).as_matrix()
    yaw = [Rotation.from_rotvec(np.radians(1.5) * n[i]) for i in range(len(d))]
    pl = _place(d, _moved(d, rot=lambda i: yaw[i]), mesh)
    np.testing.assert_allclose(pl.values["fiber_angle_deg"], 1.5, atol=1e-6)
    np.testing.assert_allclose(pl.values["tilt_deg"], 0.0, atol=1e-6)
    roll = [Rotation.from_rotvec(np.radians(4.0) * R[i][:, 0]) for i in range(len(d))]
    pl = _place(d, _moved(d, rot=lambda i: roll[i]), mesh)
    np.testing.assert_allclose(pl.values["tilt_deg"], 4.0, atol=1e-6)
    np.testing.assert_allclose(pl.values["fiber_angle_deg"], 0.0, atol=1e-6)
    assert pl.summary["worst"]["quantity"] == "tilt_deg"
    assert pl.summary["roller_edge_press_mm"] == pytest.approx(6.35 * np.sin(np.radians(4)))


def test_on_a_flat_plate_the_axes_are_the_plate_s() -> None:
    """A straight course along x on a plate's top: y error is lateral (b = n x t = +y), z error is
    normal, and a time lag is along-course only."""
    plate = trimesh.creation.box(extents=(0.4, 0.2, 0.01))  # top face at z = 0.005
    x = np.linspace(-0.1, 0.1, 201)
    P = np.column_stack([x, np.zeros_like(x), np.full_like(x, 0.005)])
    t = np.tile([1.0, 0, 0], (len(x), 1))
    n = np.tile([0, 0, 1.0], (len(x), 1))
    d = _poses(P, t, n)
    pl = _place(d, _moved(d, np.array([0.0, 0.3e-3, 0.8e-3])), plate)
    np.testing.assert_allclose(pl.values["lateral_mm"], 0.3, atol=1e-9)
    np.testing.assert_allclose(pl.values["normal_mm"], 0.8, atol=1e-9)
    lag = d.copy()
    lag[5:, :3] = d[:-5, :3]  # 5 samples late: 5 mm behind
    pl = _place(d, lag, plate)
    np.testing.assert_allclose(pl.values["along_mm"][5:], -5.0, atol=1e-9)
    np.testing.assert_allclose(pl.values["lateral_mm"], 0.0, atol=1e-9)


def test_neighbouring_courses_give_their_gap_and_overlap() -> None:
    """Two rings one tow width apart laid exactly have no gap; the second 0.5 mm further away
    has a 0.5 mm gap, 0.5 mm closer a 0.5 mm overlap; with 0.3 mm tolerances 0 % hold."""
    mesh = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=12)
    w = TOW.tow_width_mm * 1e-3
    P, t, n = _facet_ring(12, 0.05, 0.0)
    a = _poses(P, t, n)
    b = _poses(P + [0, 0, w], t, n)
    pa = _place(a, a, mesh)
    for shift, gap in ((0.0, 0.0), (0.5e-3, 0.5), (-0.5e-3, -0.5)):
        pb = _place(b, _moved(b, np.array([0, 0, shift])), mesh)
        ply = ply_gaps([pa, pb], TOW)
        np.testing.assert_allclose(ply.gap_mm[0], gap, atol=1e-9)
        assert ply.summary["max_gap_mm"] == pytest.approx(max(gap, 0.0), abs=1e-9)
        assert ply.summary["max_overlap_mm"] == pytest.approx(max(-gap, 0.0), abs=1e-9)
    tight = TowSpec(gap_tol_mm=0.3, overlap_tol_mm=0.3)
    pb = _place(b, _moved(b, np.array([0, 0, 0.5e-3])), mesh)
    assert ply_gaps([pa, pb], tight).summary["within_gap_overlap_pct"] == 0.0


@pytest.mark.parametrize(("course", "mandrel"), [("semicircle", "d_prism"), ("y_shape", "y_shape")])
def test_pblf_ff_lays_99_pct_of_each_builtin_within_tolerance_on_the_cell(
    course: str, mandrel: str
) -> None:
    """With the default (cell) timing and paper-sim's 20 mm base error, PBLF-FF keeps at least
    99 % of the course within every placement tolerance."""
    from twin.model.timing import TIMING_PROFILES
    from twin.run import Scenario, prepare_scenario, run_methods, summarize

    sc = Scenario.from_preset(
        "paper-sim",
        trajectory=course,
        mandrel=mandrel,
        timing=TIMING_PROFILES["cell"],
        methods=("pblf_ff",),
    )
    prep = prepare_scenario(sc)
    p = summarize(prep, run_methods(prep, parallel=False))["methods"]["pblf_ff"]["placement"]
    assert p["within_tolerance_pct"] >= 99.0, p


def test_paper_sim_s_non_c_shows_as_lift_off_not_as_a_small_number() -> None:
    """In paper-sim Non-C's head runs more than the stroke's 2 mm off the part on over 90 % of
    the course (lift-off or into it), so under 10 % of the tow is within tolerance."""
    from twin.run import Scenario, prepare_scenario, run_methods, summarize

    prep = prepare_scenario(Scenario.from_preset("paper-sim", methods=("nonc",)))
    p = summarize(prep, run_methods(prep, parallel=False))["methods"]["nonc"]["placement"]
    assert p["lift_off_pct"] + p["into_part_pct"] > 90.0
    assert p["within_tolerance_pct"] < 10.0
    assert p["worst"]["quantity"] == "normal_mm" and abs(p["worst"]["value"]) > 20.0


def _feet_every_segment(P, j0, P_d, window):  # type: ignore[no-untyped-def]
    """The feet by measuring every segment of each window (the reference of ``_feet``)."""
    m = len(P_d)
    a, d = P_d[:-1], np.diff(P_d, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    foot, seg, frac = np.empty_like(P), np.empty(len(P), int), np.empty(len(P))
    for i, j in enumerate(j0):
        lo, hi = max(0, int(j) - window), min(m - 1, int(j) + window)
        aa, dv, d2 = a[lo:hi], d[lo:hi], dd[lo:hi]
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.clip(np.einsum("ij,ij->i", P[i] - aa, dv) / d2, 0.0, 1.0)
        f[d2 == 0] = 0.0
        q = aa + f[:, None] * dv
        r = q - P[i]
        n = int(np.argmin(np.einsum("ij,ij->i", r, r)))
        foot[i], seg[i], frac[i] = q[n], lo + n, f[n]
    return foot, seg, frac


def test_the_feet_are_those_of_every_segment_measured() -> None:
    """Pruning the segments that cannot be nearest leaves the feet, segments and fractions
    exactly those of measuring every segment of each window: on a helix laid with scatter from
    0.5 to 50 mm, with repeated (zero-length) samples, and for windows of 2 to 200 samples."""
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 20.0, 700)
    helix = np.column_stack([0.3 * np.cos(t), 0.3 * np.sin(t), 0.01 * t])
    for k, scatter in enumerate((5e-4, 2e-3, 1e-2, 5e-2)):
        P_d = helix.copy()
        if k % 2:
            P_d[100:110] = P_d[100]  # the head stood still
        j0 = np.arange(len(P_d))
        P = P_d + rng.normal(0.0, scatter, P_d.shape)
        for window in (2, 37, 200):
            got = placement_module._feet(P, j0, P_d, window)
            want = _feet_every_segment(P, j0, P_d, window)
            for g, w in zip(got, want, strict=True):
                assert np.array_equal(g, w)
