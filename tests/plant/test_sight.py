"""twin/plant/sight.py with Plant.lines_blocked: pybullet's answers, most of them without it."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from planner.mandrels import builtin_mandrel
from twin.model.cell import Cell
from twin.model.frames import R_from_quat_xyzw
from twin.native import kernel
from twin.plant.bullet import pybullet
from twin.plant.plant import Plant
from twin.plant.rays import _F_ARM, _F_CRANKS, _F_PLATFORM, _F_RODS, _F_STAGE
from twin.plant.sight import Piece, Sight, box_planes

pytestmark = pytest.mark.skipif(
    kernel("sight").compiled is None, reason="twin.plant._sight not built"
)


def _configurations(cell: Cell) -> Iterator[tuple[np.ndarray, np.ndarray, float]]:
    """The home pose, then arm joints, platform pose and stage angle drawn around it."""
    rng = np.random.default_rng(5)
    home_q = np.array(cell.arm.home_q)
    home_p = np.array(cell.leader.home_pose)
    yield home_q, home_p, 0.0
    for _ in range(3):
        q = home_q + rng.uniform(-0.5, 0.5, 6)
        p = home_p + np.concatenate([rng.uniform(-0.03, 0.03, 3), rng.uniform(-0.08, 0.08, 3)])
        yield q, p, float(rng.uniform(-3.0, 3.0))


def _segments(plant: Plant, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n segments from points 2-3 m out to points in and around every piece's bounding sphere
    (a third of them within 5 mm of a sphere's centre plane, where surfaces lie) and the mandrel."""
    sight = plant._sight
    assert sight is not None
    frames = sight.frames
    ends = []
    for row in sight._pieces:
        T = frames[int(row[0])].reshape(3, 4)
        c, r = T[:, :3] @ row[4:7] + T[:, 3], row[7]
        ends.append(c + rng.uniform(-1.0, 1.0, (n // len(sight._pieces) + 1, 3)) * r)
    to = np.vstack(ends)
    mv = np.asarray(builtin_mandrel("d_prism", plant.cell).mesh.vertices)
    T_ref = plant.T_pb_ref()
    to = np.vstack([to, mv[rng.integers(0, len(mv), n // 4)] @ T_ref[:3, :3].T + T_ref[:3, 3]])
    to += rng.normal(0.0, 0.002, to.shape)
    d = rng.normal(size=to.shape)
    d[:, 2] = np.abs(d[:, 2])  # from above and around, as the cameras look
    fr = to + d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(2.0, 3.0, (len(to), 1))
    return np.ascontiguousarray(fr), np.ascontiguousarray(to)


def test_lines_blocked_are_the_ray_tests_hits_in_any_configuration(cell: Cell) -> None:
    """In the home pose and three others, some 3,000 segments each, from 2-3 m out to points
    in and around every link, rod and the mandrel, are blocked exactly where pybullet's ray test
    hits something; most are decided without pybullet, both ways."""
    rng = np.random.default_rng(11)
    with Plant(cell, builtin_mandrel("d_prism", cell).mesh) as plant:
        decided_clear = decided_blocked = total = 0
        for q, p, theta in _configurations(cell):
            plant.reset(q, p, theta)
            plant.lines_blocked(np.zeros((1, 3)), np.ones((1, 3)))  # frames current
            a, b = _segments(plant, rng, 2400)
            got = plant.lines_blocked(a, b)
            want = plant.ray_test(a, b).hit
            np.testing.assert_array_equal(got, want)
            assert plant._sight is not None
            u = plant._sight.classify(a, b)
            undecided = np.zeros(len(a), bool)
            undecided[plant._sight.undecided[:u]] = True
            decided_blocked += int((plant._sight.blocked[: len(a)] & ~undecided).sum())
            decided_clear += int((~plant._sight.blocked[: len(a)] & ~undecided).sum())
            total += len(a)
            assert 0.1 * len(a) < want.sum() < 0.9 * len(a)
    assert decided_clear + decided_blocked > 0.6 * total
    assert decided_blocked > 0.1 * total and decided_clear > 0.2 * total


def test_the_pieces_frames_are_pybullets_link_frames(plant: Plant) -> None:
    """After the robots move, the frames the pieces stand on are where pybullet has the arm's
    links, the cranks, the platform, the stage and the rods (to its single-precision 1e-6)."""
    plant.command(np.full(6, 0.1), np.array([0.2, -0.1, 0.15, -0.2, 0.1, 0.05]), 0.4)
    for _ in range(10):
        plant.step()
    plant.lines_blocked(np.zeros((1, 3)), np.ones((1, 3)))
    assert plant._sight is not None
    frames = plant._sight.frames.reshape(-1, 3, 4)
    c = plant._cid

    def link(body: int, i: int) -> np.ndarray:
        s = pybullet.getLinkState(body, i, computeForwardKinematics=True, physicsClientId=c)
        return np.column_stack([R_from_quat_xyzw(s[5]), s[4]])

    def base(body: int) -> np.ndarray:
        pos, quat = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)
        return np.column_stack([R_from_quat_xyzw(quat), pos])

    want = {_F_ARM: base(plant.arm), _F_PLATFORM: base(plant.platform)}
    want |= {_F_ARM + 1 + i: link(plant.arm, i) for i in range(6)}
    want |= {_F_CRANKS + i: link(plant.rss_base, i) for i in range(6)}
    want |= {_F_RODS + i: base(rod) for i, rod in enumerate(plant.rods)}
    want[_F_STAGE] = link(plant.platform, 0)
    for k, T in want.items():
        np.testing.assert_allclose(frames[k], T, atol=2e-6, err_msg=f"frame {k}")


def test_with_an_obstacle_pybullet_decides_every_segment(
    plant: Plant, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A box the pieces do not know blocks a line it stands on: with it in the cell no segment
    is decided by the pieces; removed, they decide again."""
    a, b = np.array([[0.0, -2.0, 1.5]]), np.array([[0.0, 2.0, 1.5]])
    assert plant.lines_blocked(a, b).tolist() == [False]
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 1.5)
    box = plant.add_obstacle_box([0.05, 0.05, 0.05], T)
    calls = []
    monkeypatch.setattr(Sight, "classify", lambda self, a, b: calls.append(1) or 0)
    assert plant.lines_blocked(a, b).tolist() == [True]
    assert calls == []
    plant.remove_body(box)
    assert plant.lines_blocked(a, b).tolist() == [False]
    assert calls == [1]


def test_box_planes_bound_the_box() -> None:
    """The box's six planes hold its corners on them and its centre inside; its sphere passes
    through the corners."""
    lo, hi = np.array([-0.1, 0.2, 0.0]), np.array([0.3, 0.5, 0.05])
    planes, sphere = box_planes(lo, hi)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    side = corners @ planes[:, :3].T - planes[:, 3]
    assert np.all(side <= 1e-15) and np.all(np.isclose(side, 0.0).sum(axis=1) == 3)
    assert np.all(0.5 * (lo + hi) @ planes[:, :3].T - planes[:, 3] < 0)
    np.testing.assert_allclose(np.linalg.norm(corners - sphere[:3], axis=1), sphere[3])


def test_pybullet_reaches_past_a_hull_by_less_than_the_margin(plant: Plant) -> None:
    """Segments passing the faces of every solid piece 2.5 mm outside (and clear of every other
    piece by the margin) hit nothing in pybullet, while at 1.5 mm it reports hits beyond the
    links' hulls (its cast stops 1 mm short of a shape, and each link's hull keeps a 1 mm
    margin): the 3 mm margin holds pybullet's answers with 0.5 mm to spare."""
    plant.lines_blocked(np.zeros((1, 3)), np.ones((1, 3)))
    sight = plant._sight
    assert sight is not None
    rows, planes = sight._pieces, sight._planes
    pieces = [
        Piece(int(r[0]), planes[int(r[1]) : int(r[1] + r[2])], r[4:8], bool(r[3])) for r in rows
    ]
    rng = np.random.default_rng(2)
    kept, near_hits = 0, 0
    for k, piece in enumerate(pieces):
        if not piece.solid:
            continue
        others = Sight([p for i, p in enumerate(pieces) if i != k], len(sight.frames))
        others.frames[:] = sight.frames
        T = sight.frames[piece.frame].reshape(3, 4)
        P = piece.planes
        for f in np.repeat(rng.choice(len(P), min(25, len(P)), replace=False), 2):
            n, d = P[f, :3], P[f, 3]
            on_face = piece.sphere[:3] - (piece.sphere[:3] @ n - d) * n
            if (P[:, :3] @ on_face - P[:, 3]).max() > 1e-9:
                continue  # the face is not over the centre: its foot is off the hull
            along = np.cross(n, rng.normal(size=3))
            along /= np.linalg.norm(along)
            for offset, far in ((0.0025, True), (0.0015, False)):
                ends = [on_face + offset * n + s * 0.01 * along for s in (-1.0, 1.0)]
                a, b = (np.array([T[:, :3] @ e + T[:, 3]]) for e in ends)
                if others.classify(a, b) or others.blocked[0]:
                    continue  # near another piece: not this piece's reach
                hit = bool(plant.ray_test(a, b).hit[0])
                if far:
                    assert not hit, f"piece {k}: a hit 2.5 mm outside its face"
                    kept += 1
                else:
                    near_hits += hit
    assert kept > 200 and near_hits > 30
