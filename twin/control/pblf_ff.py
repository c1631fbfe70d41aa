"""PBLF-FF (ours): the published PBLF plus calibration-free feedforward and delay compensation.

**Frame feedforward.** Eq. 34 treats F_ref as standing still, but OTP moves it so that the course
comes to the head; the published law then lags by about v dt / (k_s1 lambda + k_s2) (design.md
§9). PBLF-FF subtracts from the feedforward the relative motion that F_ref's own motion will
cause over the next sample, delta_frame = pose(inv(D) T_ref_se) - p_r,s, with D the increment of
F_ref. D comes from the leader's own commands for that sample, expressed through the measured
frames:

    D = inv(FK(q_c) T_pe_ref(theta_f)) FK(q_c + u_p) T_pe_ref(theta_f + u_theta)

where q_c are the crank angles of the measured platform pose (Eq. 27) and u_p, u_theta the
leader's commands. No term involves T_pb_sb. PBLF-FF also takes the follower's Jacobian at the
middle of the interval (``PBPTFollower(midpoint=True)``): at the semicircle's fillets the
start-of-interval Jacobian alone leaves a 1.5 mm lag (measured; design.md §9).

**Measurement latency** (a Smith-predictor-like scheme, still free of the calibration). The
controller is configured with the latency L (``LoopTiming.latency_s``), as a real one would be
after commissioning; the pose it receives was exposed L ago, while its encoders read now. So it
moves the measurement forward with its own encoders: the arm base seen from F_ref at the exposure,
T_ref_sb = T_ref_se(then) FK_arm(q_s(then))^-1, is carried by F_ref's motion since then,
D_L = (FK_6RSS(q_c(then)) T_pe_ref(theta(then)))^-1 FK_6RSS(q_c(now)) T_pe_ref(theta(now)), and
composed with the arm's FK now: T_ref_se(now) = D_L^-1 T_ref_sb FK_arm(q_s(now)). The leader's
Eq. 27 is moved forward the same way: q_p(now) = InvK(p_p(then)) + q_c(now) - q_c(then). Encoder
readings between samples are interpolated.

**Drive delay.** A command moves the joints only after the transport delay and the drives' lag,
together about d = transport + tau (``LoopTiming.arm_delay_s``, ``leader_delay_s``). PBLF-FF treats
them as a pure delay d: the joints will have moved on by the commands of the last d still in the
drives, so it predicts every joint (arm, cranks, stage) to the instant its new command takes
effect and composes the relative pose there, the same way as for the latency; the law's
Jacobian is taken at that configuration, the frame increment D from there, and each robot aims at
the plan d ahead. The law then acts on the error it will see when its command takes effect.

With no latency and no drive delay configured, this is exactly the frame-feedforward law above.
PBLF-FF reads PBLF's gains; its registry entry is ``PBLF_FF_INFO``.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.control.leader import LEADER_GAINS, LEADER_PD_MEMORY, LeaderPD, leader_pd_loop
from twin.control.loop_model import LoopModel, LoopView
from twin.control.method import Command, LoopTiming, MethodInfo, SetPoint
from twin.control.pblf import PBPT_GAINS, PBPT_MEMORY, PBPTFollower, pbpt_loop
from twin.kinematics.rss import rss_fk, rss_ik
from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.cell_frames import T_pe_ref
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import KinematicsError
from twin.model.frames import T_from_pose, pose_from_T, se3_inv
from twin.sensing.observer import Observation

__all__ = ["frame_increment", "EncoderHistory", "PblfFF", "PBLF_FF_INFO"]

Vec = NDArray[np.float64]


def frame_increment(
    cell: Cell, p_p_measured: Vec, q_c: Vec, u_p: Vec, theta_f: float, u_theta: float
) -> Vec:
    """D (4, 4): F_ref at k+1 in F_ref at k, as the leader's commands for this sample will move it."""
    T_now = T_from_pose(p_p_measured)
    try:
        T_next = rss_fk(cell.leader, q_c + u_p, T_now)
    except KinematicsError:
        # The cranks would jam: the frame will not move as commanded; assume it holds.
        T_next = T_now
    # FK(q_c) equals the measured pose (q_c is its IK), so the platform part is T_now^-1 T_next.
    return se3_inv(T_now @ T_pe_ref(theta_f)) @ T_next @ T_pe_ref(theta_f + u_theta)


