"""The plant: the true cell simulated in its own pybullet DIRECT client (design.md §5).

The plant is the only code that holds the true cell. It takes joint velocity commands for the six
arm joints, the six cranks and the stage, holds them over one control interval, clamps them to the
speed and position limits and steps physics in ``substeps`` equal steps that divide the interval.
A step moves each joint by its velocity (``PlantConfig.joint_motion``: kinematically by default,
pybullet being told the joints before it is asked about the bodies; or by pybullet's velocity
motors and solver), and pybullet answers what geometry is asked: ray tests and lines of sight
(``lines_blocked``, twin/plant/sight.py), contacts, the viewer's part poses.

**How the 6-RSS loops are closed.** The cranks are pybullet revolute joints driven by velocity
servos; the platform (with the stage joint and chuck) is a separate fixed-base body that is placed,
at the end of every control interval (the only instants at which anything observes the cell), at
the 6-RSS forward kinematics of the crank angles (Newton from the last solution, residual below
1e-11 m), and the six rods are placed between crank tips and platform joints. So the platform pose
equals FK(cranks) to rounding, far inside the 0.01 mm we hold it to (design.md §5); point-to-point
constraints would hold it only as well as the solver converges (0.015 mm at 1 kHz in a 4-bar, as
measured with pybullet 3.2.7) and cost more steps. The price: no leg forces are simulated, which the kinematic controllers of the paper do not need (speeds about
0.02 m/s, design.md §3). The mandrel is a static concave mesh placed at F_ref the same way.

Gravity is off: the arm's and cranks' servos are stiff velocity loops (industrial drives hold
their joints), so joint motion is what the commands and limits say. Bodies never push each other:
contact between the head and the mandrel is something ``contacts()`` reports, not a force that
would fight the servos (the paper's controllers are kinematic).
"""

from __future__ import annotations

import contextlib
import functools
import math
import tempfile
import weakref
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kinematics.rss import rod_frames, rss_fk, rss_ik
from twin.kinematics.serial import arm_fk, link_frames_into
from twin.model.cell import Cell, nominal_cell
from twin.model.cell_frames import T_pe_ref
from twin.model.control_interval import (
    CONTROL_DT,
    DEFAULT_JOINT_MOTION,
    JOINT_MOTIONS,
    PHYSICS_SUBSTEPS,
)
from twin.model.errors import CellConfigError, KinematicsError, PlantError
from twin.model.frames import (
    R_from_quat_xyzw,
    quat_xyzw_from_R,
    quat_xyzw_from_rows,
    se3,
)
from twin.model.timing import TimingProfile
from twin.model.triangles import Triangles
from twin.native import kernel
from twin.plant.bullet import pybullet
from twin.plant.description import (
    Hull,
    PartInfo,
    collision_hulls,
    collision_stems,
    committed_hulls,
    committed_parts,
    crank_joint_frames,
    mesh_files,
    mesh_obj_text,
    part_infos,
    urdfs,
)
from twin.plant.sight import Piece, Sight, box_planes

__all__ = [
    "PlantConfig",
    "TruthFrames",
    "RayHits",
    "Contact",
    "LimitFlags",
    "PartPoses",
    "Plant",
]

Vec = NDArray[np.float64]
_DRIVES = kernel("drives")
"""The dynamic drives' step: the compiled one (twin/plant/_drives.c) or, where it was not built
or ``AFP_TWIN_REFERENCE`` chooses it, the numpy reference of ``Plant.step`` (twin.native); they
agree bit for bit (tested)."""


