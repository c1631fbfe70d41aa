"""One way to build a run: a scenario and its planned course -> ``Prepared`` -> a ``ClosedLoop``.

``prepare`` derives what every method's run of a scenario shares: the true cell (the nominal one
with the scenario's injected errors), the plan as the loop's data, the number of course samples,
the sensing chain and the loop's timing. ``build_loop`` makes one method's loop from it. The
headless mode, the web session, the benchmarks and the examples all go through these two
functions, so the same scenario gives the same numbers everywhere (design.md §13).
"""

from __future__ import annotations

from typing import NamedTuple

from twin.control.method import LoopTiming
from twin.control.registry import build_method
from twin.model.cell import Cell, nominal_cell
from twin.model.control_interval import CONTROL_DT
from twin.model.injection import CalibrationError, random_arm_error, true_cell
from twin.plant.plant import PlantConfig
from twin.run.course import PlannedCourse, load_course, plan_course
from twin.run.loop import ClosedLoop, LoopConfig, RunPlan
from twin.run.scenario import Scenario
from twin.sensing.observer import EncoderConfig, SensingConfig
from twin.sensing.sensor import SensorConfig

__all__ = ["Prepared", "prepare", "prepare_scenario", "build_loop", "sensing_config", "loop_timing"]


class Prepared(NamedTuple):
    """What every method's run of one scenario shares."""

    scenario: Scenario
    """The settings."""
    nominal: Cell
    """What the controllers, the observer and the planner believe."""
    true: Cell
    """What the plant simulates: nominal plus the scenario's errors."""
    planned: PlannedCourse
    """The course, its plan and the arm's path."""
    run_plan: RunPlan
    """The plan as the loop's data."""
    course_samples: int
    """Course samples that run (the scenario's duration cut)."""
    sensing: SensingConfig
    """Sensor, filters and encoder."""
    loop: LoopConfig
    """Settle and hold."""


def sensing_config(sc: Scenario) -> SensingConfig:
    """The sensing chain a scenario asks for (noise scale, latency, dropouts, seed)."""
    sensor = SensorConfig(noise_scale=sc.noise_scale, dropout_prob=sc.dropout, seed=sc.seed)
    return SensingConfig(
        sensor=sensor,
        encoder=EncoderConfig(seed=sc.seed),
        dt=CONTROL_DT,
        latency_ms=sc.timing.latency_ms,
    )


def loop_timing(sc: Scenario) -> LoopTiming:
    """What the controllers are configured to know of the loop's delays: the latency they are
    told (the timing's own unless set apart) and the drives' nominal delay (transport plus time
    constant), as a cell's commissioning would measure them."""
    t = sc.timing
    transport_s = t.transport_ms * 1e-3
    return LoopTiming(
        latency_s=sc.assumed_latency_ms * 1e-3,
        arm_delay_s=transport_s + t.arm.tau_s,
        leader_delay_s=transport_s + t.cranks.tau_s,
    )


def prepare(sc: Scenario, planned: PlannedCourse, nominal: Cell | None = None) -> Prepared:
    """The shared part of a scenario's runs on an already planned course (``CourseError`` if the
    arm cannot reach the course's start)."""
    cell = nominal or nominal_cell()
    traj, plan = planned.trajectory, planned.plan
    rp = RunPlan(traj.poses.copy(), plan.theta_d.copy(), plan.p_dp.copy(), planned.q_arm0())
    cal = CalibrationError.from_mm_deg(*sc.calib_error_mm_deg)
    arm_err = random_arm_error(sc.arm_error_mm / 1e3, sc.seed) if sc.arm_error_mm > 0 else None
    return Prepared(
        sc,
        cell,
        true_cell(cell, cal, arm_err),
        planned,
        rp,
        sc.course_samples(len(traj)),
        sensing_config(sc),
        LoopConfig(settle_s=sc.settle_s, hold_s=sc.hold_s, dt=CONTROL_DT),
    )


def prepare_scenario(sc: Scenario, *, preview: bool = False) -> Prepared:
    """Load the scenario's course, plan it and prepare the runs: the whole path in one call."""
    cell = nominal_cell()
    return prepare(sc, plan_course(cell, load_course(sc, cell), preview=preview), cell)


def build_loop(prep: Prepared, method: str) -> ClosedLoop:
    """One method's closed loop for a prepared scenario (a fresh plant, observer and method)."""
    mandrel = prep.planned.mandrel
    sc = prep.scenario
    return ClosedLoop(
        prep.true,
        prep.run_plan,
        build_method(method, prep.nominal, sc.gains, loop_timing(sc)),
        prep.loop,
        observer_cell=prep.nominal,
        mandrel_mesh=mandrel.mesh if mandrel else None,
        sensing=prep.sensing,
        plant_config=PlantConfig(drives=sc.timing, joint_motion=sc.joint_motion),
        course_samples=prep.course_samples,
    )
