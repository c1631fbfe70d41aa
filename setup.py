"""The one compiled module: the sensor's per-sample arithmetic (twin/sensing/_measure.c).

Everything else is in pyproject.toml. The module is optional: where it cannot be built (no C
compiler, no Python headers) the install goes on and the sensor runs its numpy reference instead
(twin/sensing/sensor.py says which one ran, ``SENSOR_KERNEL``). Floating-point contraction is
off so that the compiled arithmetic rounds the same on every machine.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "twin.sensing._measure",
            ["twin/sensing/_measure.c"],
            extra_compile_args=["-ffp-contract=off"],
            optional=True,
        )
    ]
)
