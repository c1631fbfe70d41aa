"""What the page asks of the simulation thread: one small frozen value per command.

The panel's callbacks post these (``Session.post``); the thread takes them between samples and
handles each in one ``match`` (``Session._apply``). Nothing here touches the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.mandrels import Mandrel
from planner.trajectory import RelativeTrajectory

__all__ = [
    "Command",
    "RunCmd",
    "PauseCmd",
    "StepCmd",
    "ResetCmd",
    "SettingsCmd",
    "LoadTrajectoryCmd",
    "LoadMandrelCmd",
    "ReloadBuiltinCmd",
    "PreviewCmd",
    "PlayPlanCmd",
    "StopPlanCmd",
    "NoopCmd",
    "STOPS_PLAYING",
    "WAITS_FOR_PLANNING",
]


@dataclass(frozen=True)
class RunCmd:
    """Run (or go on with) the course with the settings in use."""


@dataclass(frozen=True)
class PauseCmd:
    """Pause a run."""


@dataclass(frozen=True)
class StepCmd:
    """One control sample more (a new run after a finished one)."""


@dataclass(frozen=True)
class ResetCmd:
    """Stop, clear the run and cancel a course being planned; the loaded course stays."""


@dataclass(frozen=True)
class SettingsCmd:
    """The settings changed: rebuild the loops on the loaded course."""

    news: str = ""
    """What changed, for the status line ('gains applied')."""


@dataclass(frozen=True)
class LoadTrajectoryCmd:
    """Plan this course on the mandrel now mounted, or on the one given."""

    trajectory: RelativeTrajectory
    mandrel: Mandrel | None = None
    """The mandrel to mount with it (None: the one now mounted): a course kept from earlier
    comes back on the part it was planned on."""


@dataclass(frozen=True)
class LoadMandrelCmd:
    """Mount this mandrel and plan the loaded course on it."""

    mandrel: Mandrel


@dataclass(frozen=True)
class ReloadBuiltinCmd:
    """Load and plan the scenario's built-in course and mandrel."""


@dataclass(frozen=True)
class PreviewCmd:
    """Pose the cell at a sample of the plan."""

    k: int


@dataclass(frozen=True)
class PlayPlanCmd:
    """Play the plan at real time from a sample (from the start if it is the last)."""

    k: int | None = None


@dataclass(frozen=True)
class StopPlanCmd:
    """Stop playing the plan."""


@dataclass(frozen=True)
class NoopCmd:
    """Wakes the thread (to see that it is asked to stop)."""


Command = (
    RunCmd
    | PauseCmd
    | StepCmd
    | ResetCmd
    | SettingsCmd
    | LoadTrajectoryCmd
    | LoadMandrelCmd
    | ReloadBuiltinCmd
    | PreviewCmd
    | PlayPlanCmd
    | StopPlanCmd
    | NoopCmd
)
"""Every command the simulation thread takes."""

STOPS_PLAYING = (
    RunCmd,
    StepCmd,
    ResetCmd,
    PauseCmd,
    SettingsCmd,
    LoadTrajectoryCmd,
    LoadMandrelCmd,
    ReloadBuiltinCmd,
)
"""Commands that stop the plan preview's playing first."""
WAITS_FOR_PLANNING = (RunCmd, StepCmd, PreviewCmd, PlayPlanCmd)
"""Commands that wait for a course being planned (running the old one would mislead)."""
