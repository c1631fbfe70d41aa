"""What decides a run's last digits besides its scenario: the machine and libraries it ran on.

A run is deterministic on one kind of machine: the same scenario gives the same numbers to the
last digit in any process of it (design.md §15). Across kinds of machine they can differ in
rounding. OpenBLAS picks its matrix kernels by CPU at start-up, and a different kernel sums in
another order: forcing the Sandybridge kernel instead of the Haswell one on the same AMD EPYC
moved a 3 s PBLF run's course RMSEs by 2e-13 to 2e-11 (relative). numpy's SIMD level and the
library versions can play the same part (turning numpy's AVX2 loops off changed nothing in that
run; other versions were not tried). The sensor's arithmetic and the two robots' kinematics are
more, and so is the placement's surface search: compiled where setup.py could build them, numpy's
and Python's elsewhere or where ``AFP_TWIN_REFERENCE`` chooses them (twin.native; each pair
agrees to rounding). ``computed_on`` names all of them in one line, which a study stores with
each run so study.json can say where its numbers came from. (The kernels whose references give
their numbers bit for bit, the drives' step and the lines of sight, are left out.)
"""

from __future__ import annotations

import ctypes
import functools
import platform
from collections import Counter
from collections.abc import Iterable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from twin.native import kernels

__all__ = ["computed_on", "blas_core", "machine_counts"]

_PACKAGES = ("afp-twin", "numpy", "scipy", "pybullet", "filterpy")
"""The packages whose versions enter a run's numbers."""


def _cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def blas_core() -> str:
    """The kernel family OpenBLAS chose for numpy in this process ('Haswell', ...), or 'unknown'
    where numpy's BLAS is not an OpenBLAS that says (read from the loaded library)."""
    import numpy  # noqa: F401 (loads numpy's BLAS)

    try:
        maps = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return "unknown"
    libs = {line.split()[-1] for line in maps if "openblas" in line.rsplit("/", 1)[-1]}
    # numpy's own copy first (a wheel's numpy.libs), then any other OpenBLAS it may link to.
    for path in sorted(libs, key=lambda p: ("numpy" not in p, p)):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_get_corename64_", "openblas_get_corename64_"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                core = fn()
                return core.decode() if isinstance(core, bytes) else "unknown"
    return "unknown"


def _simd() -> str:
    """The SIMD targets numpy's optimised loops run in this process ('X86_V3', ...)."""
    try:
        from numpy.lib.introspect import opt_func_info
    except ImportError:  # numpy before 2.0
        return "unknown"
    used = {i["current"] for sigs in opt_func_info().values() for i in sigs.values()}
    return "+".join(sorted(str(u) for u in used)) or "unknown"


def _versions() -> str:
    out = []
    for pkg in _PACKAGES:
        try:
            out.append(f"{pkg} {version(pkg)}")
        except PackageNotFoundError:
            out.append(f"{pkg} not installed")
    return ", ".join(out)


@functools.cache
def computed_on() -> str:
    """One line naming this process's machine and numeric libraries, e.g. 'x86_64 AMD EPYC;
    OpenBLAS Haswell; numpy SIMD X86_V3; sensor arithmetic compiled; 6-RSS kinematics compiled; arm
    kinematics compiled; surface search compiled; Python 3.11.7, afp-twin 0.2.0, ...'."""
    arithmetic = "".join(f"{k.spec.label} {k.runs}; " for k in kernels() if not k.spec.exact)
    return (
        f"{platform.machine()} {_cpu_model()}; OpenBLAS {blas_core()}; numpy SIMD {_simd()}; "
        f"{arithmetic}Python {platform.python_version()}, {_versions()}"
    )


def machine_counts(rows: Iterable[dict[str, Any]]) -> dict[str, int]:
    """Stored runs per ``computed_on`` line, sorted by line (rows stored without one, by an older
    version, are not counted): what study.json and a tuning's gains.json record."""
    counts = Counter(m for r in rows if isinstance(m := r.get("computed_on"), str))
    return dict(sorted(counts.items()))
