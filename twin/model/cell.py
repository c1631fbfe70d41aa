"""The AFPS cell in one place: every number that geometry, kinematics, assets and sensing read.

World frame = F_pb (parallel robot base: origin at the centre of the crank pivot circle, z up).
All lengths [m], angles [rad] unless a field name says otherwise (``*_deg``). The nominal cell is
``nominal_cell()``; the true cell that pybullet simulates is derived from it by
``twin.model.injection.true_cell`` (design.md §4).

Layout (design.md §3): the serial base 1.25 m along +x, turned to face the parallel robot; F_ref at the
platform centre 0.30 m above the pivots; the sensor bar 2.6 m to the -y side and 1.5 m up, looking
at the middle of the cell. The floor is ``floor_z_m`` below F_pb (both robots stand on pedestals).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from twin.model.errors import CellConfigError
from twin.model.frames import T_from_pose, rot_y, rot_zyx, se3, se3_inv
from twin.model.frames import zyx_from_rot as _zyx

__all__ = [
    "ArmJoint",
    "SerialArm",
    "Reflector",
    "Head",
    "ParallelRobot",
    "RotaryStage",
    "Chuck",
    "Camera",
    "SensorBar",
    "Cell",
    "nominal_cell",
    "m20ia_arm",
]

Vec = NDArray[np.float64]
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class ArmJoint:
    """One revolute joint of the serial arm, URDF style: origin in the parent link, then rotation."""

    name: str
    """Joint name, ``J1`` .. ``J6``."""
    origin_xyz: Triple
    """Joint origin in the parent link frame [m]."""
    origin_rpy: Triple
    """Joint origin rotation (roll, pitch, yaw) [rad], R = Rz(yaw) Ry(pitch) Rx(roll)."""
    axis: Triple
    """Unit rotation axis in the joint frame."""
    lower: float
    """Lower position limit [rad]."""
    upper: float
    """Upper position limit [rad]."""
    vmax: float
    """Speed limit [rad/s]."""

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise CellConfigError(
                f"arm joint {self.name}: lower limit {self.lower} rad must be below upper "
                f"{self.upper} rad"
            )
        if not self.vmax > 0:
            raise CellConfigError(f"arm joint {self.name}: vmax must be > 0 rad/s, got {self.vmax}")
        if abs(np.linalg.norm(self.axis) - 1.0) > 1e-9:
            raise CellConfigError(f"arm joint {self.name}: axis {self.axis} is not a unit vector")

    @cached_property
    def T_parent_joint(self) -> Vec:
        """Origin transform (4, 4) of the joint frame in the parent link at q = 0."""
        r, p, y = self.origin_rpy
        return se3(rot_zyx(y, p, r), self.origin_xyz)

    @cached_property
    def origin_rows(self) -> list[list[float]]:
        """``T_parent_joint``'s top three rows as Python floats (the FK's scalar chain)."""
        return self.T_parent_joint[:3].tolist()

    @cached_property
    def basis_axis(self) -> tuple[int, float]:
        """(k, sign) when the axis is +-e_k, else (-1, 1.0)."""
        nonzero = [i for i, a in enumerate(self.axis) if a != 0.0]
        return (nonzero[0], float(self.axis[nonzero[0]])) if len(nonzero) == 1 else (-1, 1.0)


@dataclass(frozen=True)
class SerialArm:
    """The follower: a Fanuc M-20iA (6 revolute joints, design.md §3)."""

    joints: tuple[ArmJoint, ...]
    """J1 .. J6 from base to flange."""
    home_q: tuple[float, ...]
    """A comfortable start configuration [rad] (head in front of the mandrel)."""

    def __post_init__(self) -> None:
        if len(self.joints) != 6 or len(self.home_q) != 6:
            raise CellConfigError("serial arm: needs exactly 6 joints and a 6-element home_q")
        for j, q in zip(self.joints, self.home_q, strict=True):
            if not j.lower <= q <= j.upper:
                raise CellConfigError(f"serial arm: home_q of {j.name} = {q} rad is out of range")

    @cached_property
    def lower(self) -> Vec:
        """Lower joint limits (6,) [rad]."""
        return np.array([j.lower for j in self.joints])

    @cached_property
    def upper(self) -> Vec:
        """Upper joint limits (6,) [rad]."""
        return np.array([j.upper for j in self.joints])

    @cached_property
    def vmax(self) -> Vec:
        """Joint speed limits (6,) [rad/s]."""
        return np.array([j.vmax for j in self.joints])


@dataclass(frozen=True)
class Reflector:
    """A retro-reflective target on an object: position and facing direction in the object frame."""

    position: Triple
    """Centre [m] in the object frame (F_se for the head, F_pe for the platform)."""
    normal: Triple
    """Unit facing direction in the object frame."""


@dataclass(frozen=True)
class Head:
    """The fiber placement head on the arm's flange (link 6 frame)."""

    tip_pose_l6: tuple[float, float, float, float, float, float]
    """Pose of F_se (roller contact point) in the link-6 frame [m, rad] as [x, y, z, g, b, a]."""
    body_size: Triple
    """Head body box (length along the tool, width, height) [m]."""
    roller_radius: float
    """Compaction roller radius [m]; its contact point is F_se's origin."""
    roller_width: float
    """Compaction roller width along y_se [m]."""
    reflectors: tuple[Reflector, ...]
    """Targets on the head, positions in F_se."""
    plate_x: float = 0.02
    """Position of the back reflector plate along the tool (link 6 x) [m]."""
    plate_half_size: float = 0.115
    """Half side of the square back plate [m]."""

    @cached_property
    def T_l6_se(self) -> Vec:
        """(4, 4) pose of the head tip frame in link 6."""
        return T_from_pose(self.tip_pose_l6)

    @cached_property
    def tip_rows(self) -> list[list[float]]:
        """``T_l6_se``'s top three rows as Python floats (the FK's scalar chain)."""
        return self.T_l6_se[:3].tolist()


