"""The compiled kernels, listed once: setup.py builds this list, the Makefile's install stamp and
``clean`` follow it (tests/native/test_registry.py holds them together), and
:mod:`twin.native.choice` loads each one or names its reference.

Standard library only and no import of the twin: setup.py reads this file by its path, before
anything is installed.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["KernelSpec", "KERNELS", "BUFFERS_H", "SMALL_H"]

BUFFERS_H = "twin/_buffers.h"
"""The argument checks every compiled module includes (dtype, shape, contiguity, writability)."""
SMALL_H = "twin/kinematics/_small.h"
"""The small dense arithmetic both kinematics modules include."""


class KernelSpec(NamedTuple):
    """One compiled module and what runs where it is not there."""

    name: str
    """Short name: the key of ``AFP_TWIN_REFERENCE`` and of :func:`twin.native.kernel`."""
    module: str
    """The extension module's import name."""
    source: str
    """Its C source, relative to the repository root."""
    depends: tuple[str, ...]
    """Headers it includes (a change rebuilds it)."""
    label: str
    """What it computes, as ``computed_on`` and the install's "arithmetic:" line name it."""
    reference: str
    """What the line says runs instead: ``numpy``, ``python`` or ``pybullet``."""
    instead: str
    """Where that reference is, for the warning of an install without the module."""
    exact: bool
    """The reference gives the compiled module's numbers bit for bit (so ``computed_on``, which
    names what decides a run's last digits, leaves this kernel out)."""


KERNELS: tuple[KernelSpec, ...] = (
    KernelSpec(
        "sensor",
        "twin.sensing._measure",
        "twin/sensing/_measure.c",
        (BUFFERS_H,),
        "sensor arithmetic",
        "numpy",
        "the numpy measurement of twin/sensing/sensor.py",
        False,
    ),
    KernelSpec(
        "rss",
        "twin.kinematics._rss",
        "twin/kinematics/_rss.c",
        (BUFFERS_H, SMALL_H),
        "6-RSS kinematics",
        "python",
        "the Python 6-RSS kinematics of twin/kinematics/rss.py",
        False,
    ),
    KernelSpec(
        "serial",
        "twin.kinematics._serial",
        "twin/kinematics/_serial.c",
        (BUFFERS_H, SMALL_H),
        "arm kinematics",
        "python",
        "the Python arm chain and IK of twin/kinematics/serial.py",
        False,
    ),
    KernelSpec(
        "drives",
        "twin.plant._drives",
        "twin/plant/_drives.c",
        (BUFFERS_H,),
        "drives",
        "numpy",
        "the numpy drive step of twin/plant/drives.py",
        True,
    ),
    KernelSpec(
        "sight",
        "twin.plant._sight",
        "twin/plant/_sight.c",
        (BUFFERS_H,),
        "lines of sight",
        "pybullet",
        "pybullet's ray test for every line of sight",
        True,
    ),
    KernelSpec(
        "surface",
        "planner._surface",
        "planner/_surface.c",
        (BUFFERS_H,),
        "surface search",
        "numpy",
        "the numpy closest-point search of planner/surface.py",
        False,
    ),
)
"""Every compiled module of the project, in the order the "arithmetic:" line names them."""


if __name__ == "__main__":  # the Makefile's list of the C sources and headers
    print(" ".join(sorted({f for k in KERNELS for f in (k.source, *k.depends)})))
