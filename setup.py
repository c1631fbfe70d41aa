"""The compiled modules: the sensor's per-sample arithmetic (twin/sensing/_measure.c), the 6-RSS
robot's kinematics (twin/kinematics/_rss.c), the serial arm's chain and IK
(twin/kinematics/_serial.c), the dynamic drives' step (twin/plant/_drives.c), the lines of
sight's clipping against the convex pieces (twin/plant/_sight.c) and the mandrel surface's
closest-point search (planner/_surface.c).

Everything else is in pyproject.toml. All are optional: where they cannot be built (no C
compiler, no Python headers) the install goes on and the numpy/Python references run instead
(``SENSOR_KERNEL`` in twin/sensing/sensor.py, ``RSS_KERNEL`` and ``SERIAL_KERNEL`` in
twin/kinematics, ``DRIVES_KERNEL`` in twin/plant/plant.py, ``SIGHT_KERNEL`` in
twin/plant/sight.py, ``SURFACE_KERNEL`` in planner/surface.py say which ran; without the lines
of sight's, pybullet decides every segment). Floating-point contraction is off so that the compiled arithmetic rounds the same on
every machine.
"""

from setuptools import Extension, setup

BUFFERS = "twin/_buffers.h"
"""Taking the arguments' buffers, which every module includes."""
SMALL = "twin/kinematics/_small.h"
"""The small dense arithmetic both kinematics modules include."""

setup(
    ext_modules=[
        Extension(
            name,
            [source],
            depends=depends,
            extra_compile_args=["-ffp-contract=off"],
            optional=True,
        )
        for name, source, depends in (
            ("twin.sensing._measure", "twin/sensing/_measure.c", [BUFFERS]),
            ("twin.kinematics._rss", "twin/kinematics/_rss.c", [BUFFERS, SMALL]),
            ("twin.kinematics._serial", "twin/kinematics/_serial.c", [BUFFERS, SMALL]),
            ("twin.plant._drives", "twin/plant/_drives.c", [BUFFERS]),
            ("twin.plant._sight", "twin/plant/_sight.c", [BUFFERS]),
            ("planner._surface", "planner/_surface.c", [BUFFERS]),
        )
    ]
)
