"""filterpy's ``KalmanFilter`` class without the import of the rest of filterpy (start-up cost).

``import filterpy`` (and so ``from filterpy.kalman import KalmanFilter``) loads every filterpy
sub-package, and with them ``scipy.stats`` and ``scipy.linalg``: about a second of a headless
run's start-up, for a class that needs numpy only. ``kalman_filter_class()`` therefore loads
filterpy's own ``filterpy/kalman/kalman_filter.py`` (and the small ``filterpy/common/helpers.py``
it takes ``reshape_z`` and ``pretty_str`` from) under their real module names, so the class is
filterpy's very class: a later ``import filterpy.kalman`` finds the module already loaded and hands
out the same ``KalmanFilter``. While the file runs, its two package imports are answered by
stand-ins that are removed right after; its one use of ``filterpy.stats`` (``logpdf``, for the
optional ``log_likelihood``) forwards to the real function, imported on the first call.

If filterpy is already imported in full, its class is returned as it is.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

__all__ = ["kalman_filter_class"]

_KF_MODULE = "filterpy.kalman.kalman_filter"
_HELPERS_MODULE = "filterpy.common.helpers"


def _logpdf(*args: Any, **kwargs: Any) -> Any:
    """filterpy.stats.logpdf, imported when first needed (it loads scipy.stats)."""
    from filterpy.stats import logpdf

    return logpdf(*args, **kwargs)


def _load_file(name: str, path: Path) -> types.ModuleType:
    """Run one file of filterpy as the module ``name`` and register it under that name."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - a broken installation
        raise ImportError(f"cannot load {name} from {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def kalman_filter_class() -> type:
    """``filterpy.kalman.KalmanFilter``, loaded on its own (see the module docstring)."""
    loaded = sys.modules.get(_KF_MODULE)
    if loaded is not None and hasattr(loaded, "KalmanFilter"):
        return loaded.KalmanFilter
    spec = importlib.util.find_spec("filterpy")  # locates the package without running it
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("filterpy is not installed")
    root = Path(next(iter(spec.submodule_search_locations)))
    helpers = sys.modules.get(_HELPERS_MODULE) or _load_file(
        _HELPERS_MODULE, root / "common" / "helpers.py"
    )
    stand_ins = {
        "filterpy": types.ModuleType("filterpy"),
        "filterpy.common": types.ModuleType("filterpy.common"),
        "filterpy.stats": types.ModuleType("filterpy.stats"),
    }
    stand_ins["filterpy.common"].pretty_str = helpers.pretty_str  # type: ignore[attr-defined]
    stand_ins["filterpy.common"].reshape_z = helpers.reshape_z  # type: ignore[attr-defined]
    stand_ins["filterpy.stats"].logpdf = _logpdf  # type: ignore[attr-defined]
    added = [name for name in stand_ins if name not in sys.modules]
    for name in added:
        sys.modules[name] = stand_ins[name]
    try:
        module = _load_file(_KF_MODULE, root / "kalman" / "kalman_filter.py")
    finally:
        for name in added:
            if sys.modules.get(name) is stand_ins[name]:
                del sys.modules[name]
    return module.KalmanFilter
