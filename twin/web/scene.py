"""The 3D scene of the web twin: meshes sent once, poses updated per snapshot.

viser conventions (written once): scene paths under ``/cell``; +Z up; world = F_pb; poses are
``wxyz`` + position. The scene never reads pybullet: the simulation thread hands it
``SceneSnapshot`` values and it only copies them into handles, inside ``server.atomic()``. The
scene's names for the parts live here, and only here.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
from numpy.typing import NDArray

from planner.feasibility import FindingKind
from planner.trajectory import RelativeTrajectory
from twin.control.registry import METHODS
from twin.model.cell import Cell
from twin.model.frames import quat_wxyz_from_R, se3_inv
from twin.model.triangles import Triangles
from twin.plant.description import all_parts, sensor_bar_mesh
from twin.plant.plant import PartPoses
from twin.web.snapshot import LaidPath, LaidTow, SceneSnapshot

if TYPE_CHECKING:
    from twin.web.host import Host

__all__ = ["CellScene", "FINDING_COLORS", "PAIR_GHOSTS", "part_paths"]

Vec = NDArray[np.float64]
_ORDER = {m: i for i, m in enumerate(METHODS)}
"""Registry order: the Compare labels' stacking order."""
TOW_LIFT_M = 1.5e-3
"""The laid tow is drawn this far off the part [m]: at 0.4 mm the mandrel's surface, a few
metres from the camera, covered it (the depth buffer cannot tell them apart there)."""
TOW_LINE_PX = 6.0
"""The laid tow's centre line, drawn over its ribbon [px on screen]: a 6 mm ribbon is a pixel or
two wide from the default view, the line keeps it in sight; close up the ribbon shows its width."""
_LABEL_Z0, _LABEL_DZ = 0.10, 0.12
"""Height of the lowest Compare label above its head's tip, and between labels [m] (a text line
apart at the default view's distance, about 4 m)."""

FINDING_COLORS: dict[FindingKind, tuple[str, tuple[int, int, int]]] = {
    FindingKind.UNREACHABLE: ("red", (230, 30, 30)),
    FindingKind.JOINT_LIMIT: ("orange", (255, 140, 0)),
    FindingKind.NEAR_SINGULAR: ("purple", (150, 60, 200)),
    FindingKind.COLLISION: ("black", (10, 10, 10)),
    FindingKind.OCCLUDED: ("grey", (140, 140, 140)),
    FindingKind.LEADER_WORKSPACE: ("brown", (140, 80, 30)),
    FindingKind.LEADER_JOINT_LIMIT: ("brown", (140, 80, 30)),
    FindingKind.CLEARANCE: ("yellow", (240, 200, 30)),
}
"""Path colour (name, RGB) of each kind of feasibility finding."""

PAIR_GHOSTS: dict[str, tuple[tuple[int, int, int], str, float]] = {
    "log": ((120, 60, 160), "the cell as its log measured it", 0.12),
    "shadow_cell": ((120, 60, 160), "the cell as measured (shadow)", 0.12),
    "shadow_twin": ((0, 150, 150), "the twin's prediction (shadow)", 0.24),
}
"""The translucent platform-and-head pairs: colour (RGB), label, and the label's height above
the head's tip [m] (the shadow's two a line apart: they nearly coincide while the twin follows)."""


def part_paths(parts: PartPoses) -> dict[str, Vec]:
    """The scene path (under /cell) of every part, with its pose: the scene's names for them."""
    out = {"follower/base": parts.arm_base}
    for i, T in enumerate(parts.arm_links):
        out[f"follower/link{i + 1}" if i < 6 else "follower/head"] = T
    for i in range(6):
        out[f"leader/crank{i + 1}"] = parts.cranks[i]
        out[f"leader/rod{i + 1}"] = parts.rods[i]
    out["leader/platform"] = parts.platform
    out["leader/stage"] = parts.stage
    return out


