"""computed_on names the machine, numpy's BLAS kernel and SIMD level and the library versions of
the process, and tells apart two processes whose BLAS kernels differ."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.native import kernel
from twin.run.machine import blas_core, computed_on


def test_the_line_names_the_cpu_the_kernel_and_the_versions() -> None:
    """Every part a run's last digits depend on is in the line."""
    line = computed_on()
    assert line.startswith(platform.machine())
    assert f"OpenBLAS {blas_core()}" in line
    assert "numpy SIMD " in line
    runs = {name: kernel(name).runs for name in ("sensor", "rss", "serial", "surface")}
    assert (
        f"sensor arithmetic {runs['sensor']}; 6-RSS kinematics {runs['rss']}; "
        f"arm kinematics {runs['serial']}; surface search {runs['surface']};" in line
    )
    assert "drives" not in line and "lines of sight" not in line  # their references are exact
    assert f"numpy {np.__version__}" in line and "pybullet " in line and "afp-twin " in line


def _has_avx() -> bool:
    try:
        return " avx " in Path("/proc/cpuinfo").read_text().replace("\n", " ")
    except OSError:
        return False


@pytest.mark.skipif(
    platform.machine() != "x86_64" or blas_core() in ("unknown", "Sandybridge") or not _has_avx(),
    reason="needs numpy's OpenBLAS on an x86-64 with AVX that picks another kernel by itself",
)
def test_a_process_made_to_use_another_blas_kernel_gets_another_line() -> None:
    """OPENBLAS_CORETYPE=Sandybridge (a kernel every x86-64 with AVX runs) stands for another
    kind of machine: the line says so, where a run's numbers differ in their last digits."""
    code = "from twin.run.machine import computed_on; print(computed_on())"
    env = {**os.environ, "OPENBLAS_CORETYPE": "Sandybridge"}
    other = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout.strip()
    assert "OpenBLAS Sandybridge" in other
    assert other != computed_on()
