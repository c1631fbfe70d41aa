"""Robot descriptions generated from the cell: link meshes (trimesh) and URDF text.

The same functions build the committed nominal assets (assets/robots: ``make assets``, i.e.
assets/generate.py, checked for staleness by the tests) and, at plant start-up, the true cell's URDFs in a temporary
folder (the true arm differs from the nominal by the injected kinematic error). Link shapes are
nominal in every plant, so a plant takes them from the committed assets (``committed_parts``: the
meshes and ``parts.json``, what a URDF says of each part besides its mesh) and builds them with
trimesh only where the assets are not there; building them costs trimesh's import, over half a
second of a headless run's start-up.

Bodies (each link's frame is its URDF frame, with the centre of mass placed at the frame origin
so that pybullet's COM frames and our frames coincide):

* ``m20ia``: ``base`` (pedestal, F_sb), ``link1`` .. ``link6`` (joint frames after rotation),
  ``head`` (fixed to link 6) and ``tip`` (fixed, F_se).
* ``rss_base``: the leader's base plate (F_pb) and six ``crank{i}`` links; crank joint frames have
  x along the (signed) radial rotation axis, y along the crank, z up.
* ``rss_platform``: ``platform`` (F_pe) and ``stage`` (revolute about z; F_ref) carrying the chuck.
* ``rss_rod``: one rod, z from its lower to its upper spherical joint (six instances).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, replace
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.model.cell import Cell, ParallelRobot
from twin.model.frames import T_from_pose, se3, zyx_from_rot

if TYPE_CHECKING:
    import trimesh

Vec = NDArray[np.float64]

__all__ = [
    "Part",
    "PartInfo",
    "part_infos",
    "committed_parts",
    "committed_hulls",
    "collision_hulls",
    "collision_stems",
    "crank_joint_frames",
    "hull_of",
    "Hull",
    "ASSETS_DIR",
    "arm_parts",
    "leader_parts",
    "all_parts",
    "sensor_bar_mesh",
    "urdfs",
    "mesh_files",
    "mesh_obj_text",
    "write_assets",
]

MESH_SECTIONS = 24
"""Facets around each cylinder (enough to look round, few enough to keep ray tests cheap)."""
ASSETS_DIR = files("twin.assets") / "robots"
"""The committed nominal descriptions (``make assets``): URDFs, ``meshes/``, ``parts.json`` and
``hulls.json``; package data (assets/robots), so found wherever the package is installed."""
PARTS_FILE = "parts.json"
"""File name, in ASSETS_DIR, of the committed ``PartInfo`` records."""
HULLS_FILE = "hulls.json"
"""File name, in ASSETS_DIR, of the committed collision hulls (``Hull`` by mesh file stem)."""
HULL_DIGITS = 9
"""Decimals [m] the hulls' planes and spheres are rounded to (1 nm)."""


class Hull(NamedTuple):
    """A convex collision piece in its link's frame."""

    planes: Vec
    """(k, 4) face planes (n, d) [-, m]: the hull is where n . x <= d for every one."""
    sphere: Vec
    """(4,) a sphere holding it: centre (3) [m] and radius [m]."""


@dataclass(frozen=True)
class PartInfo:
    """What a URDF says of a part besides its mesh: name, colour, mass, inertia's box, pieces."""

    name: str
    """Link name (also the mesh file stem)."""
    rgba: tuple[float, float, float, float]
    """Display colour."""
    mass: float
    """Mass [kg]."""
    extents: tuple[float, float, float]
    """Size of the mesh's bounding box [m] (the inertia is that solid box's)."""
    collision_pieces: int
    """Collision meshes ``{name}_c{i}.obj``; 0: the mesh itself collides."""