class EncoderHistory:
    """The encoder readings (arm, cranks, filtered stage angle) of the last samples."""

    def __init__(self, seconds: float, dt: float = CONTROL_DT) -> None:
        self.dt = dt
        self._rows: deque[Vec] = deque(maxlen=int(np.ceil(seconds / dt)) + 2)

    def push(self, q_arm: Vec, q_cranks: Vec, theta: float) -> None:
        """Record this sample's readings."""
        self._rows.append(np.concatenate([q_arm, q_cranks, [theta]]))

    def ago(self, seconds: float) -> tuple[Vec, Vec, float]:
        """(q_arm, q_cranks, theta) seconds before the last sample, linearly interpolated
        (the oldest readings if the history is shorter)."""
        x = seconds / self.dt
        i = int(np.floor(x))
        n = len(self._rows)
        a = self._rows[max(0, n - 1 - i)]
        b = self._rows[max(0, n - 2 - i)]
        f = x - i
        row = (1.0 - f) * a + f * b
        return row[:6], row[6:12], float(row[12])


class _Transit:
    """The commands still in the drives: the joint motion the last ``delay_s`` of commands will
    cause (the oldest one in part), for a pure-delay model of the drives."""

    def __init__(self, delay_s: float, n: int, dt: float = CONTROL_DT) -> None:
        self.frac = delay_s / dt
        self._cmds: deque[Vec] = deque(maxlen=int(np.ceil(self.frac)) + 1)
        self._zero = np.zeros(n)

    def motion(self) -> Vec:
        """Joint displacement still to come [rad] (n,)."""
        out = self._zero.copy()
        left = self.frac
        for u in reversed(self._cmds):
            if left <= 0:
                break
            out += min(1.0, left) * u
            left -= 1.0
        return out

    def push(self, u: Vec) -> None:
        """Record this sample's command (a displacement over one sample) [rad]."""
        if self.frac > 0:
            self._cmds.append(np.asarray(u, dtype=float).copy())


