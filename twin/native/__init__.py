"""The compiled kernels and their references (design.md §13, "Compiled arithmetic").

The lowest layer with ``twin.files``: the standard library only. :data:`KERNELS` lists every
compiled module once (setup.py and the Makefile read it); :func:`kernel` gives a module its
compiled kernel or None for its reference, and says which runs. ``python -m twin.native`` prints
the line an install reports.
"""

from twin.native.choice import ENV, Kernel, KernelWarning, arithmetic, kernel, kernels, not_built
from twin.native.registry import KERNELS, KernelSpec

__all__ = [
    "ENV",
    "KERNELS",
    "Kernel",
    "KernelSpec",
    "KernelWarning",
    "arithmetic",
    "kernel",
    "kernels",
    "not_built",
]