@dataclass(frozen=True)
class Part:
    """One rigid link: its name, mesh in its own frame [m], colour and mass."""

    name: str
    """Link name (also the mesh file stem)."""
    mesh: trimesh.Trimesh
    """Geometry in the link frame [m]."""
    rgba: tuple[float, float, float, float]
    """Display colour."""
    mass: float
    """Mass [kg] (inertia is a solid box estimate of the mesh bounds)."""
    collision: tuple[trimesh.Trimesh, ...] = ()
    """Collision pieces, each made convex by pybullet separately (default: the mesh itself).
    Several pieces keep hollows between them, which one convex hull would fill."""

    @property
    def collision_meshes(self) -> tuple[trimesh.Trimesh, ...]:
        """The pieces pybullet collides with."""
        return self.collision or (self.mesh,)

    @property
    def info(self) -> PartInfo:
        """The part as its URDF sees it."""
        ext = self.mesh.extents if not self.mesh.is_empty else np.full(3, 0.01)
        return PartInfo(
            self.name,
            self.rgba,
            self.mass,
            (float(ext[0]), float(ext[1]), float(ext[2])),
            len(self.collision),
        )


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    import trimesh.creation

    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi_a - lo_a, transform=se3(np.eye(3), 0.5 * (lo_a + hi_a)))


def _cyl(
    radius: float, p0: tuple[float, float, float], p1: tuple[float, float, float]
) -> trimesh.Trimesh:
    """Cylinder of radius [m] between two points [m]."""
    import trimesh.creation

    return trimesh.creation.cylinder(
        radius=radius, segment=np.array([p0, p1], float), sections=MESH_SECTIONS
    )


def _union(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    """Watertight union (manifold3d) of overlapping primitives."""
    import trimesh.boolean

    if len(meshes) == 1:
        return meshes[0]
    out = trimesh.boolean.union(list(meshes), engine="manifold")
    return out


ORANGE = (0.95, 0.75, 0.1, 1.0)
GREY = (0.55, 0.57, 0.6, 1.0)
DARK = (0.25, 0.27, 0.3, 1.0)
STEEL = (0.75, 0.77, 0.8, 1.0)
BLUE = (0.2, 0.45, 0.8, 1.0)


def arm_parts(cell: Cell) -> list[Part]:
    """Meshes of the M-20iA links (pedestal, 6 links, head) in their link frames."""
    j = cell.arm.joints
    z1 = j[0].origin_xyz[2]
    a2 = j[1].origin_xyz[0]
    l2 = j[2].origin_xyz[2]
    a3 = j[3].origin_xyz[2]
    d4 = j[4].origin_xyz[0]
    d6 = j[5].origin_xyz[0]
    floor = cell.floor_z_m
    parts = [
        Part(
            "base",
            _union(_box((-0.3, -0.3, floor), (0.3, 0.3, 0.0)), _cyl(0.2, (0, 0, 0), (0, 0, 0.2))),
            DARK,
            0.0,
        ),
        Part(
            "link1",
            _union(
                _cyl(0.17, (0, 0, 0.2 - z1), (0, 0, -0.05)),
                _box((-0.12, -0.16, -0.12), (a2 + 0.1, 0.16, 0.08)),
            ),
            ORANGE,
            60.0,
        ),
        Part(
            "link2",
            _union(
                _box((-0.08, -0.09, -0.08), (0.08, 0.09, l2 + 0.02)),
                _cyl(0.1, (0, -0.12, 0), (0, 0.12, 0)),
            ),
            ORANGE,
            30.0,
        ),
        Part(
            "link3",
            _union(
                _box((-0.12, -0.1, -0.09), (0.12, 0.1, a3 + 0.07)),
                _cyl(0.09, (0, -0.11, 0), (0, 0.11, 0)),
            ),
            ORANGE,
            20.0,
        ),
        Part(
            "link4",
            _union(
                _cyl(0.065, (0.0, 0, 0), (d4 - 0.06, 0, 0)), _cyl(0.075, (0.0, 0, 0), (0.12, 0, 0))
            ),
            ORANGE,
            10.0,
        ),
        Part(
            "link5",
            _union(
                _cyl(0.05, (-0.03, 0, 0), (d6 - 0.012, 0, 0)),
                _cyl(0.055, (0, -0.06, 0), (0, 0.06, 0)),
            ),
            DARK,
            3.0,
        ),
        Part("link6", _cyl(0.045, (-0.012, 0, 0), (0.0, 0, 0)), DARK, 0.5),
        _head_part(cell),
    ]
    return parts


def _head_part(cell: Cell) -> Part:
    """The head in link-6 coordinates: body, roller fork, roller, and the back reflector plate.

    Collision pieces: body, fork and plate (separate hulls, so the reflectors on the body's faces
    stay outside them). The roller is left out of collision on purpose: it touches the mandrel by
    design, and the contact queries then report only parts of the head that must not touch it.
    """
    h = cell.head
    L, W, H = h.body_size
    tip_x = h.tip_pose_l6[0]
    r = h.roller_radius
    body = _box((0.0, -0.5 * W, -0.5 * H), (L, 0.5 * W, 0.5 * H))
    fork = _box(
        (L - 0.01, -0.5 * h.roller_width - 0.008, -0.015),
        (tip_x - r, 0.5 * h.roller_width + 0.008, 0.015),
    )
    roller = _cyl(
        r, (tip_x - r, -0.5 * h.roller_width, 0.0), (tip_x - r, 0.5 * h.roller_width, 0.0)
    )
    s = h.plate_half_size
    plate = _box((h.plate_x - 0.002, -s, -s), (h.plate_x + 0.002, s, s))
    return Part("head", _union(body, fork, roller, plate), BLUE, 4.0, (body, fork, plate))


def leader_parts(cell: Cell) -> list[Part]:
    """Meshes of the 6-RSS (base, crank, rod, platform) and the stage with its chuck."""
    lr = cell.leader
    floor = cell.floor_z_m
    pivots = [
        _box(tuple(b - [0.03, 0.03, 0.05]), tuple(b + [0.03, 0.03, 0.03]))
        for b in lr.base_points_pb
    ]
    base = _union(_cyl(lr.base_radius + 0.06, (0, 0, floor), (0, 0, -0.06)), *pivots)
    crank = _union(_box((-0.015, -0.02, -0.015), (0.015, lr.crank_m + 0.012, 0.015)))
    rod = _cyl(0.008, (0, 0, 0.0), (0, 0, lr.rod_m))
    platform = _cyl(lr.platform_plate_radius, (0, 0, -lr.platform_thickness), (0, 0, 0.0))
    st, ch = cell.stage, cell.chuck
    jaws = []
    for k in range(3):
        t = 2 * math.pi * k / 3
        c, s = math.cos(t), math.sin(t)
        jaw = _box(
            (ch.radius - 0.018, -0.012, st.height),
            (ch.radius + 0.004, 0.012, st.height + ch.height + 0.02),
        )
        jaw.apply_transform(se3(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), (0, 0, 0)))
        jaws.append(jaw)
    stage = _union(
        _cyl(st.radius, (0, 0, 0.0), (0, 0, st.height)),
        _cyl(ch.radius, (0, 0, st.height - 0.001), (0, 0, st.height + ch.height)),
        _box(
            (st.radius - 0.03, -0.008, st.height - 0.004),
            (st.radius + 0.004, 0.008, st.height + 0.004),
        ),
        *jaws,
    )
    return [
        Part("rss_base", base, DARK, 0.0),
        Part("crank", crank, GREY, 1.0),
        Part("rod", rod, STEEL, 0.3),
        Part("platform", platform, GREY, 8.0),
        Part("stage", stage, STEEL, 5.0),
    ]


