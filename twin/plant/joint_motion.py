"""Joint motion: how the plant's 13 joints move over a control interval (design.md §5).

The plant takes joint velocity commands for the six arm joints, the six cranks and the stage,
holds them over one control interval and clamps them to the speed and position limits: once per
interval with ideal drives; with a cell's timing, each command reaches the drives after the
transport delay and the drives' model (twin/plant/drives.py) steps their velocities. Physics
steps in ``substeps`` equal steps that divide the interval. A step moves each joint by its
velocity (``PlantConfig.joint_motion``: kinematically by default, pybullet being told the joints
before it is asked about the bodies; or by pybullet's velocity motors and solver). At the end of
every interval the leader's loops are closed (the platform at the 6-RSS forward kinematics of the
cranks; twin/plant/plant.py says why), and its bodies are placed there when something reads them.
The encoders read the joints of the last physics state.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kinematics.rss import rod_frames, rss_fk, rss_ik
from twin.model.cell import Cell
from twin.model.cell_frames import T_pe_ref
from twin.model.control_interval import (
    CONTROL_DT,
    DEFAULT_JOINT_MOTION,
    JOINT_MOTIONS,
    PHYSICS_SUBSTEPS,
)
from twin.model.errors import CellConfigError, KinematicsError, PlantError
from twin.model.frames import quat_xyzw_from_rows
from twin.model.timing import TimingProfile
from twin.plant.bullet import pybullet
from twin.plant.drives import drive_gain_cap, drive_stepper

__all__ = ["PlantConfig", "LimitFlags", "JointMotion"]

Vec = NDArray[np.float64]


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


class JointMotion:
    """The plant's joints: commands, physics steps, the leader's loop closure and the encoders.

    A base of ``Plant`` (twin/plant/plant.py), which opens the client and loads the bodies.
    """

    # Set by the plant's construction (twin/plant/plant.py).
    cell: Cell
    config: PlantConfig
    _cid: int
    """The plant's pybullet client."""
    _kinematic: bool
    """``config.joint_motion`` is ``kinematic``."""
    _placed: bool
    """The leader's bodies stand where the last loop closure says."""
    arm: int
    rss_base: int
    platform: int
    rods: list[int]
    mandrel: int | None

    def _init_joints(self) -> None:
        """The joints' limits and indices, and the state of their motion before ``reset``."""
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
        self._T_pb_pe = np.eye(4)  # set by reset(); only needed here to place a mandrel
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
        self._rod_pq = np.zeros((6, 7))  # the rods' placed poses (position, quaternion xyzw)
        self._T_pb_ref_placed = np.eye(4)  # F_ref where the stage and mandrel were placed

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
            drive_step = drive_stepper()
            gain, cap = self._drive_gain_cap(h)  # the drives' own array is stepped in place
            for j in range(n_sub):
                while self._in_transit and self._in_transit[0][0] <= self._substep:
                    self._v_target = self._in_transit.popleft()[1]
                drive_step(
                    self._v_target, self._v_drive, gain, cap, self._vmax, self._lo,
                    self._hi, q, h, speed, pos,
                )  # fmt: skip
                vp = self._v_drive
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

    def _drive_gain_cap(self, h: float) -> tuple[Vec, Vec]:
        """Per joint (13,): the drives' lag gain over one step of h [s] and their velocity
        change cap [rad/s] (``drive_gain_cap``), made once per plant."""
        cached = self._drive_consts
        if cached is not None and cached[0] == h:
            return cached[1], cached[2]
        gain, cap = drive_gain_cap(self.config.drives, h)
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
