"""twin/native/choice.py: compiled or reference per kernel, chosen by AFP_TWIN_REFERENCE, said
by ``python -m twin.native``, and a warning where a kernel was not built."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from twin.native import ENV, KERNELS, KernelSpec, KernelWarning, kernel, kernels
from twin.native.choice import load, not_built_warning

ROOT = Path(__file__).resolve().parents[2]


def _line(reference: str | None) -> subprocess.CompletedProcess[str]:
    """``python -m twin.native`` with AFP_TWIN_REFERENCE set to reference (or unset)."""
    env = {k: v for k, v in os.environ.items() if k != ENV}
    if reference is not None:
        env[ENV] = reference
    return subprocess.run(
        [sys.executable, "-m", "twin.native"], cwd=ROOT, env=env, capture_output=True, text=True
    )


def test_the_environment_chooses_references_and_the_line_says_so() -> None:
    """``all`` runs every reference, a list runs those, an unknown name is refused with the
    known ones; the line names each kernel and what runs."""
    every = _line("all")
    assert every.returncode == 0, every.stderr
    for k in KERNELS:
        assert f"{k.label} {k.reference}" in every.stdout
    some = _line("sensor, drives")
    assert some.returncode == 0, some.stderr
    assert "sensor arithmetic numpy" in some.stdout and "drives numpy" in some.stdout
    assert "6-RSS kinematics compiled" in some.stdout and "KernelWarning" not in some.stderr
    bad = _line("sensr")
    assert bad.returncode != 0
    assert "no kernel named sensr" in bad.stderr and "sensor, rss, serial" in bad.stderr


def test_the_chosen_reference_is_what_the_callers_run() -> None:
    """A process with AFP_TWIN_REFERENCE=serial runs the Python chain (the compiled module is
    loaded but not used), and computed_on names it."""
    code = (
        "from twin.native import kernel; from twin.run.machine import computed_on\n"
        "k = kernel('serial'); print(k.compiled is not None, k.module is None, k.runs)\n"
        "print('arm kinematics python;' in computed_on())\n"
    )
    env = {**os.environ, ENV: "serial"}
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True", "python", "True"]


def test_reference_runs_the_reference_inside_the_block_only() -> None:
    """``Kernel.reference()`` sets ``module`` to None inside the block and restores it after,
    an error included."""
    k = kernel("drives")
    before = k.module
    with pytest.raises(RuntimeError), k.reference():
        assert k.module is None and k.runs == "numpy"
        raise RuntimeError
    assert k.module is before


def test_a_kernel_not_built_runs_its_reference_and_the_warning_names_it() -> None:
    """A kernel whose module is not there loads as its reference with the reason, and the
    warning text names what it computes, its source and what runs instead."""
    spec = KernelSpec(
        "absent", "twin.native._absent", "twin/native/_absent.c", (), "absent sums", "numpy",
        "the numpy sums of nowhere", False,
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not there at all: no "does not load" warning
        k = load(spec, set())
    assert k.compiled is None and k.module is None and k.runs == "numpy"
    assert k.why.startswith("not built")
    text = not_built_warning([spec])
    assert "1 of its" in text and "absent sums (twin/native/_absent.c)" in text
    assert "the numpy sums of nowhere" in text and f"{ENV}=all" in text


def test_a_module_that_is_there_but_does_not_load_is_warned_of() -> None:
    """An extension file that is installed but fails to import (here: a blocked import of a
    real one) gives its own warning and its reference runs."""
    code = (
        "import sys, warnings\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'twin.plant._drives': raise ImportError('blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from twin.native import kernel\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    k = kernel('drives')\n"
        "print(k.runs); print(w[0].message)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    runs, message = r.stdout.splitlines()
    assert runs == "numpy"
    assert "twin.plant._drives is installed but does not load (blocked)" in message


def test_kernels_lists_every_kernel_once_in_the_registry_order() -> None:
    assert [k.spec for k in kernels()] == list(KERNELS)
    assert len({k.name for k in KERNELS}) == len(KERNELS)
    assert issubclass(KernelWarning, UserWarning)