def sensor_bar_mesh(cell: Cell) -> trimesh.Trimesh:
    """The photogrammetry bar in F_ps [m]: a beam along x with two camera heads and a mast."""
    b = cell.sensor.baseline_m
    parts = [_box((-0.5 * b - 0.08, -0.04, -0.12), (0.5 * b + 0.08, 0.04, -0.04))]
    for cam in cell.sensor.cameras:
        x = cam.pose_ps[0]
        parts.append(_cyl(0.045, (x, 0, -0.06), (x, 0, 0.03)))
    return _union(*parts)


def _inertia_xml(part: PartInfo) -> str:
    m = max(part.mass, 1e-3)
    ext = part.extents
    ixx = m * (ext[1] ** 2 + ext[2] ** 2) / 12.0
    iyy = m * (ext[0] ** 2 + ext[2] ** 2) / 12.0
    izz = m * (ext[0] ** 2 + ext[1] ** 2) / 12.0
    return (
        f'    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{m:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>\n'
    )


def collision_stems(part: PartInfo) -> tuple[str, ...]:
    """The file stems of the meshes a part collides with (pybullet makes each one convex)."""
    if part.collision_pieces:
        return tuple(f"{part.name}_c{i}" for i in range(part.collision_pieces))
    return (part.name,)


def _link_xml(part: PartInfo | None, name: str, mesh_dir: str) -> str:
    if part is None:
        return (
            f'  <link name="{name}">\n    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/>'
            '<inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>\n  </link>\n'
        )
    r, g, b, a = part.rgba
    geom = f'<geometry><mesh filename="{mesh_dir}/{part.name}.obj"/></geometry>'
    stems = collision_stems(part)
    coll = "".join(
        f'    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><mesh filename="{mesh_dir}/{st}.obj"/></geometry></collision>\n'
        for st in stems
    )
    return (
        f'  <link name="{name}">\n'
        + _inertia_xml(part)
        + f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/>{geom}'
        f'<material name="{part.name}_mat"><color rgba="{r:.3g} {g:.3g} {b:.3g} {a:.3g}"/></material></visual>\n'
        + coll
        + "  </link>\n"
    )


