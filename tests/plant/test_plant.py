"""twin/plant.py: servo commands, limits, loop closure, truth, queries and isolation."""

from __future__ import annotations

import numpy as np
import pytest

from planner.mandrels import builtin_mandrel
from twin.kinematics.rss import rss_fk, rss_ik
from twin.model.cell import Cell
from twin.model.errors import CellConfigError, PlantError, WorkspaceError
from twin.model.frames import rot_z
from twin.plant.bullet import pybullet
from twin.plant.plant import Plant, PlantConfig


def test_arm_joints_move_at_the_commanded_speed(plant: Plant) -> None:
    """Over 1 s at 0.1 rad/s every arm joint advances 0.1 rad to within 1e-5 rad."""
    q0 = plant.arm_q()
    plant.command(np.full(6, 0.1), np.zeros(6), 0.0)
    for _ in range(round(1.0 / 0.03)):
        plant.step()
    np.testing.assert_allclose(plant.arm_q() - q0, 0.1 * 33 * 0.03, atol=1e-5)


def test_speed_limits_are_enforced(plant: Plant, cell: Cell) -> None:
    """Commands above the speed limits move the joints at the limit and raise the flags."""
    q0, c0, t0 = plant.arm_q(), plant.crank_q(), plant.stage_theta()
    plant.command(np.full(6, 50.0), np.full(6, 0.0), 10.0)
    flags = plant.step()
    assert flags.arm_speed.all() and flags.stage
    np.testing.assert_allclose(plant.arm_q() - q0, cell.arm.vmax * 0.03, rtol=1e-4)
    np.testing.assert_allclose(plant.stage_theta() - t0, cell.stage.vmax * 0.03, rtol=1e-6)
    np.testing.assert_allclose(plant.crank_q(), c0, atol=1e-12)


def test_position_limits_stop_the_joint_at_the_limit(plant: Plant, cell: Cell) -> None:
    """Driving J5 towards its upper limit for 3 s stops it at the limit, never past it."""
    cmd = np.zeros(6)
    cmd[4] = 2.0
    plant.command(cmd, np.zeros(6), 0.0)
    hit = False
    for _ in range(100):
        hit |= bool(plant.step().arm_position[4])
        assert plant.arm_q()[4] <= cell.arm.upper[4] + 1e-6
    assert hit
    assert plant.arm_q()[4] == pytest.approx(cell.arm.upper[4], abs=1e-4)


def test_platform_pose_is_fk_of_the_cranks(plant: Plant, cell: Cell) -> None:
    """After the cranks move, the platform pose equals 6-RSS FK of the crank angles to 0.01 um."""
    plant.command(np.zeros(6), np.array([0.2, -0.1, 0.15, -0.2, 0.1, 0.05]), 0.3)
    for _ in range(20):
        plant.step()
        assert not plant.last_limits.leader_blocked
        T_fk = rss_fk(cell.leader, plant.crank_q(), plant.T_pb_pe())
        assert np.abs(T_fk[:3, 3] - plant.T_pb_pe()[:3, 3]).max() < 1e-8
    assert np.linalg.norm(plant.T_pb_pe()[:3, 3] - [0, 0, cell.leader.home_height_m]) > 1e-3


def test_f_ref_is_f_pe_turned_by_the_stage_angle(plant: Plant) -> None:
    """Eq. 17: T_pe_ref = Rz(theta)^T, same origin as F_pe, at the plant's stage angle."""
    plant.command(np.zeros(6), np.full(6, 0.05), 0.7)
    for _ in range(10):
        plant.step()
    tr = plant.truth()
    T_pe_ref = np.linalg.inv(tr.T_pb_pe) @ tr.T_pb_ref
    np.testing.assert_allclose(T_pe_ref[:3, :3], rot_z(plant.stage_theta()).T, atol=1e-9)
    np.testing.assert_allclose(T_pe_ref[:3, 3], 0.0, atol=1e-9)
    assert plant.stage_theta() == pytest.approx(0.7 * 0.3, rel=1e-6)
    np.testing.assert_allclose(plant.stage_link_T(), tr.T_pb_ref, atol=1e-6)
    np.testing.assert_allclose(plant.tip_link_T(), tr.T_pb_se, atol=1e-6)


def test_reset_places_the_leader_by_ik(plant: Plant, cell: Cell) -> None:
    """reset() with a tilted platform pose puts cranks at its IK and the platform at the pose."""
    p = np.array([0.01, 0.0, cell.leader.home_height_m + 0.02, 0.0, 0.2, 0.0])
    plant.reset(cell.arm.home_q, p, 1.0)
    np.testing.assert_allclose(plant.crank_q(), rss_ik(cell.leader, p), atol=1e-12)
    from twin.model.frames import pose_from_T

    np.testing.assert_allclose(pose_from_T(plant.T_pb_pe()), p, atol=1e-10)
    with pytest.raises(WorkspaceError):
        plant.reset(cell.arm.home_q, [0, 0, 1.0, 0, 0, 0])


