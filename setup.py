"""The compiled kernels, as twin/native/registry.py lists them (the one list: the Makefile's
install stamp follows it too, and tests/native/test_registry.py holds the three together).

Everything else is in pyproject.toml. Every kernel is optional: where one cannot be built (no C
compiler, no Python headers) the install goes on and its reference runs instead (numpy or
Python arithmetic, or pybullet alone for the lines of sight). This file then says so at the end
of the build, which pip shows only with ``-v``; what every user sees is the warning the first
import gives (``twin.native``) and ``python -m twin.native``'s line. Floating-point contraction
is off so that the compiled arithmetic rounds the same on every machine.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent


def _registry() -> ModuleType:
    """twin/native/registry.py, read by its path (nothing of the twin is importable yet)."""
    spec = importlib.util.spec_from_file_location(
        "_kernel_registry", HERE / "twin/native/registry.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


KERNELS = _registry().KERNELS


class BuildKernels(build_ext):
    """setuptools' build_ext, which at its end names every kernel it could not build."""

    def run(self) -> None:
        self.failed: list[str] = []
        super().run()
        if self.failed:
            by_module = {k.module: k for k in KERNELS}
            lines = [f"  {m}: {by_module[m].instead} runs instead" for m in self.failed]
            bar = "=" * 78
            sys.stderr.write(
                f"\n{bar}\nWARNING: afp-twin: {len(self.failed)} of its {len(KERNELS)} compiled "
                "kernels could not be built (no C compiler or no Python headers?):\n"
                + "\n".join(lines)
                + "\nThe results are the same to rounding, slower. Install a C compiler (Debian: "
                f"apt-get install gcc python3-dev) and reinstall to build them.\n{bar}\n\n"
            )

    def build_extension(self, ext: Extension) -> None:
        try:
            super().build_extension(ext)
        except Exception:
            self.failed.append(ext.name)
            raise  # setuptools skips an optional extension that fails, with its own message


ASSET_FILES = [
    "robots/*.urdf",
    "robots/*.json",
    "robots/meshes/*.obj",
    "mandrels/*.stl",
]
"""The generated assets (``make assets``): the top-level folder assets/ is installed as the
package ``twin.assets``, so the code finds them through importlib.resources wherever the twin is
installed."""

setup(
    packages=[*find_packages(include=["twin", "twin.*", "planner", "planner.*"]), "twin.assets"],
    package_dir={"twin.assets": "assets"},
    package_data={"twin.assets": ASSET_FILES},
    exclude_package_data={"twin.assets": ["generate.py"]},
    cmdclass={"build_ext": BuildKernels},
    ext_modules=[
        Extension(
            k.module,
            [k.source],
            depends=list(k.depends),
            extra_compile_args=["-ffp-contract=off"],
            optional=True,
        )
        for k in KERNELS
    ],
)