def _f(v: float) -> str:
    return f"{v:.12g}"


def _joint_xml(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    axis: tuple[float, float, float] | None = None,
    limits: tuple[float, float, float] | None = None,
) -> str:
    s = f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/><child link="{child}"/>\n'
    s += (
        f'    <origin xyz="{" ".join(_f(v) for v in xyz)}" rpy="{" ".join(_f(v) for v in rpy)}"/>\n'
    )
    if axis is not None:
        s += f'    <axis xyz="{" ".join(_f(v) for v in axis)}"/>\n'
    if limits is not None:
        lo, hi, v = limits
        s += f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" velocity="{_f(v)}" effort="100000"/>\n'
        s += '    <dynamics damping="0" friction="0"/>\n'
    return s + "  </joint>\n"


def _rpy(T: np.ndarray) -> tuple[float, float, float]:
    yaw, pitch, roll = zyx_from_rot(T[:3, :3])
    return (roll, pitch, yaw)


def crank_joint_frames(leader: ParallelRobot) -> Vec:
    """(6, 4, 4) the crank joints' frames T_pb_joint at zero crank angle: x along the signed
    rotation axis u_i x z, y along the crank direction u_i, z up, at the base points; a crank
    link's frame is T_pb_joint Rot(x, q_i)."""
    out = np.empty((6, 4, 4))
    for i in range(6):
        x = np.cross(leader.crank_dirs_pb[i], [0.0, 0.0, 1.0])
        R = np.column_stack([x, leader.crank_dirs_pb[i], [0.0, 0.0, 1.0]])
        out[i] = se3(R, leader.base_points_pb[i])
    return out