def test_two_plants_do_not_interfere(cell: Cell) -> None:
    """Stepping one plant leaves another unchanged, and equal histories give equal states."""
    mesh = builtin_mandrel("d_prism", cell).mesh
    with Plant(cell, mesh) as a, Plant(cell, mesh) as b, Plant(cell, mesh) as c:
        qb = b.arm_q()
        for k in range(30):
            cmd = np.sin(0.1 * k + np.arange(6)) * 0.2
            a.command(cmd, 0.1 * cmd, 0.2)
            c.command(cmd, 0.1 * cmd, 0.2)
            a.step()
            c.step()
        np.testing.assert_array_equal(b.arm_q(), qb)
        np.testing.assert_array_equal(a.arm_q(), c.arm_q())
        np.testing.assert_array_equal(a.T_pb_se(), c.T_pb_se())
        assert np.abs(a.arm_q() - qb).max() > 0.01


def test_ray_test_sees_the_mandrel_and_free_space(plant: Plant) -> None:
    """A segment through the mandrel hits it; one above the cell hits nothing."""
    T = plant.T_pb_ref()
    centre = T[:3, 3] + [0.0, 0.0, 0.25]
    hits = plant.ray_test([centre + [0.0, -0.5, 0.0], [0.0, 0.0, 2.0]], [centre, [1.0, 0.0, 2.0]])
    assert hits.hit.tolist() == [True, False]
    assert hits.body[0] == "mandrel"
    assert 0.0 < hits.fraction[0] < 1.0 and hits.fraction[1] == 1.0


def test_rays_given_as_arrays_are_the_rays_given_as_lists(plant: Plant) -> None:
    """pybullet takes the ray test's float64 arrays as they are: 400 random segments through the
    cell (half of them through its centre) give exactly the answers of the same rays as lists."""
    rng = np.random.default_rng(8)
    centre = plant.T_pb_ref()[:3, 3]
    a = centre + rng.normal(0.0, 0.6, (400, 3))
    b = centre + rng.normal(0.0, 0.6, (400, 3))
    b[:200] = 2.0 * centre - a[:200] + rng.normal(0.0, 0.02, (200, 3))  # through the centre
    as_arrays = plant.ray_test(a, b)
    as_lists = pybullet.rayTestBatch(a.tolist(), b.tolist(), physicsClientId=plant._cid)
    assert as_arrays._raw == list(as_lists)
    assert 150 < as_arrays.hit.sum() < 350


def test_the_leaders_bodies_stand_where_the_last_closure_put_them_when_read(plant: Plant) -> None:
    """After the leader moves, its bodies (placed only when read) are at the new poses: the
    platform body at FK of the cranks, each rod from its crank tip towards its platform joint,
    and a ray test meets the mandrel where it now stands."""
    from twin.kinematics.rss import crank_tips
    from twin.model.frames import transform_points

    plant.command(np.zeros(6), np.array([0.2, -0.1, 0.15, -0.2, 0.1, 0.05]), 0.4)
    for _ in range(15):
        plant.step()
    parts = plant.part_poses()
    import pybullet

    pos, _ = pybullet.getBasePositionAndOrientation(plant.platform, physicsClientId=plant._cid)
    np.testing.assert_allclose(pos, plant.T_pb_pe()[:3, 3], atol=1e-6)
    leader = plant.cell.leader
    tips = crank_tips(leader, plant.crank_q())
    tops = transform_points(plant.T_pb_pe(), leader.platform_points_pe)
    for T_rod, tip, top in zip(parts.rods, tips, tops, strict=True):
        np.testing.assert_allclose(T_rod[:3, 3], tip, atol=1e-6)  # pybullet keeps floats
        along = (top - tip) / np.linalg.norm(top - tip)
        np.testing.assert_allclose(T_rod[:3, 2], along, atol=1e-6)
        np.testing.assert_allclose(T_rod[:3, :3].T @ T_rod[:3, :3], np.eye(3), atol=1e-6)
    T = plant.T_pb_ref()
    centre = T[:3, 3] + T[:3, :3] @ [0.0, 0.0, 0.25]
    outside = centre + T[:3, :3] @ [0.0, -0.5, 0.0]
    hits = plant.ray_test([outside], [centre])
    assert hits.hit.tolist() == [True] and hits.body == ["mandrel"]


