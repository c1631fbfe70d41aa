"""The instruction benchmark's split of a callgrind listing into pybullet's calls by kind."""

from __future__ import annotations

from tests.bench.bench_loop_instructions import split

LISTING = """\
515,189,825 (100.0%)  PROGRAM TOTALS
143,072,745 (27.77%)  /io/dev/bullet3/examples/pybullet/pybullet.c:pybullet_stepSimulation [/x/pybullet.so]
 90,042,089 (17.48%)  /io/dev/bullet3/examples/pybullet/pybullet.c:pybullet_rayTestBatch [/x/pybullet.so]
 13,115,641 ( 2.55%)  /io/dev/bullet3/examples/pybullet/pybullet.c:pybullet_getJointStates [/x/pybullet.so]
  9,854,625 ( 1.91%)  /io/dev/bullet3/examples/pybullet/pybullet.c:pybullet_setJointMotorControlArray [/x/pybullet.so]
 58,439,138 (11.35%)  ???:ufunc_generic_vectorcall [/x/_multiarray_umath.so]
 20,000,000 ( 3.88%)  /io/dev/bullet3/src/BulletDynamics/Dynamics/btDiscreteDynamicsWorld.cpp:btDiscreteDynamicsWorld::stepSimulation(double, int, double) [/x/pybullet.so]
"""


def test_the_split_sums_pybullet_s_api_calls_by_kind_and_nothing_else() -> None:
    """Physics steps, ray tests and the other API calls are summed apart; numpy's and Bullet's
    inner functions (already inside those calls) are not counted again."""
    assert split(LISTING) == {
        "step": 143_072_745,
        "rays": 90_042_089,
        "other": 13_115_641 + 9_854_625,
    }