@dataclass(frozen=True)
class PlantConfig:
    """How the plant steps."""

    control_dt: float = CONTROL_DT
    """Control interval [s] (the C-Track's fastest sample)."""
    substeps: int = PHYSICS_SUBSTEPS
    """Physics steps per control interval (3 -> 10 ms steps); dt_phys = control_dt / substeps.
    The joints move at constant commanded rates within an interval and nothing collides
    dynamically, so more steps change nothing measurable (the tests hold 1e-5 rad either way)."""
    joint_motion: str = DEFAULT_JOINT_MOTION
    """How a physics step moves the joints at their servos' velocities v: ``kinematic``, each
    joint q := q + v h (the servos are stiff, nothing pushes the bodies: design.md §5), pybullet
    being told the joints' positions whenever it is asked about the bodies (ray tests, contacts,
    a viewer's poses); or ``pybullet``, its velocity motors and multibody solver stepped (which
    reach the commanded rates to about 1e-8 rad a step, at a third of a sample's cost)."""
    motor_force: float = 1.0e6
    """Servo force/torque limit [N m] (``pybullet`` joint motion): stiff enough that joints move
    at the commanded speed."""
    solver_iterations: int = 50
    """Constraint solver iterations per physics step (``pybullet`` joint motion). With pybullet's
    defaults the wrist joints trail their velocity command by up to 0.5 %; 50 iterations bring
    that below 1e-5."""
    drives: TimingProfile = field(default_factory=TimingProfile)
    """Transport delay and drive response (the profile's measurement latency is the sensor's
    business, not the plant's). The default, ideal drives, follow each command at once."""

    def __post_init__(self) -> None:
        if not self.control_dt > 0:
            raise CellConfigError(f"plant: control_dt must be > 0 s, got {self.control_dt}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise CellConfigError(f"plant: substeps must be an integer >= 1, got {self.substeps}")
        if self.joint_motion not in JOINT_MOTIONS:
            raise CellConfigError(
                f"plant: joint_motion {self.joint_motion!r}; choose one of {', '.join(JOINT_MOTIONS)}"
            )

    @property
    def physics_dt(self) -> float:
        """Physics step [s]; divides control_dt exactly by construction."""
        return self.control_dt / self.substeps


class TruthFrames(NamedTuple):
    """Ground-truth poses of every frame of design.md §2, in F_pb (4, 4) each."""

    T_pb_ps: Vec
    """Photogrammetry sensor."""
    T_pb_sb: Vec
    """Serial base (true, with its calibration error)."""
    T_pb_pe: Vec
    """Platform centre."""
    T_pb_ref: Vec
    """Reference frame on the rotary stage."""
    T_pb_se: Vec
    """Head tip."""


class RayHits:
    """Result of a batched line-of-sight query (distances and names unpacked when asked: the
    sensor asks only which rays hit, about fifty a sample)."""

    def __init__(self, raw: list[tuple[Any, ...]], names: dict[int, str]) -> None:
        self._raw = raw
        self._names = names
        self._ids = np.fromiter(map(itemgetter(0), raw), np.int64, len(raw))
        self.hit: NDArray[np.bool_] = self._ids >= 0
        """(N,) True where something lies on the segment."""

    @property
    def fraction(self) -> Vec:
        """(N,) hit distance as a fraction of the segment (1 where nothing was hit)."""
        return np.array([r[2] if r[0] >= 0 else 1.0 for r in self._raw], float)

    @property
    def body(self) -> list[str]:
        """(N,) name of the body hit ('' where nothing)."""
        return [self._names.get(i, str(i)) if i >= 0 else "" for i in self._ids.tolist()]


# The lines of sight's frames (``Sight.frames``): the arm's base and links 1..6 (the head on
# link 6), the six cranks, the leader's base, the platform, the stage (F_ref, the mandrel's frame
# too) and the six rods.
_F_ARM, _F_CRANKS, _F_LEADER_BASE, _F_PLATFORM, _F_STAGE, _F_RODS, _N_FRAMES = (
    0,
    7,
    13,
    14,
    15,
    16,
    22,
)

COLLISION_MARGIN_M = 1e-6
"""The collision margin asked of the robots' links [m] (pybullet's default for meshes is 1 mm;
it takes effect on the fixed bases only, design.md §5)."""

_ARM_LINKS = ("base", *(f"link{i}" for i in range(1, 7)), "head")
"""The arm's link names by pybullet link index + 1 (the base is -1)."""


class Contact(NamedTuple):
    """A closest-point pair between two bodies (negative distance = penetration)."""

    body_a: str
    """First body, with link: ``follower/head``."""
    body_b: str
    """Second body, with link: ``mandrel``."""
    distance: float
    """Signed distance [m]."""
    point_a_pb: Vec
    """(3,) closest point on a, F_pb [m]."""


class LimitFlags(NamedTuple):
    """Which commands were clamped during the last control interval."""

    arm_speed: NDArray[np.bool_]
    """(6,) speed limit active."""
    arm_position: NDArray[np.bool_]
    """(6,) position limit active."""
    crank_speed: NDArray[np.bool_]
    """(6,) speed limit active."""
    crank_position: NDArray[np.bool_]
    """(6,) position limit active."""
    stage: bool
    """Stage speed or position limit active."""
    leader_blocked: bool
    """The cranks asked for a pose with no assembly; they were held."""
    clamped: bool
    """Any speed or position limit active: of the arm, the cranks or the stage."""


class PartPoses(NamedTuple):
    """World poses (4, 4) in F_pb of every visible part, for a viewer (the web twin's scene)."""

    arm_base: Vec
    """(4, 4) the arm's base (true)."""
    arm_links: Vec
    """(7, 4, 4) arm links 1 to 6, then the head (link frames, as in the URDF)."""
    cranks: Vec
    """(6, 4, 4) the leader's cranks."""
    rods: Vec
    """(6, 4, 4) the leader's rods (z along the rod, from crank tip to platform joint)."""
    platform: Vec
    """(4, 4) the platform, F_pe."""
    stage: Vec
    """(4, 4) the stage, F_ref."""


@functools.lru_cache(maxsize=2)
def _mesh_texts(parts_cell: Cell) -> dict[str, str]:
    """OBJ texts of a cell's part meshes, made once per process and kept in memory (only where
    the committed assets are missing)."""
    return {name: mesh_obj_text(mesh) for name, mesh in mesh_files(parts_cell).items()}


_MESH_LISTS: dict[int, tuple[weakref.ref[Triangles], list[list[float]], list[int]]] = {}


def _mesh_lists(mesh: Triangles, name: str) -> tuple[list[list[float]], list[int]]:
    """The mesh's vertices and indices as the Python lists pybullet takes, made once per mesh.

    pybullet 3.2.7's createCollisionShape keeps a reference to every number of the lists it is
    given (measured: 3 MB per plant for the Y tube's 14,420 triangles, for ever). Handing it the
    same lists for the same mesh bounds that to one copy per mesh instead of one per plant.
    """
    entry = _MESH_LISTS.get(id(mesh))
    if entry is not None and entry[0]() is mesh:
        return entry[1], entry[2]
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces, dtype=np.int32)
    if len(v) == 0 or len(f) == 0 or not np.all(np.isfinite(v)):
        raise PlantError(f"mandrel {name!r}: empty or non-finite mesh cannot be mounted")
    key = id(mesh)
    lists = (v.tolist(), f.ravel().tolist())
    _MESH_LISTS[key] = (weakref.ref(mesh, lambda _: _MESH_LISTS.pop(key, None)), *lists)
    return lists


