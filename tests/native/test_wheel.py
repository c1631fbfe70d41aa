"""The wheel: built from a copy of the checkout, installed into a fresh venv and run from a folder
outside the checkout, it carries its compiled kernels and its assets (package data) and gives
the checkout's numbers; built without a C compiler, it says at build (pip -v) and at run time
which references run instead.

The fresh venv takes its dependencies from the project's venv (a .pth line naming its
site-packages, written after the wheel is installed) rather than from a registry: the project
itself comes only from the wheel, which the tests check (``twin.__file__``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from twin.native import KERNELS

pytestmark = pytest.mark.wheel

ROOT = Path(__file__).resolve().parents[2]


def _source(where: Path) -> Path:
    """A copy of the checkout's files (tracked and new, not the ignored builds)."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout.split(b"\0")
    for name in filter(None, listed):
        src = ROOT / os.fsdecode(name)
        if src.is_file():
            dst = where / os.fsdecode(name)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    return where


def _wheel(tmp: Path, **env: str) -> tuple[Path, str]:
    """The wheel built from a fresh copy of the checkout, and pip's verbose output."""
    src = _source(tmp / "src")
    out = tmp / "dist"
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "--no-index",
         "--no-build-isolation", "-w", str(out), str(src)],
        capture_output=True,
        text=True,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1", **env},
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    (wheel,) = out.glob("afp_twin-*.whl")
    return wheel, r.stdout + r.stderr


def _venv(tmp: Path, wheel: Path) -> Path:
    """A fresh venv with the wheel installed and the project venv's dependencies on its path."""
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    r = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
         "--no-index", str(wheel)],
        capture_output=True,
        text=True,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"},
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    # After the install, so that pip never sees the project's own (editable) installation.
    Path(site, "_afp_twin_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return venv


def _outside(tmp: Path) -> Path:
    """An empty working folder outside the checkout."""
    cwd = tmp / "elsewhere"
    cwd.mkdir()
    return cwd


_WHERE = (
    "import json, twin\n"
    "from twin.native import arithmetic\n"
    "from twin.plant.description import ASSETS_DIR, committed_hulls, committed_parts\n"
    "print(json.dumps([twin.__file__, str(ASSETS_DIR), committed_parts() is not None,\n"
    "                  committed_hulls() is not None, arithmetic()]))\n"
)
"""Where the fresh venv's twin comes from, whether it finds its assets, what arithmetic runs."""


def test_the_wheel_runs_outside_the_checkout_with_its_kernels_and_assets(tmp_path: Path) -> None:
    """The wheel holds every kernel's module and the assets; from an empty folder the fresh
    venv's twin is the wheel's, finds its robot descriptions there, runs every kernel compiled,
    and ``afp-twin run`` writes the same CSV as the checkout's ``app.py run``."""
    wheel, _ = _wheel(tmp_path)
    names = zipfile.ZipFile(wheel).namelist()
    for k in KERNELS:
        assert any(
            n.startswith(k.module.replace(".", "/") + ".") and n.endswith(".so") for n in names
        ), k
    for data in ("robots/parts.json", "robots/hulls.json", "robots/meshes/link1.obj",
                 "mandrels/d_prism.stl"):  # fmt: skip
        assert f"twin/assets/{data}" in names, data  # the package twin.assets
    venv = _venv(tmp_path, wheel)
    cwd = _outside(tmp_path)
    r = subprocess.run(
        [str(venv / "bin" / "python"), "-c", _WHERE], cwd=cwd, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    origin, assets, parts, hulls, arithmetic = json.loads(r.stdout)
    site = str(venv / "lib")
    assert origin.startswith(site) and assets.startswith(site), (origin, assets)
    assert parts and hulls
    assert arithmetic.count("compiled") == len(KERNELS), arithmetic
    assert "KernelWarning" not in r.stderr
    run = ["run", "--duration", "1", "--methods", "pblf", "--out"]
    r = subprocess.run(
        [str(venv / "bin" / "afp-twin"), *run, str(tmp_path / "wheel_out")],
        cwd=cwd,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    r = subprocess.run(
        [sys.executable, "app.py", *run, str(tmp_path / "checkout_out")],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    got = (tmp_path / "wheel_out" / "pblf.csv").read_bytes()
    assert got == (tmp_path / "checkout_out" / "pblf.csv").read_bytes()
    assert len(got.splitlines()) > 10


def test_a_wheel_built_without_a_compiler_says_which_references_run(tmp_path: Path) -> None:
    """With CC=false no kernel builds: the build's output ends with a warning naming each and
    what runs instead, the wheel holds no compiled module, and every process of it warns once
    that the references run (``python -m twin.native`` lists them)."""
    wheel, log = _wheel(tmp_path, CC="false")
    assert f"WARNING: afp-twin: {len(KERNELS)} of its {len(KERNELS)} compiled kernels" in log
    for k in KERNELS:
        assert f"  {k.module}: {k.instead} runs instead" in log
    assert not [n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".so")]
    venv = _venv(tmp_path, wheel)
    r = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "twin.native"],
        cwd=_outside(tmp_path),
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "arithmetic: " + ", ".join(
        f"{k.label} {k.reference}" for k in KERNELS
    )
    assert r.stderr.count("KernelWarning") == 1, r.stderr
    assert f"without {len(KERNELS)} of its {len(KERNELS)} compiled kernels" in r.stderr
    for k in KERNELS:
        assert f"{k.label} ({k.source}): {k.instead}" in r.stderr