@dataclass(frozen=True)
class ParallelRobot:
    """The leader: a 6-RSS parallel robot (dimensions ours, design.md §3; see rss_kinematics).

    A first guess (pivots at 120k +- 15 deg, platform joints at 120k +- 45 deg, rod 0.35 m)
    reaches the required box but is almost singular in yaw: d q / d gamma is about 4 deg/rad and
    the scaled IK Jacobian has condition number ~100, so a 2 deg crank error turns the platform
    by 20 deg. A search over the layout gave this set (pairs swapped to the classic hexapod
    arrangement, rod 0.40 m): condition number 1.5, and the box z +-40 mm, beta +-0.26 rad,
    gamma +-0.1 rad needs cranks within +-40 deg.
    """

    base_radius: float = 0.30
    """Radius of the crank pivot circle [m]."""
    platform_radius: float = 0.15
    """Radius of the platform's spherical joint circle [m]."""
    base_half_angle_deg: float = 45.0
    """Pivots at 120k +- this angle [deg] (pairs 30 deg apart, centred between platform pairs)."""
    platform_half_angle_deg: float = 15.0
    """Platform joints at 120k +- this angle [deg]."""
    crank_m: float = 0.15
    """Crank length [m]."""
    rod_m: float = 0.40
    """Rod length between the spherical joints [m]."""
    home_height_m: float = 0.30
    """Height of F_pe above F_pb at home [m]."""
    branch: int = -1
    """IK branch (+1 or -1): which of the two crank solutions of each leg is used."""
    crank_limits_rad: tuple[float, float] = (-1.4, 1.4)
    """Crank angle range [rad] (0 = crank horizontal along its tangent)."""
    crank_vmax: float = 3.0
    """Crank speed limit [rad/s]."""
    singular_margin: float = 1e-3
    """IK refuses legs whose |cos| is within this of 1 (rod aligned with the crank) [-]."""
    platform_plate_radius: float = 0.18
    """Radius of the platform plate (visual and collision) [m]."""
    platform_thickness: float = 0.02
    """Thickness of the plate, below F_pe [m]."""
    reflectors: tuple[Reflector, ...] = ()
    """Targets on the platform, positions in F_pe."""

    def __post_init__(self) -> None:
        for name in ("base_radius", "platform_radius", "crank_m", "rod_m", "home_height_m"):
            if not getattr(self, name) > 0:
                raise CellConfigError(f"6-RSS: {name} must be > 0 m, got {getattr(self, name)}")
        if self.branch not in (-1, 1):
            raise CellConfigError(f"6-RSS: branch must be +1 or -1, got {self.branch}")

    @cached_property
    def base_points_pb(self) -> Vec:
        """Crank pivots B_i in F_pb (6, 3) [m], legs ordered 120k - a, 120k + a."""
        a = math.radians(self.base_half_angle_deg)
        ang = [2 * math.pi * k / 3 + s * a for k in range(3) for s in (-1, 1)]
        return np.array(
            [[self.base_radius * math.cos(t), self.base_radius * math.sin(t), 0.0] for t in ang]
        )

    @cached_property
    def leg_signs(self) -> Vec:
        """s_i = -1, +1, ...: the two cranks of each base pair point away from each other."""
        return np.array([-1.0, 1.0] * 3)

    @cached_property
    def crank_dirs_pb(self) -> Vec:
        """u_i (6, 3): the crank direction at q = 0 (signed tangent of the base circle)."""
        a = math.radians(self.base_half_angle_deg)
        ang = [2 * math.pi * k / 3 + s * a for k in range(3) for s in (-1, 1)]
        t = np.array([[-math.sin(x), math.cos(x), 0.0] for x in ang])
        return t * self.leg_signs[:, None]

    @cached_property
    def platform_points_pe(self) -> Vec:
        """Platform joints d_i in F_pe (6, 3) [m], leg i's upper end."""
        a = math.radians(self.platform_half_angle_deg)
        ang = [2 * math.pi * k / 3 + s * a for k in range(3) for s in (-1, 1)]
        r = self.platform_radius
        return np.array([[r * math.cos(t), r * math.sin(t), 0.0] for t in ang])

    @cached_property
    def home_pose(self) -> Vec:
        """p_p at home (6,) [m, rad]."""
        return np.array([0.0, 0.0, self.home_height_m, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class RotaryStage:
    """The rotary stage on the platform: F_ref = F_pe turned by theta about -z.

    Eq. 17 (as the paper writes it): T_pe_ref = [[Rz(theta)^T, 0], [0, 1]]. With that sign,
    Eq. 19's theta_d = atan2(y_r, x_r) brings a point at azimuth theta_d in F_ref to azimuth 0 in
    F_pe, i.e. to the +x side of the leader, where the follower stands.
    """

    radius: float = 0.12
    """Stage body radius [m]."""
    height: float = 0.06
    """Stage body height above F_pe [m]."""
    vmax: float = 1.5
    """Speed limit [rad/s]."""
    limits_rad: tuple[float, float] = (-8.0 * math.pi, 8.0 * math.pi)
    """Position range [rad]: several turns, the stage is unwrapped (cables allow 4 turns)."""


@dataclass(frozen=True)
class Chuck:
    """The three-jaw chuck on the stage, holding the mandrel (z along F_ref's z)."""

    radius: float = 0.06
    """Chuck body radius [m]."""
    height: float = 0.05
    """Chuck height above the stage top [m]."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera of the photogrammetry bar (z forward, x right, y down)."""

    name: str
    """``left`` or ``right``."""
    pose_ps: tuple[float, float, float, float, float, float]
    """Camera pose in F_ps [m, rad]."""
    fx: float = 2200.0
    """Focal length in x [px]."""
    fy: float = 2200.0
    """Focal length in y [px]."""
    cx: float = 1024.0
    """Principal point x [px]."""
    cy: float = 1024.0
    """Principal point y [px]."""
    width: int = 2048
    """Image width [px]."""
    height: int = 2048
    """Image height [px]."""

    @cached_property
    def T_ps_cam(self) -> Vec:
        """(4, 4) camera pose in F_ps."""
        return T_from_pose(self.pose_ps)

    @cached_property
    def K(self) -> Vec:
        """Intrinsic matrix C_j (3, 3) [px] of Eq. 3."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SensorBar:
    """The C-Track-like bar: two cameras on a baseline, F_ps between them (design.md §2, §3)."""

    eye_pb: Triple = (0.625, -2.6, 1.5)
    """Origin of F_ps in F_pb [m]."""
    target_pb: Triple = (0.625, 0.0, 0.45)
    """Point F_ps's z axis looks at [m] (the middle of the cell)."""
    baseline_m: float = 0.8
    """Distance between the two camera centres [m]."""
    fx: float = 2200.0
    """Focal length of both cameras [px]."""
    width: int = 2048
    """Image width and height [px]."""

    def __post_init__(self) -> None:
        if not self.baseline_m > 0:
            raise CellConfigError(f"sensor bar: baseline_m must be > 0, got {self.baseline_m}")
        if np.allclose(self.eye_pb, self.target_pb):
            raise CellConfigError("sensor bar: eye_pb and target_pb coincide")

    @cached_property
    def T_pb_ps(self) -> Vec:
        """(4, 4) pose of F_ps in F_pb: z towards the target, x along the baseline (horizontal)."""
        eye = np.asarray(self.eye_pb, float)
        z = np.asarray(self.target_pb, float) - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        if np.linalg.norm(x) < 1e-9:
            raise CellConfigError("sensor bar: looking straight up or down; tilt target_pb")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return se3(np.column_stack([x, y, z]), eye)

    @cached_property
    def T_ps_pb(self) -> Vec:
        """(4, 4) pose of F_pb in F_ps: fixed and known (design.md §2)."""
        return se3_inv(self.T_pb_ps)

    @cached_property
    def cameras(self) -> tuple[Camera, Camera]:
        """Left and right cameras, toed in so their axes cross at the target."""
        d = float(np.linalg.norm(np.subtract(self.target_pb, self.eye_pb)))
        toe = math.atan2(0.5 * self.baseline_m, d)
        c = 0.5 * self.width
        cams = []
        for name, sx in (("left", -1.0), ("right", 1.0)):
            R = rot_y(-sx * toe)
            g, b, a = _zyx(R)
            cams.append(
                Camera(
                    name,
                    (sx * 0.5 * self.baseline_m, 0.0, 0.0, g, b, a),
                    self.fx,
                    self.fx,
                    c,
                    c,
                    self.width,
                    self.width,
                )
            )
        return cams[0], cams[1]


@dataclass(frozen=True)
class Cell:
    """The whole cell: robots, head, stage, chuck, sensor and the serial base calibration."""

    arm: SerialArm
    """The follower arm (nominal or true)."""
    head: Head
    """The fiber placement head."""
    leader: ParallelRobot
    """The 6-RSS leader."""
    stage: RotaryStage = field(default_factory=RotaryStage)
    """Rotary stage on the platform."""
    chuck: Chuck = field(default_factory=Chuck)
    """Chuck on the stage."""
    sensor: SensorBar = field(default_factory=SensorBar)
    """Photogrammetry bar."""
    pose_pb_sb: tuple[float, float, float, float, float, float] = (
        1.25,
        0.0,
        0.0,
        math.pi,
        0.0,
        0.0,
    )
    """Serial base pose in F_pb [m, rad]: nominal = from calibration; true = with its error."""
    floor_z_m: float = -0.15
    """Floor height in F_pb [m] (the robots stand on pedestals)."""

    @cached_property
    def T_pb_sb(self) -> Vec:
        """(4, 4) serial base pose in F_pb."""
        return T_from_pose(self.pose_pb_sb)

    @property
    def T_ps_pb(self) -> Vec:
        """(4, 4) F_pb in F_ps (fixed and known)."""
        return self.sensor.T_ps_pb

    @cached_property
    def mandrel_seat_z_m(self) -> float:
        """Height of the chuck's top face above F_ref [m]: where mandrels sit."""
        return self.stage.height + self.chuck.height


def m20ia_arm() -> SerialArm:
    """Fanuc M-20iA kinematics from the public ROS-Industrial description (design.md §3)."""
    d = math.radians
    spec = [
        ("J1", (0.0, 0.0, 0.525), (0.0, 0.0, 1.0), -170, 170, 195),
        ("J2", (0.150, 0.0, 0.0), (0.0, 1.0, 0.0), -100, 160, 175),
        ("J3", (0.0, 0.0, 0.790), (0.0, -1.0, 0.0), -185, 273, 180),
        ("J4", (0.0, 0.0, 0.250), (-1.0, 0.0, 0.0), -200, 200, 360),
        ("J5", (0.835, 0.0, 0.0), (0.0, -1.0, 0.0), -140, 140, 360),
        ("J6", (0.100, 0.0, 0.0), (-1.0, 0.0, 0.0), -270, 270, 550),
    ]
    joints = tuple(
        ArmJoint(n, xyz, (0.0, 0.0, 0.0), ax, d(lo), d(hi), d(v)) for n, xyz, ax, lo, hi, v in spec
    )
    return SerialArm(
        joints=joints, home_q=tuple(math.radians(v) for v in (0.0, 13.61, -60.89, 0.0, 74.5, -90.0))
    )


def _head() -> Head:
    """Head 0.25 m from the flange; tip frame z along the tool (link 6 +x), x along link 6 +z.

    Reflectors (positions in F_se): six on each of the body's faces normal to +-x_se, four on each
    face normal to +-y_se, half of them on 12 mm posts so no face's set is coplanar; two on each
    long edge facing diagonally; and twelve on the square back plate near the flange, facing back
    and 35 deg outwards on a 0.105 m circle (outside the wrist's silhouette), for when the head
    points away from the sensor.
    """
    length, width, height = 0.20, 0.09, 0.11  # along the tool, along y_l6, along z_l6 [m]
    hx, hy = 0.5 * height, 0.5 * width  # half extents along x_se (= z_l6) and y_se (= -y_l6)
    tip = 0.25
    plate_x = 0.02  # back plate position along link 6 x [m]; z_se = plate_x - tip
    post = 0.012
    refl: list[Reflector] = []
    for s in (1.0, -1.0):
        for k, (y, z) in enumerate(
            [
                (-0.03, -0.07),
                (0.03, -0.095),
                (-0.03, -0.14),
                (0.03, -0.165),
                (-0.02, -0.19),
                (0.025, -0.2),
            ]
        ):
            refl.append(Reflector((s * (hx + (post if k % 2 else 0.0)), y, z), (s, 0.0, 0.0)))
    for s in (1.0, -1.0):
        for k, (x, z) in enumerate(
            [(-0.035, -0.08), (0.035, -0.11), (-0.03, -0.16), (0.035, -0.195)]
        ):
            refl.append(Reflector((x, s * (hy + (post if k % 2 else 0.0)), z), (0.0, s, 0.0)))
    for sx in (1.0, -1.0):  # on the four long edges, facing diagonally out
        for sy in (1.0, -1.0):
            for k, z in enumerate((-0.105, -0.175)):
                d = 0.004 + (0.008 if k % 2 else 0.0)
                refl.append(
                    Reflector((sx * (hx + d), sy * (hy + d), z), (sx * 0.7071, sy * 0.7071, 0.0))
                )
    tilt = math.radians(35.0)
    for k in range(12):  # on the back plate, round the wrist, facing back and out
        a = math.radians(30.0 * k + 15.0)
        c, s_ = math.cos(a), math.sin(a)
        z = (
            plate_x - tip - 0.004 - (0.008 if k % 2 else 0.0)
        )  # just in front of the plate, on posts
        refl.append(
            Reflector(
                (0.105 * c, 0.105 * s_, z),
                (math.sin(tilt) * c, math.sin(tilt) * s_, -math.cos(tilt)),
            )
        )
    # Rotation mapping z_se -> +x_l6 and x_se -> +z_l6: columns [x_se, y_se, z_se] in link 6.
    R_l6_se = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    g, b, a_ = _zyx(R_l6_se)
    return Head(
        tip_pose_l6=(tip, 0.0, 0.0, g, b, a_),
        body_size=(length, width, height),
        roller_radius=0.02,
        roller_width=0.05,
        reflectors=tuple(refl),
        plate_x=plate_x,
        plate_half_size=0.115,
    )


def _platform_reflectors(plate_radius: float) -> tuple[Reflector, ...]:
    """Eighteen targets in F_pe: twelve on the plate's rim every 30 deg (facing out, 20 deg up) and
    six on 8 mm posts on the top face near the rim every 60 deg (facing 40 deg out from vertical)."""
    out = []
    rim_tilt, top_tilt = math.radians(20.0), math.radians(40.0)
    for k in range(12):
        t = math.radians(30.0 * k)
        c, s = math.cos(t), math.sin(t)
        r = plate_radius + 0.002
        out.append(
            Reflector(
                (r * c, r * s, -0.01),
                (c * math.cos(rim_tilt), s * math.cos(rim_tilt), math.sin(rim_tilt)),
            )
        )
    for k in range(6):
        t = math.radians(60.0 * k + 15.0)
        c, s = math.cos(t), math.sin(t)
        r = plate_radius - 0.015
        out.append(
            Reflector(
                (r * c, r * s, 0.008),
                (c * math.sin(top_tilt), s * math.sin(top_tilt), math.cos(top_tilt)),
            )
        )
    return tuple(out)


def nominal_cell() -> Cell:
    """The nominal cell: what controllers and planners believe (design.md §3, §4)."""
    leader = ParallelRobot()
    leader = ParallelRobot(reflectors=_platform_reflectors(leader.platform_plate_radius))
    return Cell(arm=m20ia_arm(), head=_head(), leader=leader)
