"""Choosing, per kernel, the compiled module or its reference, and saying which runs.

Each module that has a compiled kernel asks for it once, at import, with :func:`kernel`, and at
each call reads ``Kernel.module``: the extension module, or None where its reference runs. The
reference runs where the module was not built (no C compiler at install: a warning says so once
per process, naming what runs instead) or where ``AFP_TWIN_REFERENCE`` chooses it:

* ``AFP_TWIN_REFERENCE=all``: every reference (and no warning);
* ``AFP_TWIN_REFERENCE=sensor,drives``: those kernels' references (names as in
  :data:`twin.native.registry.KERNELS`); the others compiled where they were built.

Tests compare the two with ``with kernel(name).reference(): ...``.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

from twin.native.registry import KERNELS, KernelSpec

__all__ = [
    "ENV",
    "Kernel",
    "KernelWarning",
    "kernel",
    "kernels",
    "arithmetic",
    "load",
    "not_built",
    "not_built_warning",
]

ENV = "AFP_TWIN_REFERENCE"
"""The environment variable that chooses references: ``all`` or a comma-separated list of names."""
_BY_NAME = {k.name: k for k in KERNELS}
_LOADED: dict[str, Kernel] = {}
_warned = False


class KernelWarning(UserWarning):
    """A compiled kernel is not there: its reference runs (slower, the same results to rounding)."""


class Kernel:
    """One kernel in this process: its compiled module if it was built, and which runs now."""

    def __init__(self, spec: KernelSpec, compiled: ModuleType | None, why: str) -> None:
        self.spec = spec
        self.compiled = compiled
        """The built extension module, or None where it was not built or did not load."""
        self.why = why
        """Why the reference runs ('' where the compiled module does)."""
        self.module: ModuleType | None = None if why else compiled
        """What the callers run: the compiled module, or None for the reference."""

    @property
    def runs(self) -> str:
        """'compiled', or the reference's kind ('numpy', 'python', 'pybullet')."""
        return "compiled" if self.module is not None else self.spec.reference

    @contextmanager
    def reference(self) -> Iterator[None]:
        """Runs the reference inside the block, whether or not the module was built."""
        kept = self.module
        self.module = None
        try:
            yield
        finally:
            self.module = kept

    def __repr__(self) -> str:
        return f"Kernel({self.spec.name!r}: {self.runs}{f', {self.why}' if self.why else ''})"


def _chosen_references() -> set[str]:
    """The kernels ``AFP_TWIN_REFERENCE`` sends to their references."""
    raw = os.environ.get(ENV, "").strip()
    if not raw:
        return set()
    names = {n.strip() for n in raw.split(",") if n.strip()}
    if names == {"all"}:
        return set(_BY_NAME)
    unknown = sorted(names - set(_BY_NAME))
    if unknown:
        raise ValueError(
            f"{ENV}={raw!r}: no kernel named {', '.join(unknown)}; "
            f"give 'all' or some of {', '.join(_BY_NAME)}"
        )
    return names


def _package_dir(module: str) -> list[str] | None:
    """The folders of a module's parent package, found without importing that package."""
    spec = importlib.util.find_spec(module.split(".")[0])
    if spec is None or spec.submodule_search_locations is None:
        return None
    parts = module.split(".")[1:-1]
    return [str(Path(d, *parts)) for d in spec.submodule_search_locations]


def _built(spec: KernelSpec) -> bool:
    """Whether an extension file of the module is installed (looked up, not imported)."""
    where = _package_dir(spec.module)
    if where is None:
        return False
    found = importlib.machinery.PathFinder.find_spec(spec.module.rsplit(".", 1)[1], where)
    return found is not None and isinstance(found.loader, importlib.machinery.ExtensionFileLoader)


def not_built() -> list[KernelSpec]:
    """The kernels this installation has no compiled module for."""
    return [k for k in KERNELS if not _built(k)]


def not_built_warning(missing: Sequence[KernelSpec]) -> str:
    """The warning's text for kernels without their compiled module."""
    what = "; ".join(f"{k.label} ({k.source}): {k.instead}" for k in missing)
    return (
        f"afp-twin was installed without {len(missing)} of its {len(KERNELS)} compiled kernels "
        f"(no C compiler at install?), so their references run instead, slower, with the same "
        f"results to rounding: {what}. Reinstall where a C compiler is (Debian: apt-get install "
        f"gcc python3-dev), or set {ENV}=all to run every reference without this warning."
    )


def _warn_once(chosen: set[str]) -> None:
    """One warning per process naming the kernels not built, but those whose references were
    chosen on purpose."""
    global _warned
    if _warned:
        return
    _warned = True
    missing = [k for k in not_built() if k.name not in chosen]
    if missing:
        warnings.warn(not_built_warning(missing), KernelWarning, stacklevel=3)


def load(spec: KernelSpec, chosen: set[str]) -> Kernel:
    """A kernel's module imported, or the reason its reference runs (``chosen``: the names
    whose references were chosen)."""
    compiled: ModuleType | None = None
    why = f"{ENV} chose the reference" if spec.name in chosen else ""
    try:
        compiled = importlib.import_module(spec.module)
    except ImportError as e:
        if not why:
            why = f"not built ({e})"
        if _built(spec):  # there but broken: the not-built warning does not name it
            warnings.warn(
                f"afp-twin: {spec.module} is installed but does not load ({e}); "
                f"{spec.instead} runs instead",
                KernelWarning,
                stacklevel=3,
            )
    return Kernel(spec, compiled, why)


def kernel(name: str) -> Kernel:
    """The kernel ``name`` of :data:`twin.native.registry.KERNELS` for this process (loaded at
    the first call, the same object after)."""
    done = _LOADED.get(name)
    if done is not None:
        return done
    spec = _BY_NAME[name]
    chosen = _chosen_references()
    _warn_once(chosen)
    k = _LOADED[name] = load(spec, chosen)
    return k


def kernels() -> list[Kernel]:
    """Every kernel, loaded, in the registry's order."""
    return [kernel(k.name) for k in KERNELS]


def arithmetic() -> str:
    """'sensor arithmetic compiled, 6-RSS kinematics compiled, ...': which runs, per kernel."""
    return ", ".join(f"{k.spec.label} {k.runs}" for k in kernels())