def urdfs(
    cell: Cell, mesh_dir: str = "meshes", parts: dict[str, PartInfo] | None = None
) -> dict[str, str]:
    """URDF texts of the cell's bodies, keyed by body name, meshes referenced under mesh_dir.

    Kinematics (joint origins, limits) come from ``cell``; the link meshes, masses and colours
    from ``parts`` (default: ``part_infos(cell)``). The plant passes the nominal cell's there, so
    a true arm with sub-millimetre errors reuses the committed meshes.
    """
    if parts is None:
        parts = part_infos(cell)
    # Serial arm.
    arm = '<?xml version="1.0"?>\n<!-- generated by twin/description.py from twin/cell.py: do not edit -->\n'
    arm += '<robot name="m20ia">\n' + _link_xml(parts["base"], "base", mesh_dir)
    parent = "base"
    for i, jt in enumerate(cell.arm.joints, start=1):
        arm += _link_xml(parts[f"link{i}"], f"link{i}", mesh_dir)
        arm += _joint_xml(
            jt.name,
            "revolute",
            parent,
            f"link{i}",
            jt.origin_xyz,
            jt.origin_rpy,
            jt.axis,
            (jt.lower, jt.upper, jt.vmax),
        )
        parent = f"link{i}"
    arm += _link_xml(parts["head"], "head", mesh_dir)
    arm += _joint_xml("head_mount", "fixed", "link6", "head", (0, 0, 0), (0, 0, 0))
    arm += _link_xml(None, "tip", mesh_dir)
    T_tip = T_from_pose(cell.head.tip_pose_l6)
    arm += _joint_xml("tip_frame", "fixed", "head", "tip", tuple(T_tip[:3, 3]), _rpy(T_tip))
    arm += "</robot>\n"

    # 6-RSS base with its six cranks.
    lr = cell.leader
    rb = '<?xml version="1.0"?>\n<!-- generated by twin/description.py from twin/cell.py: do not edit -->\n'
    rb += '<robot name="rss_base">\n' + _link_xml(parts["rss_base"], "rss_base", mesh_dir)
    lo, hi = lr.crank_limits_rad
    for i, T_pb_joint in enumerate(crank_joint_frames(lr)):
        crank = replace(parts["crank"], name=f"crank{i + 1}")
        rb += _link_xml(crank, f"crank{i + 1}", mesh_dir).replace(
            f"{mesh_dir}/crank{i + 1}.obj", f"{mesh_dir}/crank.obj"
        )
        rb += _joint_xml(
            f"crank{i + 1}",
            "revolute",
            "rss_base",
            f"crank{i + 1}",
            tuple(lr.base_points_pb[i]),
            _rpy(T_pb_joint),
            (1.0, 0.0, 0.0),
            (lo, hi, lr.crank_vmax),
        )
    rb += "</robot>\n"

    # Platform with the rotary stage and chuck.
    st = cell.stage
    pf = '<?xml version="1.0"?>\n<!-- generated by twin/description.py from twin/cell.py: do not edit -->\n'
    pf += '<robot name="rss_platform">\n' + _link_xml(parts["platform"], "platform", mesh_dir)
    pf += _link_xml(parts["stage"], "stage", mesh_dir)
    pf += _joint_xml(
        "stage",
        "revolute",
        "platform",
        "stage",
        (0, 0, 0),
        (0, 0, 0),
        (0.0, 0.0, -1.0),  # Eq. 17: T_pe_ref = Rz(theta)^T, a positive theta turns about -z
        (st.limits_rad[0], st.limits_rad[1], st.vmax),
    )
    pf += "</robot>\n"

    rod = '<?xml version="1.0"?>\n<!-- generated by twin/description.py from twin/cell.py: do not edit -->\n'
    rod += '<robot name="rss_rod">\n' + _link_xml(parts["rod"], "rod", mesh_dir) + "</robot>\n"
    return {"m20ia": arm, "rss_base": rb, "rss_platform": pf, "rss_rod": rod}


@functools.lru_cache(maxsize=8)
def all_parts(cell: Cell) -> dict[str, Part]:
    """Arm and leader parts of a cell by name (cached: the mesh unions take about a second)."""
    return {p.name: p for p in arm_parts(cell) + leader_parts(cell)}


def part_infos(cell: Cell) -> dict[str, PartInfo]:
    """Every part's ``PartInfo`` by name, from its mesh."""
    return {name: p.info for name, p in all_parts(cell).items()}


def _parts_json(infos: dict[str, PartInfo]) -> str:
    """parts.json's text: floats as Python writes them, so they read back exactly."""
    rows = {
        n: {
            "rgba": list(i.rgba),
            "mass": i.mass,
            "extents": list(i.extents),
            "collision_pieces": i.collision_pieces,
        }
        for n, i in infos.items()
    }
    lines = [f"  {json.dumps(n)}: {json.dumps(r)}" for n, r in sorted(rows.items())]
    return "{\n" + ",\n".join(lines) + "\n}\n"


@functools.lru_cache(maxsize=1)
def committed_parts() -> tuple[dict[str, PartInfo], dict[str, str]] | None:
    """The nominal cell's parts as committed (``make assets``): their ``PartInfo`` records and the
    OBJ texts of their meshes by file stem, read once; None when the assets are not there (a copy
    of the package without its data) or not whole.
    tests/plant/test_description.py keeps them current."""
    try:
        rows = json.loads((ASSETS_DIR / PARTS_FILE).read_text())
        infos = {
            n: PartInfo(
                n,
                (r["rgba"][0], r["rgba"][1], r["rgba"][2], r["rgba"][3]),
                r["mass"],
                (r["extents"][0], r["extents"][1], r["extents"][2]),
                r["collision_pieces"],
            )
            for n, r in rows.items()
        }
        stems = [
            st
            for i in infos.values()
            for st in (i.name, *(f"{i.name}_c{k}" for k in range(i.collision_pieces)))
        ]
        texts = {st: (ASSETS_DIR / "meshes" / f"{st}.obj").read_text() for st in stems}
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return None
    return infos, texts


