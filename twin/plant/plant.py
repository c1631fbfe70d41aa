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

The plant is put together from one module per idea, each a base of ``Plant``: the joints' motion
and encoders (twin/plant/joint_motion.py, with the drives' model in twin/plant/drives.py), the
truth (twin/plant/truth.py), the contacts (twin/plant/contacts.py) and the rays and lines of sight
(twin/plant/rays.py). This module loads the bodies, mounts the mandrel and adds obstacles.
"""

from __future__ import annotations

import contextlib
import functools
import tempfile
import weakref
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from twin.model.cell import Cell, nominal_cell
from twin.model.errors import PlantError
from twin.model.frames import quat_xyzw_from_R
from twin.model.triangles import Triangles
from twin.plant.bullet import pybullet
from twin.plant.contacts import COLLISION_MARGIN_M, Contact, Contacts
from twin.plant.description import (
    Hull,
    PartInfo,
    committed_hulls,
    committed_parts,
    mesh_files,
    mesh_obj_text,
    part_infos,
    urdfs,
)
from twin.plant.joint_motion import LimitFlags, PlantConfig
from twin.plant.rays import RayHits, Rays
from twin.plant.truth import PartPoses, Truth, TruthFrames

__all__ = [
    "PlantConfig",
    "TruthFrames",
    "RayHits",
    "Contact",
    "LimitFlags",
    "PartPoses",
    "Plant",
]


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


class Plant(Truth, Contacts, Rays):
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
        self._init_joints()
        self.mandrel = None
        self.mandrel_name = ""
        self._tip_cache = None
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
        self._obstacles: set[int] = set()  # bodies the pieces do not know: pybullet decides
        self._margins: dict[tuple[int, int], float] = {}  # (body, link) -> collision margin [m]
        self._init_sight()
        if mandrel_mesh is not None:
            self.set_mandrel(mandrel_mesh)  # which builds the pieces with the mandrel's
        else:
            self._build_sight()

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
        self._sight_mandrel(mesh)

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
