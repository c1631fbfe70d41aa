"""twin/native/registry.py is the one list of the compiled kernels: setup.py builds exactly it, the
Makefile's install stamp depends on every file of it, every C file of the packages is on it with
the headers it includes, and each kernel is asked for by the module it serves."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from twin.native import KERNELS, kernel

ROOT = Path(__file__).resolve().parents[2]

_SETUP_EXTENSIONS = """
import json, setuptools
captured = {}
setuptools.setup = lambda **kw: captured.update(kw)
exec(compile(open("setup.py").read(), "setup.py", "exec"), {"__file__": "setup.py"})
print(json.dumps([[e.name, e.sources, e.depends, e.optional] for e in captured["ext_modules"]]))
"""


def test_setup_py_builds_exactly_the_registry() -> None:
    """setup.py's extension modules are the registry's, with their sources and headers, all
    optional (a machine without a compiler still installs)."""
    r = subprocess.run(
        [sys.executable, "-c", _SETUP_EXTENSIONS], cwd=ROOT, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    built = json.loads(r.stdout)
    assert built == [[k.module, [k.source], list(k.depends), True] for k in KERNELS]


def test_every_c_file_is_a_kernel_with_the_headers_it_includes() -> None:
    """No C file under twin/ or planner/ is left off the list (it would never be built, and
    editing it would rebuild nothing), each is named as its module, and each kernel depends on
    every local header it includes (directly or through another header)."""
    sources = {
        str(p.relative_to(ROOT)) for d in ("twin", "planner") for p in (ROOT / d).rglob("*.c")
    }
    assert sources == {k.source for k in KERNELS}
    include = re.compile(r'^#include "([^"]+)"', re.M)

    def headers(path: Path) -> set[str]:
        found = set()
        for name in include.findall(path.read_text()):
            h = (path.parent / name).resolve()
            found |= {str(h.relative_to(ROOT))} | headers(h)
        return found

    for k in KERNELS:
        assert k.module.replace(".", "/") + ".c" == k.source
        assert headers(ROOT / k.source) == set(k.depends), k.name
        short = k.module.rsplit(".", 1)[1]
        assert f"PyInit_{short}(void)" in (ROOT / k.source).read_text()


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_the_makefile_stamp_depends_on_every_kernel_file_and_clean_removes_them() -> None:
    """``make``'s install stamp has every source and header of the list among its prerequisites
    (as make itself expands them), and ``make clean`` deletes every built module under the
    packages."""
    r = subprocess.run(
        ["make", "-n", "-p", ".venv/.installed"], cwd=ROOT, capture_output=True, text=True
    )
    rule = re.search(r"^\.venv/\.installed: (.*)$", r.stdout, re.M)
    assert rule is not None, r.stdout[-2000:]
    prerequisites = set(rule.group(1).split())
    wanted = {f for k in KERNELS for f in (k.source, *k.depends)}
    assert wanted | {"setup.py", "pyproject.toml", "twin/native/registry.py"} <= prerequisites
    clean = subprocess.run(["make", "-n", "clean"], cwd=ROOT, capture_output=True, text=True)
    assert "find twin planner -name '*.so' -type f -print -delete" in clean.stdout


def test_every_kernel_is_asked_for_by_the_module_it_serves() -> None:
    """Each kernel's name is asked of ``twin.native.kernel`` in exactly one module (the one
    that runs its reference), and that module names the kernel's C source."""
    asked: dict[str, list[str]] = {k.name: [] for k in KERNELS}
    for path in [*(ROOT / "twin").rglob("*.py"), *(ROOT / "planner").rglob("*.py")]:
        for name in re.findall(r'\bkernel\("(\w+)"\)', path.read_text()):
            asked[name].append(str(path.relative_to(ROOT)))
    for k in KERNELS:
        assert len(asked[k.name]) == 1, (k.name, asked[k.name])
        assert k.source in (ROOT / asked[k.name][0]).read_text(), k.name


@pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler here"
)
def test_where_a_compiler_is_every_kernel_was_built() -> None:
    """With a C compiler on the machine every kernel is built and runs compiled (an optional
    extension that fails to compile is skipped silently by setuptools, and the comparisons of
    the compiled modules with their references would all be skipped)."""
    for k in KERNELS:
        assert kernel(k.name).compiled is not None, (k.name, kernel(k.name).why)