def test_contacts_report_head_to_mandrel_clearance(plant: Plant) -> None:
    """With the D's round side towards the head, its fork (the roller is not a collision shape) is
    60 mm away: the shapes' own distance, pybullet's margins around them given back."""
    from planner.mandrels import DPrism

    p0 = DPrism(turn_deg=0.0).outline().p[0]
    turn = -np.arctan2(p0[1], p0[0])  # the D is turned by this; theta = turn faces its apex to +x
    plant.reset(plant.cell.arm.home_q, plant.cell.leader.home_pose, float(turn))
    pairs = [
        c for c in plant.contacts(0.1) if c.body_a == "follower/head" and c.body_b == "mandrel"
    ]
    assert pairs
    # Tip 40 mm from the round side; the fork ends one roller radius (20 mm) behind the tip (the
    # round side's facets lie inside its circle, by at most 0.06 mm here).
    assert min(c.distance for c in pairs) == pytest.approx(0.06, abs=0.0001)
    assert not [c for c in plant.contacts(0.0) if c.distance < 0]


def test_closest_distances_are_the_least_distance_of_each_contact_pair(plant: Plant) -> None:
    """Near the mandrel and the leader (home pose, 0.3 m), the per-pair least distances are the
    minima of the contact points, pair for pair."""
    plant.reset(plant.cell.arm.home_q, plant.cell.leader.home_pose, 0.4)
    least: dict[tuple[str, str], float] = {}
    for c in plant.contacts(0.3):
        least[(c.body_a, c.body_b)] = min(c.distance, least.get((c.body_a, c.body_b), np.inf))
    assert len(least) >= 2 and plant.closest_distances(0.3) == least


def test_bad_commands_raise_plant_error(plant: Plant) -> None:
    """Wrong shapes and non-finite commands raise PlantError; the plant keeps its command."""
    with pytest.raises(PlantError, match=r"\(6,\)"):
        plant.command(np.zeros(5), np.zeros(6), 0.0)
    with pytest.raises(PlantError, match="finite"):
        plant.command(np.full(6, np.nan), np.zeros(6), 0.0)


def test_physics_step_divides_the_control_interval() -> None:
    """physics_dt times substeps is the control interval; bad configs are refused."""
    cfg = PlantConfig(control_dt=0.03, substeps=12)
    assert cfg.physics_dt * cfg.substeps == pytest.approx(0.03, abs=1e-15)
    with pytest.raises(CellConfigError):
        PlantConfig(substeps=0)