def _rgb(rgba: tuple[float, float, float, float]) -> tuple[int, int, int]:
    return (int(rgba[0] * 255), int(rgba[1] * 255), int(rgba[2] * 255))


class CellScene:
    """Robots, stage, mandrel, sensor bar and frames of one cell in a viser scene."""

    def __init__(
        self, server: viser.ViserServer | Host, cell: Cell, mandrel_mesh: Triangles | None
    ) -> None:
        """server: the server (one scene for every page) or a ``Host`` (one page's own)."""
        self.server = server
        self.cell = cell
        self._T_se_l6 = se3_inv(cell.head.T_l6_se)
        scene = server.scene
        scene.set_up_direction("+z")
        # Plain lights instead of viser's image-based lighting and shadows: on a machine without
        # a GPU (Chromium's software WebGL) those kept 1.45 cores busy at an idle page, these
        # 0.46 (measured on the 2-core Xeon); the parts look the same.
        scene.configure_default_lights(cast_shadow=False)
        scene.configure_environment_map(hdri=None)
        scene.add_light_hemisphere(
            "/lights/sky", sky_color=(235, 240, 255), ground_color=(90, 85, 80), intensity=2.2
        )
        # A directional light shines from where it stands towards the origin of F_pb.
        scene.add_light_directional("/lights/key", intensity=1.2, position=(1.5, -2.0, 3.0))
        scene.add_grid(
            "/floor", width=4.0, height=4.0, cell_size=0.25, position=(0.6, 0.0, cell.floor_z_m)
        )
        parts = all_parts(cell)
        self._handles: dict[str, viser.MeshHandle] = {}

        def mesh(path: str, part_name: str) -> None:
            p = parts[part_name]
            self._handles[path] = scene.add_mesh_simple(
                f"/cell/{path}",
                np.asarray(p.mesh.vertices, np.float32),
                np.asarray(p.mesh.faces, np.uint32),
                color=_rgb(p.rgba),
                flat_shading=True,
            )

        mesh("follower/base", "base")
        for i in range(1, 7):
            mesh(f"follower/link{i}", f"link{i}")
        mesh("follower/head", "head")
        mesh("leader/rss_base", "rss_base")
        for i in range(1, 7):
            mesh(f"leader/crank{i}", "crank")
            mesh(f"leader/rod{i}", "rod")
        mesh("leader/platform", "platform")
        mesh("leader/stage", "stage")
        self._mandrel: viser.MeshHandle | None = None
        self._mandrel_mesh: Triangles | None = None
        if mandrel_mesh is not None:
            self.set_mandrel(mandrel_mesh)
        # Sensor bar and its two camera frustums (OpenCV convention, as ours: z fwd, x right, y down).
        T_pb_ps = cell.sensor.T_pb_ps
        bar = sensor_bar_mesh(cell)
        scene.add_mesh_simple(
            "/cell/sensor/bar",
            np.asarray(bar.vertices, np.float32),
            np.asarray(bar.faces, np.uint32),
            color=(40, 40, 45),
            wxyz=tuple(quat_wxyz_from_R(T_pb_ps[:3, :3])),
            position=tuple(T_pb_ps[:3, 3]),
        )
        for cam in cell.sensor.cameras:
            T = T_pb_ps @ cam.T_ps_cam
            fov = 2.0 * math.atan(0.5 * cam.height / cam.fy)
            scene.add_camera_frustum(
                f"/cell/sensor/{cam.name}",
                fov=fov,
                aspect=cam.width / cam.height,
                scale=0.15,
                thickness=0.004,
                color=(220, 60, 60),
                wxyz=tuple(quat_wxyz_from_R(T[:3, :3])),
                position=tuple(T[:3, 3]),
            )
        # Names of the main parts, for a first look (the View folder hides them).
        T_pb_sb = cell.T_pb_sb
        self.part_labels = [
            scene.add_label(
                "/labels/sensor",
                "C-Track sensor bar (2 cameras)",
                position=tuple(T_pb_ps[:3, 3] + (0.0, 0.0, 0.15)),
            ),
            scene.add_label(
                "/labels/leader",
                "leader: 6-RSS robot, rotary stage, mandrel",
                # Low, by the base: above the mandrel it sat among Compare's head labels.
                position=(0.0, -0.35, 0.12),
            ),
            scene.add_label(
                "/labels/follower",
                "follower: Fanuc M-20iA arm, placement head",
                position=tuple(T_pb_sb[:3, 3] + (0.0, 0.0, 1.35)),
            ),
        ]
        self.frames = {
            "F_pb": scene.add_frame("/frames/F_pb", axes_length=0.15, axes_radius=0.006),
            "F_ps": scene.add_frame(
                "/frames/F_ps",
                axes_length=0.15,
                axes_radius=0.006,
                wxyz=tuple(quat_wxyz_from_R(T_pb_ps[:3, :3])),
                position=tuple(T_pb_ps[:3, 3]),
            ),
            "F_ref": scene.add_frame("/frames/F_ref", axes_length=0.1, axes_radius=0.004),
            "F_se": scene.add_frame("/frames/F_se", axes_length=0.08, axes_radius=0.004),
            # The serial base as calibrated (nominal) and as it is (true): the calibration error.
            "F_sb_nominal": scene.add_frame(
                "/frames/F_sb_nominal",
                axes_length=0.2,
                axes_radius=0.005,
                wxyz=tuple(quat_wxyz_from_R(cell.T_pb_sb[:3, :3])),
                position=tuple(cell.T_pb_sb[:3, 3]),
            ),
            "F_sb_true": scene.add_frame(
                "/frames/F_sb_true", axes_length=0.2, axes_radius=0.008, origin_color=(255, 0, 0)
            ),
        }
        # Paths live in F_ref: they move with the stage.
        self.ref = scene.add_frame("/cell/ref", show_axes=False)
        self._desired: viser.LineSegmentsHandle | None = None
        self._laid: viser.LineSegmentsHandle | None = None
        self._tow_handles: list[Any] = []
        self._planned_tows: viser.LineSegmentsHandle | None = None
        self._tow_snapshot: LaidTow | None = None
        self._tow_quantity = "lateral_mm"
        n_refl = len(cell.head.reflectors) + len(cell.leader.reflectors)
        self._refl = scene.add_point_cloud(
            "/cell/reflectors",
            np.zeros((n_refl, 3), np.float32),
            np.zeros((n_refl, 3), np.uint8),
            point_size=0.012,
            point_shape="circle",
        )
        self._ghosts: dict[str, viser.MeshHandle] = {}
        self._ghost_labels: dict[str, viser.LabelHandle] = {}
        self._head_mesh = parts["head"].mesh
        self._platform_mesh = parts["platform"].mesh
        self._log_ghost: dict[str, Any] = {}
        self._pairs: dict[str, dict[str, Any]] = {"log": self._log_ghost}
        """Each pair ghost's (``PAIR_GHOSTS``) platform, head and label handles, once shown."""
        self._laid_version = -1

    def set_desired_path(self, points_ref: Vec, kind: list[FindingKind | None]) -> None:
        """The desired course in F_ref: blue, or the colour of the preview's finding at a sample
        (``FINDING_COLORS``)."""
        if self._desired is not None:
            self._desired.remove()
        p = np.asarray(points_ref, np.float32)
        seg = np.stack([p[:-1], p[1:]], axis=1)
        col = np.tile(np.array([40, 90, 220], np.uint8), (len(seg), 2, 1))
        for i, k in enumerate(kind[:-1]):
            if k is not None:
                col[i] = FINDING_COLORS[k][1]
        self._desired = self.server.scene.add_line_segments(
            "/cell/ref/desired", seg, col, thickness=0.002
        )

    def set_laid_path(self, laid: LaidPath | None) -> None:
        """The laid course (true tip in F_ref), green below 0.2 mm, yellow below 1 mm, red above;
        None removes it."""
        if self._laid is not None:
            self._laid.remove()
            self._laid = None
        if laid is None:
            return
        p = np.asarray(laid.points_ref, np.float32)
        seg = np.stack([p[:-1], p[1:]], axis=1)
        e = np.asarray(laid.error_mm)[1:]
        col = np.where(
            (e < 0.2)[:, None],
            [40, 180, 60],
            np.where((e < 1.0)[:, None], [240, 200, 30], [230, 40, 40]),
        ).astype(np.uint8)
        self._laid = self.server.scene.add_line_segments(
            "/cell/ref/laid", seg, np.repeat(col[:, None, :], 2, axis=1), thickness=0.003
        )

    def set_tow_colouring(self, quantity: str) -> None:
        """Colour the laid tow by this deviation (a ``QUANTITIES`` name) from now on."""
        self._tow_quantity = quantity
        self.set_tow(self._tow_snapshot)

    def set_tow(self, tow: LaidTow | None) -> None:
        """The laid tow: a ribbon one tow wide on the part per course, coloured by the chosen
        deviation against its tolerance (green within, orange up to twice, red beyond), and a
        ply's gaps (red) and overlaps (magenta) beyond tolerance marked across them."""
        self._tow_snapshot = tow
        for h in self._tow_handles:
            h.remove()
        self._tow_handles = []
        if tow is None:
            return
        q = self._tow_quantity
        tol = tow.tolerances.get(q, 1.0)
        half = 0.5 * tow.width_m
        classes: dict[int, tuple[list[Vec], list[Vec]]] = {0: ([], []), 1: ([], []), 2: ([], [])}
        colours = {0: (40, 180, 60), 1: (240, 150, 30), 2: (225, 40, 40)}
        centre_segs, centre_cols = [], []
        for rib in tow.ribbons:
            P, b, n = rib.laid_ref, rib.across_ref, rib.normal_ref
            if len(P) < 2:
                continue
            lift = P + TOW_LIFT_M * n  # above the part, so the mandrel does not hide it
            verts = np.concatenate([lift - half * b, lift + half * b])  # left edge, right edge
            m = len(P)
            ratio = np.abs(np.nan_to_num(rib.values[q], nan=np.inf)) / tol
            cls = np.where(ratio <= 1.0, 0, np.where(ratio <= 2.0, 1, 2))[:-1]
            centre_segs.append(np.stack([lift[:-1], lift[1:]], axis=1))
            centre_cols.append(np.array([colours[int(c)] for c in cls], np.uint8))
            i = np.arange(m - 1)
            quads = np.stack(
                [
                    np.stack([i, i + 1, m + i + 1], 1),
                    np.stack([i, m + i + 1, m + i], 1),
                ],
                1,
            )  # (m - 1, 2, 3)
            for c in (0, 1, 2):
                sel = quads[cls == c].reshape(-1, 3)
                if len(sel):
                    classes[c][0].append(verts)
                    classes[c][1].append(sel)
        for c, (vs, fs) in classes.items():
            if not vs:
                continue
            base, all_v, all_f = 0, [], []
            for v, f in zip(vs, fs, strict=True):
                all_v.append(v)
                all_f.append(f + base)
                base += len(v)
            self._tow_handles.append(
                self.server.scene.add_mesh_simple(
                    f"/cell/ref/tow/{c}",
                    np.concatenate(all_v).astype(np.float32),
                    np.concatenate(all_f).astype(np.uint32),
                    color=colours[c],
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                )
            )
        if centre_segs:
            col = np.concatenate(centre_cols)
            self._tow_handles.append(
                self.server.scene.add_line_segments(
                    "/cell/ref/tow/centre",
                    np.concatenate(centre_segs).astype(np.float32),
                    np.repeat(col[:, None, :], 2, axis=1),
                    thickness=TOW_LINE_PX,
                    thickness_units="screen",
                )
            )
        marks = tow.marks
        if marks is not None and len(marks.start_ref):
            seg = np.stack([marks.start_ref, marks.end_ref], axis=1).astype(np.float32)
            col = np.where(marks.gap[:, None], [225, 30, 30], [200, 40, 200]).astype(np.uint8)
            self._tow_handles.append(
                self.server.scene.add_line_segments(
                    "/cell/ref/tow/marks",
                    seg,
                    np.repeat(col[:, None, :], 2, axis=1),
                    thickness=0.003,
                )
            )

    def set_planned_tows(self, courses: list[RelativeTrajectory], width_m: float) -> None:
        """The planned tows' edges on the part (light blue), one pair per course of the ply:
        where the tows should land, before anything is laid."""
        if self._planned_tows is not None:
            self._planned_tows.remove()
            self._planned_tows = None
        segs = []
        for traj in courses:
            R = traj.rotation_matrices()
            n = -R[:, :, 2]
            t = np.gradient(traj.positions, axis=0)
            t -= np.einsum("ij,ij->i", t, n)[:, None] * n
            norm = np.linalg.norm(t, axis=1)
            keep = norm > 1e-12
            if keep.sum() < 2:
                continue
            P, n, t = traj.positions[keep], n[keep], t[keep] / norm[keep, None]
            b = np.cross(n, t)
            for side in (-0.5, 0.5):
                e = P + side * width_m * b + 3e-4 * n
                segs.append(np.stack([e[:-1], e[1:]], axis=1))
        if not segs:
            return
        seg = np.concatenate(segs).astype(np.float32)
        col = np.tile(np.array([120, 170, 255], np.uint8), (len(seg), 2, 1))
        self._planned_tows = self.server.scene.add_line_segments(
            "/cell/ref/planned_tows", seg, col, thickness=0.0012
        )

    def _update_reflectors(self, snap: SceneSnapshot) -> None:
        """Reflectors where they truly are: green where both cameras saw them in the last
        measurement, red where they did not, grey before anything was measured."""
        P = np.asarray(snap.reflectors_pb, np.float32)
        if snap.reflectors_seen is None:
            C = np.tile(np.array([150, 150, 150], np.uint8), (len(P), 1))
        else:
            C = np.where(
                snap.reflectors_seen[:, None],
                np.array([30, 220, 60], np.uint8),
                np.array([220, 40, 40], np.uint8),
            ).astype(np.uint8)
        self._refl.points = P
        self._refl.colors = C
        self.frames["F_sb_true"].wxyz = quat_wxyz_from_R(snap.T_pb_sb_true[:3, :3])
        self.frames["F_sb_true"].position = snap.T_pb_sb_true[:3, 3]

    def update_ghosts(self, heads: dict[str, Vec]) -> None:
        """Translucent heads of the methods not shown (Compare), in their plot colours, labelled."""
        for m in list(self._ghosts):
            if m not in heads:
                self._ghosts.pop(m).remove()
                self._ghost_labels.pop(m).remove()
        for rank, (m, T_pb_se) in enumerate(sorted(heads.items(), key=lambda kv: _ORDER[kv[0]])):
            h = self._ghosts.get(m)
            if h is None:
                info = METHODS[m]
                c = info.color.lstrip("#")
                h = self.server.scene.add_mesh_simple(
                    f"/cell/ghost/{m}",
                    np.asarray(self._head_mesh.vertices, np.float32),
                    np.asarray(self._head_mesh.faces, np.uint32),
                    color=(int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)),
                    opacity=0.45,
                )
                self._ghosts[m] = h
                self._ghost_labels[m] = self.server.scene.add_label(
                    f"/cell/ghost_label/{m}", info.label
                )
            # Labels stacked straight up above the tip, in registry order, a line apart at the
            # default view's distance: the heads nearly coincide when all track well, and a
            # label in the head's own frame would stack along whatever way the head points.
            self._ghost_labels[m].position = T_pb_se[:3, 3] + (
                0.0,
                0.0,
                _LABEL_Z0 + _LABEL_DZ * rank,
            )
            # The head mesh is in link-6 coordinates: place it from the tip pose.
            T = T_pb_se @ self._T_se_l6
            h.wxyz = quat_wxyz_from_R(T[:3, :3])
            h.position = T[:3, 3]

    def set_log_ghost(self, T_pb_pe: Vec | None, T_pb_se: Vec | None) -> None:
        """The cell as a loaded log measured it at one instant: a translucent platform and head
        (None: not measured then), labelled; both None and hidden when no log is shown."""
        self.set_pair_ghost("log", T_pb_pe, T_pb_se)

    def set_pair_ghost(self, key: str, T_pb_pe: Vec | None, T_pb_se: Vec | None) -> None:
        """A translucent platform and head of one of ``PAIR_GHOSTS`` (its colour and label), each
        hidden when None: a log's or a shadowed cell's as measured, the shadow twin's."""
        scene = self.server.scene
        ghost = self._pairs.setdefault(key, {})
        if not ghost:
            colour, text, label_dz = PAIR_GHOSTS[key]
            for name, mesh in (("platform", self._platform_mesh), ("head", self._head_mesh)):
                ghost[name] = scene.add_mesh_simple(
                    f"/cell/{key}/{name}",
                    np.asarray(mesh.vertices, np.float32),
                    np.asarray(mesh.faces, np.uint32),
                    color=colour,
                    opacity=0.4,
                    visible=False,
                )
            ghost["label"] = scene.add_label(f"/cell/{key}/label", text, visible=False)
            ghost["label_dz"] = label_dz
        with self.server.atomic():
            for name, T in (("platform", T_pb_pe), ("head", T_pb_se)):
                h = ghost[name]
                if T is None:
                    if h.visible:
                        h.visible = False
                    continue
                # The head mesh is in link-6 coordinates: placed from the tip's pose.
                M = T @ self._T_se_l6 if name == "head" else T
                h.wxyz = quat_wxyz_from_R(M[:3, :3])
                h.position = M[:3, 3]
                if not h.visible:
                    h.visible = True
            label = ghost["label"]
            where = T_pb_se if T_pb_se is not None else T_pb_pe
            if label.visible != (where is not None):
                label.visible = where is not None
            if where is not None:
                label.position = where[:3, 3] + (0.0, 0.0, ghost["label_dz"])

    def set_mandrel(self, mesh: Triangles) -> None:
        """Replace the mandrel mesh (in F_ref); sent once, then moved with the stage."""
        if self._mandrel is not None:
            if self._mandrel_mesh is mesh:
                return
            self._mandrel.remove()
        self._mandrel_mesh = mesh
        self._mandrel = self.server.scene.add_mesh_simple(
            "/cell/leader/mandrel",
            np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.uint32),
            color=(205, 190, 160),
            flat_shading=False,
        )

    def update(self, snap: SceneSnapshot) -> None:
        """Copy one snapshot into the handles, atomically."""
        poses = part_paths(snap.parts)
        with self.server.atomic():
            for path, T in poses.items():
                h = self._handles.get(path)
                if h is not None:
                    h.wxyz = quat_wxyz_from_R(T[:3, :3])
                    h.position = T[:3, 3]
            stage = snap.parts.stage
            q = quat_wxyz_from_R(stage[:3, :3])
            targets: list[viser.MeshHandle | viser.FrameHandle] = [self.frames["F_ref"], self.ref]
            if self._mandrel is not None:
                targets.append(self._mandrel)
            for target in targets:
                target.wxyz = q
                target.position = stage[:3, 3]
            self.frames["F_se"].wxyz = quat_wxyz_from_R(snap.T_pb_se[:3, :3])
            self.frames["F_se"].position = snap.T_pb_se[:3, 3]
            self._update_reflectors(snap)
            self.update_ghosts(snap.ghosts)
            if snap.laid_version != self._laid_version:
                self._laid_version = snap.laid_version
                # With a part, the tow on it tells more than the tip's path: show one of them.
                self.set_laid_path(snap.laid if snap.tow is None else None)
                self.set_tow(snap.tow)
