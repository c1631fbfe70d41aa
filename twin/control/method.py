"""What a coordination method is to the loop: the ``Method`` protocol and its small types.

Every sample the loop hands a method the ``Observation`` (measurements, estimates and encoders:
nothing of the true cell) and the plan's ``SetPoint``; the method answers one ``Command`` for both
robots. A method is built from the *nominal* cell and a gain set, and keeps whatever state its
laws need between samples (previous errors). The loop never asks which method it runs. Its
``MethodInfo`` is all the rest of the twin knows of it: how the faces show it, the gains it reads
and its loop for the delay check (design.md §9, §13; adding a method is its module and
``twin.control.registry.register_method``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains, GainSpec
from twin.control.loop_model import LoopModel
from twin.model.cell import Cell
from twin.sensing.observer import Observation

__all__ = ["SetPoint", "Command", "FollowerCommand", "Method", "MethodInfo", "LoopTiming"]

Vec = NDArray[np.float64]


class SetPoint(NamedTuple):
    """What the offline plan asks at one sample."""

    p_rs_d: Vec
    """(6,) desired relative pose p^d_r,s(k) of the head tip in F_ref [m, rad]."""
    p_rs_d_next: Vec
    """(6,) the same at the next sample, k + 1 (the feedforward of Eq. 37)."""
    T_ref_se_d: Vec
    """(4, 4) p_rs_d as a transform."""
    p_dp: Vec
    """(6,) leader pose plan p_d,p(k) in F_pb [m, rad]."""
    theta_d: float
    """Stage angle plan theta_d(k) [rad]."""
    ahead: Callable[[float], SetPoint] | None = None
    """ahead(s): the set-point s seconds later (interpolated; held at the plan's ends), for a
    method that leads its plan by a known delay. None where no plan is ahead (a test's step)."""


@dataclass(frozen=True)
class LoopTiming:
    """What a controller is configured to know of its loop's delays (design.md §9)."""

    latency_s: float = 0.0
    """Photogrammetry latency, exposure to controller [s]."""
    arm_delay_s: float = 0.0
    """From an arm command to the arm's motion: transport delay plus the drives' time constant [s]."""
    leader_delay_s: float = 0.0
    """The same for the cranks and the stage [s]."""


class FollowerCommand(NamedTuple):
    """One sample's command of a follower law."""

    u: Vec
    """(6,) joint displacement wanted over the next sample [rad]."""
    error: Vec
    """(6,) the error the law acted on [m, rad] (zeros before the first measurement)."""
    damped: bool
    """Whether the Jacobian inverse had to be damped (near a singularity)."""


class Command(NamedTuple):
    """One sample's commands for the whole cell, as displacements over the next sample."""

    u_arm: Vec
    """(6,) arm joints [rad]."""
    u_cranks: Vec
    """(6,) 6-RSS cranks [rad]."""
    u_stage: float
    """Rotary stage [rad]."""
    p_dp: Vec
    """(6,) the leader set-point the method actually used [m, rad] (SOTS moves it)."""
    damped: bool
    """The follower's Jacobian inverse was damped this sample."""


class Method(Protocol):
    """A coordination method: both robots' commands from what can be known at one sample."""

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """The commands for sample k, from its observation and its set-point."""
        ...


@dataclass(frozen=True)
class MethodInfo:
    """A method as the rest of the twin knows it: how the faces show it, how to build it, the
    gains it reads and its loop for the delay check (one registry entry, declared in the method's
    own module)."""

    key: str
    """Identifier in options, files and columns (``pblf``): lower case letters, digits and ``_``."""
    label: str
    """Name on screens and in legends (``PBLF``)."""
    color: str
    """Colour of its curves and ghost head (``#1f77b4``)."""
    description: str
    """One line on what it does."""
    build: Callable[[Cell, Gains, LoopTiming], Method]
    """Constructor from the nominal cell, a gain set and the loop timing the controller is
    configured for (a method that compensates no delay ignores it)."""
    gain_specs: tuple[GainSpec, ...]
    """Every gain its laws read (the leader's PD included), as their modules declare them; the
    registry makes each a field of ``Gains``. A gain shared with another method is the same
    declaration (the leader's come from ``twin.control.leader``)."""
    loop: LoopModel
    """Its law in the linear loop model of the delay check (``twin.control.delay_stability``)."""
    pbpt_follower: bool = False
    """Its follower is PBPT's law (Eq. 32-37), so the delay-free check of
    ``twin.control.stability`` (the law's own error recursion) speaks of it: the page shows that
    check's verdict when it runs (PBLF, PBLF-FF)."""

    @property
    def gains(self) -> tuple[str, ...]:
        """The names of the ``Gains`` fields its laws read; the others do nothing to it (a tuning
        of another gain is refused)."""
        return tuple(s.name for s in self.gain_specs)