def test_a_plant_without_the_committed_assets_builds_its_parts_and_moves_the_same(
    cell: Cell, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where assets/robots is missing, the plant builds the part meshes itself; the two plants
    then move through 20 samples of the same commands to identical joints and tip poses."""
    import twin.plant.plant as plant_module

    mesh = builtin_mandrel("d_prism", cell).mesh
    cmd = (np.full(6, 0.05), np.array([0.2, -0.1, 0.15, -0.2, 0.1, 0.05]), 0.3)
    states = []
    for committed in (True, False):
        if not committed:
            monkeypatch.setattr(plant_module, "committed_parts", lambda: None)
        with Plant(cell, mesh) as p:
            p.command(*cmd)
            for _ in range(20):
                p.step()
            states.append((p.arm_q(), p.crank_q(), p.T_pb_se()))
    for a, b in zip(*states, strict=True):
        np.testing.assert_array_equal(a, b)


def test_segments_through_the_fixed_bases_are_blocked(plant: Plant) -> None:
    """The pedestal, the leader's base plate and the platform block every segment through
    their middles, from 200 directions each (with a collision margin of exactly 0, pybullet's
    ray test missed them in about nine of ten)."""
    rng = np.random.default_rng(3)
    c = plant._cid
    for body in (plant.arm, plant.rss_base, plant.platform):
        lo, hi = (np.array(v) for v in pybullet.getAABB(body, -1, physicsClientId=c))
        m = 0.5 * (lo + hi)
        d = rng.normal(size=(200, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        a, b = m + 2.0 * d, m - 2.0 * d + rng.normal(0.0, 0.002, (200, 3))
        assert plant.ray_test(a, b).hit.all(), body


@pytest.mark.parametrize("timing", ["ideal", "cell"])
def test_kinematic_joint_motion_is_pybullets_motion_without_its_solver(
    cell: Cell, timing: str
) -> None:
    """With ideal and with the cell's dynamic drives, 60 samples of changing commands (some into
    the speed limits) move the joints kinematically (q + v h per physics step, exactly) to
    within 1e-5 rad of where pybullet's velocity motors and solver take them (it trails the
    rates by up to 1e-5 of them), the platform and tip with them; the clamping flags are the
    same."""
    from twin.model.timing import TIMING_PROFILES

    mesh = builtin_mandrel("d_prism", cell).mesh
    rng = np.random.default_rng(4)
    cmds = [
        (rng.normal(0.0, 0.08, 6), rng.normal(0.0, 0.3, 6), float(rng.normal(0.0, 0.3)))
        for _ in range(60)
    ]
    cmds[10:25] = [(np.full(6, 20.0), np.zeros(6), 0.0)] * 15  # beyond every arm speed limit
    runs = []
    for motion in ("kinematic", "pybullet"):
        config = PlantConfig(joint_motion=motion, drives=TIMING_PROFILES[timing])
        with Plant(cell, mesh, config=config) as p:
            q = np.concatenate([p.arm_q(), p.crank_q(), [p.stage_theta()]])
            states, flags = [], []
            for qd, cd, sd in cmds:
                p.command(qd, cd, sd)
                before = np.concatenate([p.arm_q(), p.crank_q(), [p.stage_theta()]])
                flags.append(p.step())
                q = np.concatenate([p.arm_q(), p.crank_q(), [p.stage_theta()]])
                states.append((q, p.T_pb_pe(), p.T_pb_se()))
                if motion == "kinematic" and timing == "ideal":
                    v = np.concatenate([p.arm_qd(), [np.nan] * 7])[:6]
                    h = p.config.physics_dt
                    want = before[:6]
                    for _ in range(p.config.substeps):
                        want = want + v * h
                    np.testing.assert_array_equal(q[:6], want)
            runs.append((states, flags))
    (kin, kin_flags), (bullet, bullet_flags) = runs
    for (qa, Pa, Ta), (qb, Pb, Tb) in zip(kin, bullet, strict=True):
        np.testing.assert_allclose(qa, qb, rtol=0, atol=1e-5)
        np.testing.assert_allclose(Pa, Pb, rtol=0, atol=1e-5)
        np.testing.assert_allclose(Ta, Tb, rtol=0, atol=1e-5)
    assert [f.clamped for f in kin_flags] == [f.clamped for f in bullet_flags]
    assert any(f.arm_speed.any() for f in kin_flags[10:])


def test_pybullet_is_told_the_kinematic_joints_before_it_is_asked(plant: Plant) -> None:
    """After kinematic steps, pybullet's own tip and stage frames are the plant's (to its
    single-precision 1e-6) and its ray test meets the wrist where the plant has it."""
    assert plant.config.joint_motion == "kinematic"
    plant.command(np.full(6, 0.1), np.array([0.2, -0.1, 0.15, -0.2, 0.1, 0.05]), 0.4)
    for _ in range(12):
        plant.step()
    np.testing.assert_allclose(plant.tip_link_T(), plant.T_pb_se(), atol=2e-6)
    np.testing.assert_allclose(plant.stage_link_T(), plant.T_pb_ref(), atol=2e-6)
    from twin.kinematics.serial import link_frames

    wrist = (plant.cell.T_pb_sb @ link_frames(plant.cell.arm, plant.arm_q())[4])[:3, 3]
    hits = plant.ray_test([wrist + [0.0, 0.0, 1.0]], [wrist])
    assert hits.body == ["follower"]


def test_an_unknown_joint_motion_is_refused() -> None:
    """PlantConfig names its joint motions; another is a CellConfigError naming them."""
    with pytest.raises(CellConfigError, match="kinematic, pybullet"):
        PlantConfig(joint_motion="euler")


def test_closest_distances_give_back_pybullets_margins(plant: Plant) -> None:
    """A box 20 mm from a face of link 3 (whose hull keeps pybullet's 1 mm margin) and one 20 mm
    from the pedestal (margin 1 um): pybullet measures 19 and 20 mm, the plant 20 mm for both."""
    sight = plant._sight
    assert sight is not None
    plant.lines_blocked(np.zeros((1, 3)), np.ones((1, 3)))  # the pieces' frames current
    for piece, link in ((3, 2), (0, -1)):  # link 3's hull; the pedestal's
        row = sight._pieces[piece]
        T = sight.frames[int(row[0])].reshape(3, 4)
        P = sight._planes[int(row[1]) : int(row[1] + row[2])]
        centre = row[4:7]
        foot = next(
            f
            for f in (centre - (centre @ p[:3] - p[3]) * p[:3] for p in P)
            if (P[:, :3] @ f - P[:, 3]).max() < 1e-9
        )  # a face's point under the sphere's centre
        n = P[(P[:, :3] @ foot - P[:, 3]).argmax(), :3]
        z = T[:, :3] @ n
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        box_T = np.eye(4)
        box_T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        box_T[:3, 3] = T[:, :3] @ (foot + 0.025 * n) + T[:, 3]  # its face 20 mm off
        box = plant.add_obstacle_box([0.005, 0.005, 0.005], box_T)
        points = pybullet.getClosestPoints(plant.arm, box, 0.1, physicsClientId=plant._cid)
        raw = min(p[8] for p in points)
        given_back = min(plant._true_distance(box, p)[2] for p in points)
        assert raw == pytest.approx(0.019 if link >= 0 else 0.020, abs=2e-5)
        assert given_back == pytest.approx(0.020, abs=2e-5)
        plant.remove_body(box)