def hull_of(mesh: trimesh.Trimesh) -> Hull:
    """The convex hull pybullet makes of a collision mesh, as face planes and a bounding sphere.

    Coplanar faces share one plane; the numbers are rounded to 1 nm (HULL_DIGITS), far below
    what the lines of sight resolve (twin/plant/sight.py), so the committed file reads the same
    on every machine."""
    h = mesh.convex_hull
    n = np.asarray(h.face_normals)
    d = np.einsum("ij,ij->i", n, np.asarray(h.triangles)[:, 0])
    planes = np.unique(np.round(np.column_stack([n, d]), HULL_DIGITS), axis=0)
    v = np.asarray(h.vertices)
    centre = np.round(0.5 * (v.min(axis=0) + v.max(axis=0)), HULL_DIGITS)
    # Rounded up, so the sphere holds every vertex.
    radius = math.ceil(float(np.linalg.norm(v - centre, axis=1).max()) * 10**HULL_DIGITS)
    return Hull(planes, np.array([*centre, radius / 10**HULL_DIGITS]))


def collision_hulls(cell: Cell) -> dict[str, Hull]:
    """The hull of every collision mesh of a cell's parts, keyed by file stem."""
    meshes = mesh_files(cell)
    return {
        st: hull_of(meshes[st])
        for info in part_infos(cell).values()
        for st in collision_stems(info)
    }


def _hulls_json(hulls: dict[str, Hull]) -> str:
    """hulls.json's text: one line per stem, floats as Python writes them."""
    lines = [
        f"  {json.dumps(st)}: "
        + json.dumps({"sphere": h.sphere.tolist(), "planes": h.planes.tolist()})
        for st, h in sorted(hulls.items())
    ]
    return "{\n" + ",\n".join(lines) + "\n}\n"


@functools.lru_cache(maxsize=1)
def committed_hulls() -> dict[str, Hull] | None:
    """The nominal parts' collision hulls as committed (``make assets``), read once; None when
    the file is not there or not whole. tests/plant/test_description.py keeps it current."""
    try:
        rows = json.loads((ASSETS_DIR / HULLS_FILE).read_text())
        out = {}
        for st, r in rows.items():
            planes = np.array(r["planes"], dtype=float).reshape(-1, 4)
            sphere = np.array(r["sphere"], dtype=float).reshape(4)
            out[st] = Hull(planes, sphere)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return out


def mesh_files(cell: Cell) -> dict[str, trimesh.Trimesh]:
    """Every mesh file of the descriptions, keyed by file stem."""
    out = {}
    for name, p in all_parts(cell).items():
        out[name] = p.mesh
        for i, piece in enumerate(p.collision):
            out[f"{name}_c{i}"] = piece
    out["sensor_bar"] = sensor_bar_mesh(cell)
    return out


def write_assets(cell: Cell, out_dir: Path, mesh_subdir: str = "meshes") -> list[Path]:
    """Write URDFs and OBJ meshes for a cell into out_dir; returns the written paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / mesh_subdir).mkdir(exist_ok=True)
    written = []
    for name, mesh in mesh_files(cell).items():
        path = out_dir / mesh_subdir / f"{name}.obj"
        path.write_text(mesh_obj_text(mesh))
        written.append(path)
    infos = part_infos(cell)
    for name, text in urdfs(cell, mesh_subdir, infos).items():
        path = out_dir / f"{name}.urdf"
        path.write_text(text)
        written.append(path)
    path = out_dir / PARTS_FILE
    path.write_text(_parts_json(infos))
    written.append(path)
    path = out_dir / HULLS_FILE
    path.write_text(_hulls_json(collision_hulls(cell)))
    written.append(path)
    return written


def mesh_obj_text(mesh: trimesh.Trimesh) -> str:
    """A minimal, deterministic Wavefront OBJ (vertices at 0.1 um, triangles) of a mesh."""
    lines = ["# generated by twin/description.py: do not edit"]
    lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in np.asarray(mesh.vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(mesh.faces)]
    return "\n".join(lines) + "\n"