class PblfFF:
    """PBLF-FF: leader PD + PBPT, with F_ref's motion fed forward and delays compensated."""

    def __init__(self, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> None:
        self.cell = cell
        self.timing = tm = timing or LoopTiming()
        self.leader = LeaderPD(cell.leader, gains)
        self.follower = PBPTFollower(cell, gains, feedforward_frame=True, midpoint=True)
        self.history = EncoderHistory(tm.latency_s)
        self._arm_transit = _Transit(tm.arm_delay_s, 6)
        self._leader_transit = _Transit(tm.leader_delay_s, 7)

    def _predicted(
        self, obs: Observation, q_arm: Vec, q_c_enc: Vec, theta: float
    ) -> tuple[Vec | None, Vec | None, Vec | None]:
        """(p_p, its crank angles, T_ref_se) at the instant the new commands take effect, with the
        arm at q_arm, the cranks' encoders at q_c_enc and the stage at theta then: the measured
        poses (exposed ``latency_s`` ago) moved forward by the joints' motion since the exposure.
        None where nothing was measured yet."""
        L = self.timing.latency_s
        if obs.p_p is None:
            return None, None, obs.T_ref_se
        lr = self.cell.leader
        try:
            q_meas = rss_ik(lr, obs.p_p, check_limits=False)  # Eq. 27, at the exposure
        except KinematicsError:
            return obs.p_p, None, obs.T_ref_se
        moved = L > 0 or self._arm_transit.frac > 0 or self._leader_transit.frac > 0
        if not moved:
            return obs.p_p, q_meas, obs.T_ref_se
        q_s_then, q_c_then, theta_then = (
            self.history.ago(L)
            if L > 0
            else (
                obs.q_arm,
                obs.q_cranks,
                obs.theta,
            )
        )
        q_c = q_meas + q_c_enc - q_c_then
        T_then = T_from_pose(obs.p_p)
        try:
            T_pb_pe = rss_fk(lr, q_c, T_then)
        except KinematicsError:
            T_pb_pe = T_then
        p_p = pose_from_T(T_pb_pe)
        if obs.T_ref_se is None:
            return p_p, q_c, None
        # F_ref's motion from the exposure to then, from the encoders (nominal leader kinematics).
        try:
            T_enc_then = rss_fk(lr, q_c_then, T_then)
            T_enc = rss_fk(lr, q_c_enc, T_enc_then)
        except KinematicsError:
            return p_p, q_c, obs.T_ref_se
        D_L = se3_inv(T_enc_then @ T_pe_ref(theta_then)) @ T_enc @ T_pe_ref(theta)
        arm, head = self.cell.arm, self.cell.head
        T_ref_sb = obs.T_ref_se @ se3_inv(arm_fk(arm, head, q_s_then))
        return p_p, q_c, se3_inv(D_L) @ T_ref_sb @ arm_fk(arm, head, q_arm)

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """Both robots' commands for one sample."""
        tm = self.timing
        self.history.push(obs.q_arm, obs.q_cranks, obs.theta)
        # The joints when this sample's commands take effect (the encoders now plus what the
        # drives still hold).
        q_arm = obs.q_arm + self._arm_transit.motion()
        lead_motion = self._leader_transit.motion()
        q_c_enc = obs.q_cranks + lead_motion[:6]
        theta = obs.theta + float(lead_motion[6])
        p_p, q_c, T_ref_se = self._predicted(obs, q_arm, q_c_enc, theta)
        sp_l = sp.ahead(tm.leader_delay_s) if tm.leader_delay_s > 0 and sp.ahead else sp
        if tm.arm_delay_s == tm.leader_delay_s:  # the same set-point (the cell's drives)
            sp_f = sp_l
        else:
            sp_f = sp.ahead(tm.arm_delay_s) if tm.arm_delay_s > 0 and sp.ahead else sp
        lead = self.leader.step(sp_l.p_dp, sp_l.theta_d, p_p, q_c_enc, theta, q_measured=q_c)
        D = None
        if p_p is not None:
            D = frame_increment(self.cell, p_p, lead.q_measured, lead.u_cranks, theta, lead.u_stage)
        p_rs = pose_from_T(T_ref_se) if T_ref_se is not None else None
        fol = self.follower.step(q_arm, T_ref_se, p_rs, sp_f.p_rs_d, sp_f.p_rs_d_next, D)
        self._arm_transit.push(fol.u)
        self._leader_transit.push(np.concatenate([lead.u_cranks, [lead.u_stage]]))
        return Command(fol.u, lead.u_cranks, lead.u_stage, sp_l.p_dp, fol.damped)


def _pblf_ff_loop(view: LoopView) -> tuple[Vec, Vec]:
    """PBLF-FF in the linear loop: the measurement carried forward by the encoders over the
    latency it is configured for and over the commands still in the drives, and the frame
    feedforward, which cancels the leader's own step (the follower adds -u_l)."""
    L = view.assumed_latency_ms
    y_l = view.encoders("leader") + view.in_transit("leader")
    u_l = leader_pd_loop(view, -(view.leader_seen + y_l - view.encoders_ago("leader", L)))
    y_f = view.encoders("arm") + view.in_transit("arm")
    then = view.encoders_ago("arm", L) + view.encoders_ago("leader", L)
    rel_now = view.relative_seen + (y_f + y_l) - then
    return pbpt_loop(view, -rel_now) - u_l, u_l


PBLF_FF_INFO = MethodInfo(
    "pblf_ff",
    "PBLF-FF",
    "#ff7f0e",
    "ours: PBLF plus a calibration-free feedforward of the mandrel frame's own motion",
    PblfFF,
    LEADER_GAINS + PBPT_GAINS,
    LoopModel(_pblf_ff_loop, memory=(PBPT_MEMORY, LEADER_PD_MEMORY), matched_latency=True),
    pbpt_follower=True,
)
"""PBLF-FF's registry entry."""