class Plant:
    """One simulated true cell in its own pybullet client.

    ``command(...)`` sets joint velocities [rad/s] held over the next control interval; ``step()``
    advances one interval. Encoders, truth and queries read the state at the last step.
    """

    def __init__(
        self,
        cell: Cell,
        mandrel_mesh: Triangles | None = None,
        *,
        config: PlantConfig | None = None,
        q_arm: ArrayLike | None = None,
        p_p: ArrayLike | None = None,
        theta: float = 0.0,
    ) -> None:
        self.cell = cell
        self.config = config or PlantConfig()
        self._kinematic = self.config.joint_motion == "kinematic"
        self._cid = pybullet.connect(pybullet.DIRECT)
        self._closed = False
        self._placed = False  # the leader's bodies stand where the last loop closure says
        try:
            self._build(mandrel_mesh)
            lr = cell.leader
            self.reset(
                cell.arm.home_q if q_arm is None else q_arm,
                lr.home_pose if p_p is None else p_p,
                theta,
            )
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ construction
    def _build(self, mandrel_mesh: Triangles | None) -> None:
        c = self._cid
        pybullet.resetSimulation(physicsClientId=c)
        pybullet.setGravity(0, 0, 0, physicsClientId=c)
        pybullet.setTimeStep(self.config.physics_dt, physicsClientId=c)
        pybullet.setPhysicsEngineParameter(
            numSolverIterations=self.config.solver_iterations,
            solverResidualThreshold=1e-12,
            # File caching keys pybullet's mesh cache by path: the descriptions live in a new
            # temporary folder per plant, so caching would only grow it (measured +0.4 MB a plant).
            enableFileCaching=0,
            physicsClientId=c,
        )
        # pybullet reads the URDFs and their meshes while loading them, never later: they live in
        # a temporary folder that is gone when loading ends (also on an error or Ctrl-C).
        with tempfile.TemporaryDirectory(prefix="afp_twin_urdf_") as tmp:
            self._load_bodies(Path(tmp))
        self._finish_build(mandrel_mesh)

    def _load_bodies(self, folder: Path) -> None:
        """Write the cell's descriptions into folder and load them into this client."""
        c = self._cid
        # Part shapes are nominal; the true cell moves the joints. The committed meshes serve
        # where they are; else they are built. Either way they are written beside the URDFs.
        committed = committed_parts()
        hulls = committed_hulls() if committed is not None else None
        if committed is not None:
            infos, texts = committed
        else:
            parts = nominal_cell()
            infos, texts = part_infos(parts), _mesh_texts(parts)
        self._infos: dict[str, PartInfo] = infos
        self._hulls: dict[str, Hull] | None = hulls  # made when first needed where not committed
        for name, text in texts.items():
            (folder / f"{name}.obj").write_text(text)
        paths = {}
        for name, text in urdfs(self.cell, str(folder), infos).items():
            paths[name] = str(folder / f"{name}.urdf")
            (folder / f"{name}.urdf").write_text(text)
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE
        T_sb = self.cell.T_pb_sb
        self.arm = pybullet.loadURDF(
            paths["m20ia"],
            basePosition=T_sb[:3, 3].tolist(),
            baseOrientation=quat_xyzw_from_R(T_sb[:3, :3]).tolist(),
            useFixedBase=True,
            flags=flags,
            physicsClientId=c,
        )
        self.rss_base = pybullet.loadURDF(
            paths["rss_base"], useFixedBase=True, flags=flags, physicsClientId=c
        )
        self.platform = pybullet.loadURDF(
            paths["rss_platform"], useFixedBase=True, flags=flags, physicsClientId=c
        )
        self.rods = [
            pybullet.loadURDF(paths["rss_rod"], useFixedBase=True, flags=flags, physicsClientId=c)
            for _ in range(6)
        ]

    def _finish_build(self, mandrel_mesh: Triangles | None) -> None:
        c = self._cid
        for body in (self.arm, self.rss_base, self.platform):
            for link in range(-1, pybullet.getNumJoints(body, physicsClientId=c)):
                # pybullet's default 0.04 link damping would act as drag on the servos; a 1 um
                # collision margin keeps closest-point distances true (the default adds ~1 mm).
                # pybullet applies it to the fixed bases only: the links keep their 1 mm, so
                # their distances are 1 mm short and rays reach 2 mm past them (design.md §5).
                # Not 0: with a margin of exactly 0, pybullet's ray test passed through the
                # fixed bases (the pedestal, the leader's base plate, the platform) in about nine
                # lines of ten (tests/plant/test_plant.py).
                pybullet.changeDynamics(
                    body,
                    link,
                    linearDamping=0.0,
                    angularDamping=0.0,
                    jointDamping=0.0,
                    collisionMargin=COLLISION_MARGIN_M,
                    physicsClientId=c,
                )
        arm, lr, st = self.cell.arm, self.cell.leader, self.cell.stage
        self._lo = np.concatenate(
            [arm.lower, np.full(6, lr.crank_limits_rad[0]), [st.limits_rad[0]]]
        )
        self._hi = np.concatenate(
            [arm.upper, np.full(6, lr.crank_limits_rad[1]), [st.limits_rad[1]]]
        )
        self._vmax = np.concatenate([arm.vmax, np.full(6, lr.crank_vmax), [st.vmax]])
        self._force6 = [self.config.motor_force] * 6
        self._arm_joints = list(range(6))
        self._arm_tip_link = 7  # joints: J1..J6 (0-5), head_mount (6), tip_frame (7)
        self._head_link = 6
        self._crank_joints = list(range(6))
        self._stage_joint = 0
        self.mandrel: int | None = None
        self.mandrel_name = ""
        self._T_pb_pe = np.eye(4)  # set by reset(); only needed here to place a mandrel
        self._tip_cache: tuple[Vec, Vec] | None = None  # (arm reading, T_pb_se) of the last query
        # Joint readings of the current physics state: one sample asks for them about ten times,
        # pybullet is asked once per state (``_forget_joints`` after every physics step and reset).
        self._arm_read: Vec | None = None
        self._cranks_read: Vec | None = None
        self._stage_read: float | None = None
        self._drive_consts: tuple[float, Vec, Vec] | None = None  # (h, gain, cap) of the drives
        # Kinematic joint motion's state (PlantConfig.joint_motion): the 13 joints' positions
        # [rad] (arm, cranks, stage; pybullet's until reset() sets them), their last velocities
        # [rad/s], and whether pybullet has been told the positions since they moved.
        self._q = np.zeros(13)
        self._v_joints = np.zeros(13)
        self._joints_told = True
        self._names = {
            self.arm: "follower",
            self.rss_base: "leader_base",
            self.platform: "platform",
        }
        for i, r in enumerate(self.rods):
            self._names[r] = f"rod{i + 1}"
        self._bodies: list[int] = []
        for body in (self.arm, self.rss_base, self.platform, *self.rods):
            self._no_contact_response(body)
        # Lines of sight (twin/plant/sight.py): the pieces' constant frames and what moves them.
        self._obstacles: set[int] = set()  # bodies the pieces do not know: pybullet decides
        self._margins: dict[tuple[int, int], float] = {}  # (body, link) -> collision margin [m]
        self._mandrel_box: Piece | None = None
        self._sight: Sight | None = None
        self._T_pb_sb_rows = np.ascontiguousarray(self.cell.T_pb_sb[:3])
        self._crank_origins = np.ascontiguousarray(
            crank_joint_frames(self.cell.leader)[:, :3].reshape(6, 12)
        )
        self._rod_pq = np.zeros((6, 7))  # the rods' placed poses (position, quaternion xyzw)
        self._T_pb_ref_placed = np.eye(4)  # F_ref where the stage and mandrel were placed
        if mandrel_mesh is not None:
            self.set_mandrel(mandrel_mesh)  # which builds the pieces with the mandrel's
        else:
            self._build_sight()

    def _build_sight(self) -> None:
        """The lines of sight's pieces: every link's collision hulls on its frame, and a box
        around the mandrel (only a bound: the mesh may be concave); None where not compiled."""
        if not Sight.compiled():
            return
        if self._hulls is None:
            self._hulls = collision_hulls(nominal_cell())
        hulls, infos = self._hulls, self._infos

        def on(part: str, frame: int) -> list[Piece]:
            return [
                Piece(frame, hulls[st].planes, hulls[st].sphere, True)
                for st in collision_stems(infos[part])
            ]

        pieces = on("base", _F_ARM)
        for i in range(1, 7):
            pieces += on(f"link{i}", _F_ARM + i)
        pieces += on("head", _F_ARM + 6)  # fixed to link 6 at its frame
        pieces += on("rss_base", _F_LEADER_BASE)
        for i in range(6):
            pieces += on("crank", _F_CRANKS + i) + on("rod", _F_RODS + i)
        pieces += on("platform", _F_PLATFORM) + on("stage", _F_STAGE)
        if self._mandrel_box is not None:
            pieces.append(self._mandrel_box)
        sight = Sight(pieces, _N_FRAMES)
        sight.frames[_F_ARM] = self._T_pb_sb_rows.ravel()
        sight.frames[_F_LEADER_BASE] = np.eye(4)[:3].ravel()  # rss_base is loaded at F_pb
        self._sight = sight

    def set_mandrel(self, mesh: Triangles, name: str = "mandrel") -> None:
        """Mount a mandrel (mesh in F_ref [m]) on the chuck, replacing the current one."""
        c = self._cid
        self._margins.clear()  # pybullet may give a new body a removed one's id
        if self.mandrel is not None:
            pybullet.removeBody(self.mandrel, physicsClientId=c)
            del self._names[self.mandrel]
            self._bodies.remove(self.mandrel)
            self.mandrel = None
        vertices, indices = _mesh_lists(mesh, name)
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=c,
        )
        self.mandrel = pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=shape, physicsClientId=c
        )
        self.mandrel_name = name
        self._names[self.mandrel] = "mandrel"
        self._no_contact_response(self.mandrel)
        self._place_mandrel()
        v = np.asarray(mesh.vertices, dtype=float)  # in F_ref, which the stage's frame is
        self._mandrel_box = Piece(_F_STAGE, *box_planes(v.min(axis=0), v.max(axis=0)), False)
        self._build_sight()

    def _no_contact_response(self, body: int) -> None:
        """Take a new body out of the dynamics' contact pairs with every body already there.

        The twin is kinematic (design.md §5: velocity servos at 0.02 m/s): a head driven into the
        mandrel must be *reported* by ``contacts()``, not pushed back by contact forces fighting
        the servos. Ray tests and closest-point queries ignore these pair filters.
        """
        c = self._cid
        links_new = range(-1, pybullet.getNumJoints(body, physicsClientId=c))
        for other in self._bodies:
            for lb in range(-1, pybullet.getNumJoints(other, physicsClientId=c)):
                for la in links_new:
                    pybullet.setCollisionFilterPair(body, other, la, lb, 0, physicsClientId=c)
        self._bodies.append(body)

    def add_obstacle_box(
        self, half_extents_m: ArrayLike, T_pb_box: ArrayLike, name: str = "obstacle"
    ) -> int:
        """Place a static box (half extents [m], pose (4, 4) in F_pb) in the cell; returns its id.

        For occlusion studies: it blocks lines of sight and shows in contact queries' ray tests.
        """
        c = self._cid
        he = np.asarray(half_extents_m, dtype=float).reshape(3)
        T = np.asarray(T_pb_box, dtype=float)
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=he.tolist(), physicsClientId=c
        )
        body = pybullet.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            basePosition=T[:3, 3].tolist(),
            baseOrientation=quat_xyzw_from_R(T[:3, :3]).tolist(),
            physicsClientId=c,
        )
        self._names[body] = name
        self._no_contact_response(body)
        self._obstacles.add(body)
        return body

    def remove_body(self, body: int) -> None:
        """Remove a body added by ``add_obstacle_box``."""
        pybullet.removeBody(body, physicsClientId=self._cid)
        self._names.pop(body, None)
        self._obstacles.discard(body)
        self._margins.clear()
        if body in self._bodies:
            self._bodies.remove(body)

    # ------------------------------------------------------------------ state
    def reset(self, q_arm: ArrayLike, p_p: ArrayLike, theta: float = 0.0) -> None:
        """Put the plant at rest: arm joints q_arm (6,) [rad], platform at pose p_p, stage at theta [rad].

        The crank angles come from the 6-RSS IK of p_p (raises a ``KinematicsError`` if p_p is out
        of the workspace).
        """
        c = self._cid
        qa = np.asarray(q_arm, dtype=float).reshape(6)
        qc = rss_ik(self.cell.leader, p_p)
        self._q = np.concatenate([qa, qc, [float(theta)]])
        self._v_joints = np.zeros(13)
        self._joints_told = True  # set in pybullet just below
        for i in range(6):
            pybullet.resetJointState(self.arm, i, float(qa[i]), 0.0, physicsClientId=c)
            pybullet.resetJointState(self.rss_base, i, float(qc[i]), 0.0, physicsClientId=c)
        pybullet.resetJointState(
            self.platform, self._stage_joint, float(theta), 0.0, physicsClientId=c
        )
        self._forget_joints()
        self._T_pb_pe = rss_fk(self.cell.leader, qc)
        self._qc = qc
        self._cmd_arm = np.zeros(6)
        self._cmd_crank = np.zeros(6)
        self._cmd_stage = 0.0
        self._v_drive = np.zeros(13)  # the drives' actual velocities (dynamic drives only)
        self._in_transit: deque[tuple[int, Vec]] = deque()  # (substep it arrives, command)
        self._v_target = np.zeros(13)  # the command the drives are following
        self._substep = 0  # physics steps since reset
        self.time_s = 0.0
        self.steps = 0
        no = np.zeros(6, bool)
        self.last_limits = LimitFlags(no, no, no, no, False, False, False)
        self._place_leader()

    def command(self, qd_arm: ArrayLike, qd_cranks: ArrayLike, thetad: float) -> None:
        """Joint velocity commands [rad/s] held over the next control interval (clamped there)."""
        a = np.asarray(qd_arm, dtype=float)
        k = np.asarray(qd_cranks, dtype=float)
        if a.shape != (6,) or k.shape != (6,):
            raise PlantError(
                f"plant.command: need (6,) arm and (6,) crank velocities, got {a.shape}, {k.shape}"
            )
        if not (np.isfinite(a).all() and np.isfinite(k).all() and math.isfinite(thetad)):
            raise PlantError(
                "plant.command: velocity commands must be finite (a controller emitted NaN/inf)"
            )
        self._cmd_arm = a.copy()
        self._cmd_crank = k.copy()
        self._cmd_stage = float(thetad)

    def step(
        self, after_substep: Callable[[int], None] | None = None, *, only_after: int | None = None
    ) -> LimitFlags:
        """Advance one control interval in ``substeps`` physics steps; returns the clamping flags.

        With ideal drives the commands are clamped once per interval: to the speed limits, and so
        that every joint ends the interval inside its position range (q + v dt in [lo, hi]); a
        joint driven into a limit thus stops at the limit, not past it. With dynamic drives
        (``PlantConfig.drives``) each command reaches the drives after the transport delay and
        each joint's velocity follows it, lagging and acceleration-capped, step by step.

        after_substep(j): called after physics step j (0-based) with the leader's loops closed, for
        a measurement taken between control samples; only after step ``only_after`` when given
        (the loops are then closed only there and at the end of the interval).
        """
        n_sub = self.config.substeps
        v_cmd = np.concatenate([self._cmd_arm, self._cmd_crank, [self._cmd_stage]])
        q = np.concatenate([self.arm_q(), self.crank_q(), [self.stage_theta()]])
        speed = np.zeros(13, bool)
        pos = np.zeros(13, bool)
        if self.config.drives.drives_ideal:
            dt = self.config.control_dt
            vs = np.minimum(np.maximum(v_cmd, -self._vmax), self._vmax)
            vp = np.minimum(np.maximum(vs, (self._lo - q) / dt), (self._hi - q) / dt)
            speed, pos = vs != v_cmd, np.abs(vp - vs) > 1e-15
            if not self._kinematic:
                self._set_velocities(vp)
            for j in range(n_sub):
                self._step_physics(vp, None)
                if after_substep is not None and j < n_sub - 1 and only_after in (None, j):
                    self._close_loops()
                    after_substep(j)
        else:
            h = self.config.physics_dt
            d = self.config.drives
            self._in_transit.append((self._substep + round(d.transport_ms * 1e-3 / h), v_cmd))
            compiled = _DRIVES.module
            if compiled is not None:
                gain, cap = self._drive_gain_cap(h)  # the drives' own array is stepped in place
            for j in range(n_sub):
                while self._in_transit and self._in_transit[0][0] <= self._substep:
                    self._v_target = self._in_transit.popleft()[1]
                if compiled is not None:
                    compiled.drive_step(
                        self._v_target, self._v_drive, gain, cap, self._vmax, self._lo,
                        self._hi, q, h, speed, pos,
                    )  # fmt: skip
                    vp = self._v_drive
                else:
                    v = self._drive_velocities(h)
                    vs = np.minimum(np.maximum(v, -self._vmax), self._vmax)
                    vp = np.minimum(np.maximum(vs, (self._lo - q) / h), (self._hi - q) / h)
                    speed |= np.abs(vs - v) > 1e-12
                    pos |= np.abs(vp - vs) > 1e-15
                    self._v_drive = vp
                    q = q + vp * h
                if not self._kinematic:
                    self._set_velocities(vp)
                self._step_physics(vp, q)
                self._substep += 1
                if after_substep is not None and j < n_sub - 1 and only_after in (None, j):
                    self._close_loops()
                    after_substep(j)
        blocked = self._close_loops()
        self.time_s += self.config.control_dt
        self.steps += 1
        self.last_limits = LimitFlags(
            speed[:6],
            pos[:6],
            speed[6:12],
            pos[6:12],
            bool(speed[12] or pos[12]),
            blocked,
            bool(speed.any() or pos.any()),
        )
        return self.last_limits

    def _step_physics(self, v: Vec, q_next: Vec | None) -> None:
        """One physics step at the joints' velocities v (13,) [rad/s] (with ``pybullet`` joint
        motion its motors have been given them): kinematically, the joints go to q_next (13,)
        [rad] where the drives have already moved them, else to q + v h. The joint readings of
        the last state are stale from here."""
        if self._kinematic:
            self._q = q_next.copy() if q_next is not None else self._q + v * self.config.physics_dt
            self._v_joints = v.copy()
            self._joints_told = False
        else:
            pybullet.stepSimulation(physicsClientId=self._cid)
        self._forget_joints()

    def _tell_joints(self) -> None:
        """Give pybullet the joints' positions (kinematic motion, before it is asked anything)."""
        c = self._cid
        q = self._q.tolist()
        reset = pybullet.resetJointStatesMultiDof
        reset(self.arm, self._arm_joints, [[x] for x in q[:6]], physicsClientId=c)
        reset(self.rss_base, self._crank_joints, [[x] for x in q[6:12]], physicsClientId=c)
        pybullet.resetJointState(self.platform, self._stage_joint, q[12], 0.0, physicsClientId=c)
        self._joints_told = True

    def _forget_joints(self) -> None:
        """The joints moved (a physics step or a reset): read them from pybullet again."""
        self._arm_read = self._cranks_read = self._stage_read = None

    def _drive_velocities(self, h: float) -> Vec:
        """One physics step of the drives: v follows the command through a first-order lag of
        time constant tau [s], its change capped at accel_max h (design.md §5)."""
        gain, cap = self._drive_gain_cap(h)
        # All 13 joints in one go: gain is 1 - exp(-h / tau) (1 where tau = 0, so the step is the
        # error itself) and cap accel_max h (inf where uncapped, which clips nothing): the same
        # numbers as a drive-by-drive loop, in three array operations.
        step = (self._v_target - self._v_drive) * gain
        return self._v_drive + np.minimum(np.maximum(step, -cap), cap)

    def _drive_gain_cap(self, h: float) -> tuple[Vec, Vec]:
        """Per joint (13,): the drives' lag gain over one step of h [s] and their velocity
        change cap [rad/s], made once per plant."""
        cached = self._drive_consts
        if cached is not None and cached[0] == h:
            return cached[1], cached[2]
        d = self.config.drives
        gain = np.empty(13)
        cap = np.empty(13)
        for sl, drive in ((slice(0, 6), d.arm), (slice(6, 12), d.cranks), (slice(12, 13), d.stage)):
            gain[sl] = (1.0 - math.exp(-h / drive.tau_s)) if drive.tau_s > 0 else 1.0
            cap[sl] = np.asarray(drive.accel_max) * h if drive.accel_max else np.inf
        self._drive_consts = (h, gain, cap)
        return gain, cap

    def _set_velocities(self, v: Vec) -> None:
        """The velocity servos' targets [rad/s] for the next physics step(s), all 13 joints."""
        c = self._cid
        vl = v.tolist()
        pybullet.setJointMotorControlArray(
            self.arm,
            self._arm_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=vl[:6],
            forces=self._force6,
            physicsClientId=c,
        )
        pybullet.setJointMotorControlArray(
            self.rss_base,
            self._crank_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=vl[6:12],
            forces=self._force6,
            physicsClientId=c,
        )
        pybullet.setJointMotorControl2(
            self.platform,
            self._stage_joint,
            pybullet.VELOCITY_CONTROL,
            targetVelocity=vl[12],
            force=self.config.motor_force,
            physicsClientId=c,
        )

    def _close_loops(self) -> bool:
        """Platform pose := 6-RSS FK of the crank angles; returns True if the cranks had to be held."""
        qc_new = self.crank_q()
        try:
            self._T_pb_pe = rss_fk(self.cell.leader, qc_new, self._T_pb_pe)
            self._qc = qc_new
            blocked = False
        except KinematicsError:
            # No assembly for these crank angles: the real mechanism would jam; hold the cranks.
            blocked = True
            if self._kinematic:
                self._q[6:12] = self._qc
                self._joints_told = False
            else:
                for i in range(6):
                    pybullet.resetJointState(
                        self.rss_base, i, float(self._qc[i]), 0.0, physicsClientId=self._cid
                    )
            self._cranks_read = None
        self._placed = False
        return blocked

    def _place_leader(self) -> None:
        """Put platform, rods and mandrel where the crank angles say (the kinematic loop closure).

        Done when something reads the bodies (a ray test, a contact query, a viewer's part poses),
        not at every loop closure: the leader's bodies take no part in the dynamics (no contact
        response, no gravity), so a closure nobody looks at need not move them.
        """
        self._placed = True
        c = self._cid
        T = self._T_pb_pe
        leader = self.cell.leader
        reset = pybullet.resetBasePositionAndOrientation
        rows = T.tolist()
        reset(self.platform, [r[3] for r in rows[:3]], quat_xyzw_from_rows(rows), physicsClientId=c)
        self._rod_pq = rod_frames(leader, self._qc, T)
        for rod, frame in zip(self.rods, self._rod_pq.tolist(), strict=True):
            reset(rod, frame[:3], frame[3:], physicsClientId=c)
        self._T_pb_ref_placed = T_ref = T @ T_pe_ref(self.stage_theta())
        if self.mandrel is not None:
            rows = T_ref.tolist()
            reset(
                self.mandrel, [r[3] for r in rows[:3]], quat_xyzw_from_rows(rows), physicsClientId=c
            )

    def _ensure_placed(self) -> None:
        """The joints where they are and the leader's bodies where the last loop closure put them
        (before pybullet reads them)."""
        if not self._joints_told:
            self._tell_joints()
        if not self._placed:
            self._place_leader()

    def _place_mandrel(self) -> None:
        if self.mandrel is None:
            return
        T = self.T_pb_ref()
        pybullet.resetBasePositionAndOrientation(
            self.mandrel,
            T[:3, 3].tolist(),
            quat_xyzw_from_R(T[:3, :3]).tolist(),
            physicsClientId=self._cid,
        )

    # ------------------------------------------------------------------ encoders
    def arm_q(self) -> Vec:
        """Arm joint encoders (6,) [rad]."""
        if self._arm_read is None:
            if self._kinematic:
                self._arm_read = self._q[:6].copy()
            else:
                s = pybullet.getJointStates(self.arm, self._arm_joints, physicsClientId=self._cid)
                self._arm_read = np.array([x[0] for x in s])
        return self._arm_read.copy()

    def arm_qd(self) -> Vec:
        """Arm joint velocities (6,) [rad/s]."""
        if self._kinematic:
            return self._v_joints[:6].copy()
        s = pybullet.getJointStates(self.arm, self._arm_joints, physicsClientId=self._cid)
        return np.array([x[1] for x in s])

    def crank_q(self) -> Vec:
        """Crank encoders (6,) [rad]."""
        if self._cranks_read is None:
            if self._kinematic:
                self._cranks_read = self._q[6:12].copy()
            else:
                s = pybullet.getJointStates(
                    self.rss_base, self._crank_joints, physicsClientId=self._cid
                )
                self._cranks_read = np.array([x[0] for x in s])
        return self._cranks_read.copy()

    def stage_theta(self) -> float:
        """True stage angle [rad] (unwrapped); the sensor layer adds encoder resolution and noise."""
        if self._stage_read is None:
            if self._kinematic:
                self._stage_read = float(self._q[12])
            else:
                self._stage_read = float(
                    pybullet.getJointState(
                        self.platform, self._stage_joint, physicsClientId=self._cid
                    )[0]
                )
        return self._stage_read

    # ------------------------------------------------------------------ truth
    def _link_T(self, body: int, link: int) -> Vec:
        self._ensure_placed()
        s = pybullet.getLinkState(
            body, link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return se3(R_from_quat_xyzw(s[5]), s[4])

    def T_pb_pe(self) -> Vec:
        """True platform pose (4, 4) in F_pb."""
        return self._T_pb_pe.copy()

    def T_pb_ref(self) -> Vec:
        """True F_ref pose (4, 4) in F_pb: Eq. 17, T_pb_ref = T_pb_pe Rz(theta)^T.

        Composed here in double precision; pybullet's own stage link pose (``stage_link_T``) agrees
        to ~1e-7, the precision of its link states, see tests/test_plant.py.
        """
        return self._T_pb_pe @ T_pe_ref(self.stage_theta())

    def stage_link_T(self) -> Vec:
        """pybullet's own pose (4, 4) of the stage link (a cross-check of ``T_pb_ref``)."""
        self._ensure_placed()
        return self._link_T(self.platform, self._stage_joint)

    def T_pb_se(self) -> Vec:
        """True head tip pose (4, 4) in F_pb: the true cell's FK at pybullet's joint angles.

        pybullet's joint positions are doubles, but its link poses come back rounded to about
        1e-7 (single precision); composing the true kinematics here keeps the truth exact.
        ``tip_link_T`` is pybullet's own answer, and the tests hold the two together.
        """
        if self._arm_read is None:
            self.arm_q()
        q = self._arm_read
        assert q is not None  # read just now
        cached = self._tip_cache
        # The same reading (one per physics state, ``_forget_joints``): the same tip.
        if cached is not None and cached[0] is q:
            return cached[1].copy()
        T = self.cell.T_pb_sb @ arm_fk(self.cell.arm, self.cell.head, q)
        self._tip_cache = (q, T)
        return T.copy()

    def tip_link_T(self) -> Vec:
        """pybullet's own pose (4, 4) of the tip link (a cross-check of ``T_pb_se``)."""
        return self._link_T(self.arm, self._arm_tip_link)

    def truth(self) -> TruthFrames:
        """Ground-truth poses of every design.md §2 frame."""
        return TruthFrames(
            self.cell.sensor.T_pb_ps.copy(),
            self.cell.T_pb_sb.copy(),
            self.T_pb_pe(),
            self.T_pb_ref(),
            self.T_pb_se(),
        )

    def part_poses(self) -> PartPoses:
        """World poses of every visible part (true), for a viewer."""
        c = self._cid
        self._ensure_placed()

        def stack(states: list[tuple[object, ...]]) -> Vec:
            return np.array([se3(R_from_quat_xyzw(st[5]), st[4]) for st in states])  # type: ignore[arg-type]

        links = pybullet.getLinkStates(
            self.arm, list(range(7)), computeForwardKinematics=True, physicsClientId=c
        )
        cranks = pybullet.getLinkStates(
            self.rss_base, self._crank_joints, computeForwardKinematics=True, physicsClientId=c
        )
        rods = []
        for rod in self.rods:
            p, q = pybullet.getBasePositionAndOrientation(rod, physicsClientId=c)
            rods.append(se3(R_from_quat_xyzw(q), p))
        return PartPoses(
            self.cell.T_pb_sb.copy(),
            stack(links),
            stack(cranks),
            np.array(rods),
            self.T_pb_pe(),
            self.T_pb_ref(),
        )

    # ------------------------------------------------------------------ queries
    def ray_test(self, from_pb: ArrayLike, to_pb: ArrayLike) -> RayHits:
        """Batched segment queries from_pb (N, 3) -> to_pb (N, 3) [m] against every body."""
        a = np.asarray(from_pb, dtype=float).reshape(-1, 3)
        b = np.asarray(to_pb, dtype=float).reshape(-1, 3)
        if a.shape != b.shape:
            raise PlantError(f"ray_test: from {a.shape} and to {b.shape} differ")
        self._ensure_placed()
        n = len(a)
        res: list[tuple[Any, ...]] = []
        chunk = 16000  # below pybullet's batch limit
        for k in range(0, n, chunk):
            # pybullet (built with numpy) reads float64 arrays as they are: the same rays as
            # nested lists give, without making hundreds of Python floats a sample (tested).
            res += pybullet.rayTestBatch(
                np.ascontiguousarray(a[k : k + chunk]),
                np.ascontiguousarray(b[k : k + chunk]),
                physicsClientId=self._cid,
            )
        return RayHits(res, self._names)

    def lines_blocked(self, from_pb: ArrayLike, to_pb: ArrayLike) -> NDArray[np.bool_]:
        """(N,) whether something lies on each segment from_pb (N, 3) -> to_pb (N, 3) [m] in F_pb.

        ``ray_test(from_pb, to_pb).hit``, with the segments the pieces' geometry decides (clear
        of every piece, or through a link) left out of pybullet's query (twin/plant/sight.py);
        with an obstacle in the cell, or without the compiled module, pybullet decides all.
        """
        sight = self._sight
        if sight is None or self._obstacles or not Sight.compiled():
            return self.ray_test(from_pb, to_pb).hit
        a = np.ascontiguousarray(from_pb, dtype=float).reshape(-1, 3)
        b = np.ascontiguousarray(to_pb, dtype=float).reshape(-1, 3)
        if a.shape != b.shape:
            raise PlantError(f"lines_blocked: from {a.shape} and to {b.shape} differ")
        self._ensure_placed()
        fr = sight.frames
        link_frames_into(
            self.cell.arm, self.arm_q(), self._T_pb_sb_rows, fr[_F_ARM + 1 : _F_ARM + 7]
        )
        sight.turned(self._crank_origins, self.crank_q(), 0, fr[_F_CRANKS : _F_CRANKS + 6])
        fr[_F_PLATFORM] = self._T_pb_pe[:3].ravel()
        fr[_F_STAGE] = self._T_pb_ref_placed[:3].ravel()
        sight.posed(self._rod_pq, fr[_F_RODS : _F_RODS + 6])
        u = sight.classify(a, b)
        blocked = sight.blocked[: len(a)].copy()
        if u:
            blocked[sight.undecided[:u]] = self.ray_test(sight.ua[:u], sight.ub[:u]).hit
        return blocked

    def contacts(self, distance_m: float = 0.0) -> list[Contact]:
        """Closest-point pairs closer than distance_m [m] between the arm and everything else.

        Pairs: every arm link (head included) against the mandrel, the platform/stage, the rods and
        the leader base. Negative distance = penetration; the head's roller touching the mandrel
        shows as a distance near 0.
        """
        out = []
        for other, points in self._closest_points(distance_m):
            for pt in points:
                la, ma, d = self._true_distance(other, pt)
                if d > distance_m:
                    continue
                # pybullet's point lies on the arm link's margin; the link's own surface is ma
                # further along the normal (which points from the other body to the arm).
                on_arm = np.asarray(pt[5], dtype=float) + ma * np.asarray(pt[7], dtype=float)
                out.append(Contact(self._follower_link(la), self._names[other], d, on_arm))
        return out

    def closest_distances(self, distance_m: float = 0.0) -> dict[tuple[str, str], float]:
        """The least signed distance [m] of each (arm link, other body) pair closer than
        distance_m, the pairs of ``contacts`` (negative = penetration).

        What the feasibility sweep needs, without a ``Contact`` per point: a link digging into a
        mandrel gives some thousand points per query.
        """
        out: dict[tuple[str, str], float] = {}
        for other, points in self._closest_points(distance_m):
            least: dict[int, float] = {}
            for pt in points:
                la, _, d = self._true_distance(other, pt)
                if d <= distance_m and d < least.get(la, math.inf):
                    least[la] = d
            for la, d in least.items():
                out[(self._follower_link(la), self._names[other])] = d
        return out

    def _true_distance(self, other: int, pt: tuple[Any, ...]) -> tuple[int, float, float]:
        """(arm link, its margin [m], the distance [m]) of one of pybullet's closest points
        between the arm and another body, the shapes' margins given back: pybullet measures
        between the margins around the two shapes (design.md §5)."""
        la = int(pt[3])
        ma = self._margin(self.arm, la)
        return la, ma, float(pt[8]) + ma + self._margin(other, int(pt[4]))

    def _margin(self, body: int, link: int) -> float:
        """The collision margin pybullet keeps around a body's link [m]: 1 um on the fixed bases,
        1 mm on the links, the rods and the mandrel, none on an obstacle box (a box's margin lies
        inside it)."""
        if body in self._obstacles:
            return 0.0
        key = (body, link)
        m = self._margins.get(key)
        if m is None:
            m = float(pybullet.getDynamicsInfo(body, link, physicsClientId=self._cid)[-1])
            self._margins[key] = m
        return m

    def _closest_points(self, distance_m: float) -> list[tuple[int, tuple[Any, ...]]]:
        """pybullet's closest points between the arm and each other body, per body."""
        self._ensure_placed()
        others = [self.platform, self.rss_base, *self.rods]
        if self.mandrel is not None:
            others.append(self.mandrel)
        return [
            (o, pybullet.getClosestPoints(self.arm, o, distance_m, physicsClientId=self._cid))
            for o in others
        ]

    @staticmethod
    def _follower_link(link: int) -> str:
        """The arm's link name of a pybullet link index (-1 = the base)."""
        return f"follower/{_ARM_LINKS[link + 1] if link + 1 < len(_ARM_LINKS) else link}"

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(pybullet.error):
                pybullet.disconnect(physicsClientId=self._cid)

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        with contextlib.suppress(Exception):
            self.close()
